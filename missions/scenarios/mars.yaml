# The intelliRISK2 Mars analogue in the Tabernas desert (paper §3.2): the ESRIC team
# architecture in badlands — gullies, ridges, loose slopes, outcrops and float rocks as
# science targets — with a flat landing zone holding the base, ground types that matter in
# the physics (bedrock, gravel, gully floor, loose sand: worlds/ground.py), a delayed
# mission-control link with blackouts, and the parts the campaign dropped in named below
# (mission.path_cost, mission.targets; swappable while running: mission.swaps).
name: mars
description: intelliRISK2 Mars analogue (Tabernas badlands), Spot + ANYmal + a six-legged walker
seed: 1
duration_s: 9000           # 2.5 h
world:
  generator: tabernas
  size_m: 56.0             # arena = terrain minus a 2 m margin: 52 x 52 m = 2704 m²
  resolution_m: 0.2        # as ESRIC: rocks are geoms; ground types are 3.2 m tiles
  rocks: 50                # float rocks (the outcrops come with the generator)
  science_fraction: 0.15   # of the float rocks; outcrop rocks are science-worthy at 60 %
  deposits: 1
mapping:
  range_m: 5.0
  cell_m: 0.2
# Start poses on the flat landing zone round the base (12, 12): on the unflattened
# desert the quadrupeds fell at their start poses within 0.3 s.
base: [12.0, 12.0]
team:
  - name: spot
    kind: spot
    lidar: {rate_hz: 1.0}
    start: {x: 15.0, y: 11.0, yaw: 0.0}
    type_values: {exploration: 30.0, rock_candidate: 22.0, recharge: 0.0}
    ground_confusion: 0.1
  - name: anymal
    kind: anymal
    lidar: {rate_hz: 1.0}
    start: {x: 11.0, y: 15.0, yaw: 1.57}
    type_values: {exploration: 30.0, rock_candidate: 36.0, recharge: 0.0}
    ground_confusion: 0.1
  # The six-legged walker (FZI's LAURON class, issue 13 item 3: robots/hexapod/).
  - name: walker
    kind: hexapod
    lidar: {rate_hz: 1.0}
    start: {x: 15.0, y: 15.0, yaw: 0.78}
    type_values: {exploration: 20.0, rock_candidate: 40.0, recharge: 0.0}
    ground_confusion: 0.1
operators:
  count: 2
  review_time_s: 30.0
  error_rate: 0.05
comms:
  robots: {latency_s: 0.05, bandwidth_bps: 250000, loss: 0.02, duplication: 0.01, reorder: 0.01, range_m: 120}
  # Earth-Mars light time is minutes; the analogue, like ESRIC, ran a few seconds.
  mission_control: {latency_s: 5.0, bandwidth_bps: 20000, loss: 0.02}
  blackouts:
    - {start_s: 420, end_s: 540}
    - {start_s: 1500, end_s: 1620}
  random_blackouts: {per_hour: 2.0, mean_s: 60.0}
planner:
  name: paper
  depth: 3
  period_s: 2.0
  lease_s: 30.0
task_times:
  rock_candidate_image_s: 3.0
  recharge_s: 600.0
faults: []
security:
  keyring:
    mc: 6d697373696f6e2d636f6e74726f6c2d6b6579
    spot: 73706f742d6b65792d30303031
    anymal: 616e796d616c2d6b65792d30303032
    walker: 77616c6b65722d6b65792d30303033
  intruders: 0
mission:
  # No robot of this team carries an arm (no ground or rock analysis): operators review
  # the context images; the robots explore and image rock candidates.
  task_sources: [operator_review, frontiers, rock_candidates]
  behaviours:
    exploration: explore
    rock_candidate: context_image
    recharge: recharge
  evaluation: [coverage, robots, tasks, science, comms, reliability]
  recording: [robots, coverage, tasks, paths, lidar, utilities, maps, log, onboard_camera]
  # The campaign's drop-ins (shortest / frontier are the ESRIC parts):
  path_cost: risk_aware
  targets: novelty
  # e.g. swap a part while running: [{at_s: 600, part: path_cost, to: risk_aware}]
  swaps: []
