# ENRICH (paper §3.3): a nuclear-plant emergency indoors. Husky, ANYmal and Spot map a
# building of concrete rooms and its radiation; two rooms are shielded (no radio inside),
# mission control is reachable from the entry hall only, and walls cost the radio 12 dB
# each. Robots map where their radio worked and go back to good coverage when something
# must reach mission control. Mission control has the plant's drawings: the valves and
# buttons on the panels become tasks, sized to the arms (the Husky's UR10 closes the 6 N m
# gate valve; Spot's arm, 2 N m at most, shares the small ones and the buttons).
name: enrich
description: ENRICH nuclear-plant analogue indoors, Spot + ANYmal + Husky; radio dead zones, radiation mapping
seed: 1
duration_s: 720             # seed 1 mapped all the floor by 510 s and verified every fixture by 290 s; the drain follows
world:
  generator: indoor
  resolution_m: 0.05         # a 2 cm door sill and a 4 cm cable ramp are strips of the floor
mapping:
  range_m: 5.0
  cell_m: 0.2
floor_plan:
  wall_thickness_m: 0.3      # concrete: each wall halves a Cs-137 beam 6 times (HVL 48 mm)
  wall_height_m: 2.5
  margin_m: 1.5
  rooms:
    - {name: entry, x: 0.0, y: 0.0, w: 8.0, h: 8.0, kind: entry}
    - {name: vault, x: 0.0, y: 8.0, w: 8.0, h: 6.0, dead_zone: true}
    - {name: corridor, x: 8.0, y: 0.0, w: 16.0, h: 4.0, kind: corridor}   # 4 m: in 3 m, a Husky ran into a Spot from behind (seed 3)
    - {name: reactor_hall, x: 8.0, y: 4.0, w: 16.0, h: 10.0, kind: reactor_hall}
    - {name: pump_room, x: 24.0, y: 0.0, w: 6.0, h: 7.0}
    - {name: shielded_lab, x: 24.0, y: 7.0, w: 6.0, h: 7.0, dead_zone: true}
  doorways:
    - {x: 8.0, y: 2.0, width_m: 2.4}                      # entry -> corridor
    - {x: 16.0, y: 4.0, width_m: 2.4}                     # corridor -> reactor hall
    - {x: 24.0, y: 2.0, width_m: 2.4}                     # corridor -> pump room
    - {x: 24.0, y: 10.5, width_m: 2.4, threshold_m: 0.03} # reactor hall -> shielded lab
    - {x: 8.0, y: 11.0, width_m: 2.4}                     # reactor hall -> vault (the entry hall stays a dead end: less crossing traffic)
  pipes:
    - {room: reactor_hall, wall: south, from_m: 1.0, to_m: 6.0, height_m: 0.8, depth_m: 0.35}
    - {room: pump_room, wall: east, from_m: 1.0, to_m: 6.0, height_m: 0.8, depth_m: 0.4}
  panels:
    # Valves and buttons: at_m along the panel from its wall-start end, height_m of the
    # centre above the floor (0.75-0.8 m: where both arms' valve tests work them). Each
    # panel's two fixtures are 1.6 m apart, so two robots can work them side by side (at
    # 1.2 m apart a Husky at the valve and a Spot at the button collided, seed 3).
    - name: hall_panel
      room: reactor_hall
      wall: north
      at_m: 4.0
      width_m: 2.4
      valves:
        - {name: coolant, kind: handwheel, at_m: 0.4, height_m: 0.8, turns: 4, torque_nm: 6.0}  # 1/2" gate valve: UR10 only
        - {name: scram, kind: button, at_m: 2.0, height_m: 0.75}
    - name: pump_panel
      room: pump_room
      wall: south
      at_m: 3.0
      width_m: 2.4
      valves:
        - {name: drain, kind: handwheel, at_m: 0.4, height_m: 0.75, turns: 2, torque_nm: 2.0}  # instrument valve: either arm
        - {name: pump_stop, kind: button, at_m: 2.0, height_m: 0.75}
  ramps:
    - {x: 12.0, y: 2.0, axis: y, length_m: 3.6, width_m: 0.4, height_m: 0.04}   # cable ramp across the corridor
  sources:
    - {name: hall_source, x: 14.0, y: 9.0, z: 0.5, isotope: cs137, activity_mbq: 2000}
    - {name: lab_source, x: 27.5, y: 11.5, z: 0.5, isotope: co60, activity_mbq: 500}
  radio: {tx_power_dbm: 20, sensitivity_dbm: -82, wall_db: 12, distance_exponent: 30}
indoor:
  good_quality: 0.3          # a cell measured 6 dB above the fade margin's third
  send_quality: 0.05
  max_wait_s: 90             # a result waits at most 1.5 min before the robot goes to send it
  resend_s: 12
  dosimeter_cps_per_usv_h: 3.0
  dose_batch_s: 60
  survey_spacing_m: 3.0
  dwell_s: 10
  alarm_usv_h: 20
team:
  - name: spot
    kind: spot_arm             # Spot carrying the Spot Arm (paper §3.3)
    lidar: {rate_hz: 1.0}
    start: {x: 2.0, y: 2.0, yaw: 0.0}
    type_values: {exploration: 30.0, radiation_mapping: 18.0, return_to_comm: 60.0, recharge: 0.0,
                  valve: 45.0, button: 45.0}
  - name: anymal
    kind: anymal
    lidar: {rate_hz: 1.0}
    start: {x: 2.0, y: 6.0, yaw: 0.0}
    type_values: {exploration: 25.0, radiation_mapping: 28.0, return_to_comm: 60.0, recharge: 0.0}
  - name: husky
    kind: husky
    lidar: {rate_hz: 1.0}
    start: {x: 5.5, y: 2.0, yaw: 0.0}
    type_values: {radiation_mapping: 30.0, exploration: 10.0, return_to_comm: 60.0, recharge: 0.0,
                  valve: 45.0, button: 45.0}
operators:
  count: 1
comms:
  robots: {latency_s: 0.05, bandwidth_bps: 250000, loss: 0.02, duplication: 0.01, reorder: 0.01}
  mission_control: {latency_s: 5.0, bandwidth_bps: 20000, loss: 0.02}
planner:
  name: paper
  depth: 3
  period_s: 2.0
  lease_s: 30.0
security:
  keyring:
    mc: 6d697373696f6e2d636f6e74726f6c2d6b6579
    spot: 73706f742d6b65792d30303031
    anymal: 616e796d616c2d6b65792d30303032
    husky: 6875736b792d6b65792d30303033
mission:
  task_sources: [outbox_receiver, radiation_desk, fixture_desk, frontiers, radiation_survey, return_to_comm]
  behaviours:
    exploration: explore
    radiation_mapping: radiation_mapping
    return_to_comm: return_to_comm
    recharge: recharge
    valve: turn_valve
    button: press_button
  evaluation: [coverage, floor, robots, tasks, comms, reliability, radiation, dead_zones, fixtures]
  recording: [robots, coverage, tasks, paths, maps, log]
