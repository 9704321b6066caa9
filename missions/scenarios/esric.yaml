# The ESA-ESRIC Space Resources Challenge (paper §3.1): a ~2400 m² lunar analogue to map in
# 4 h, rocks to find and analyse, titanium oxide hidden in the ground, a delayed and
# bandwidth-capped link to mission control with sudden full blackouts.
name: esric
description: ESA-ESRIC Space Resources Challenge lunar analogue, Spot + ANYmal + Husky/UR10
seed: 1
duration_s: 14400          # 4 h
world:
  generator: lunar
  size_m: 52.0             # arena = terrain minus a 1.5 m margin: 49 x 49 m = 2401 m²
  resolution_m: 0.2        # physics and lidar cost less on a coarser heightfield; rocks are geoms
  craters: 9
  rocks: 60
  science_fraction: 0.3
  habitat: true            # ANYmal's side holds a habitat mock-up (false rock candidates)
  deposits: 1
mapping:
  range_m: 5.0             # a cell counts as mapped once observed from within 5 m
  cell_m: 0.2
team:
  - name: spot
    kind: spot
    lidar: {rate_hz: 1.0}     # mapping lidar: 1 Hz maps a 5 m swath at 1.6 m/s; the body cameras run at 2 Hz
    start: {x: 8.5, y: 4.5, yaw: 0.0}
    weights: {type: 1.0, path: 1.0, battery: 1.0, health: 10.0}
    # Spot is the fast explorer: mapping first, rock candidates only when a frontier is
    # 8 m farther (at 27 it checked 25 of them on seed 1, its area share fell to 0.52).
    type_values: {exploration: 30.0, rock_candidate: 22.0, recharge: 0.0}
  - name: anymal
    kind: anymal
    lidar: {rate_hz: 1.0}     # mapping lidar: 1 Hz maps a 5 m swath at 1.6 m/s; the body cameras run at 2 Hz
    start: {x: 4.5, y: 8.5, yaw: 1.57}
    weights: {type: 1.0, path: 1.0, battery: 1.0, health: 10.0}
    # ANYmal checks rock candidates first (its side holds the habitat mock-up).
    type_values: {exploration: 30.0, rock_candidate: 36.0, recharge: 0.0}
  - name: husky
    kind: husky
    lidar: {rate_hz: 1.0}     # mapping lidar: 1 Hz maps a 5 m swath at 1.6 m/s; the body cameras run at 2 Hz
    start: {x: 8.0, y: 8.0, yaw: 0.78}
    weights: {type: 1.0, path: 1.0, battery: 1.0, health: 10.0}
    # The analysis tasks are the highest value and only the Husky carries the tools.
    type_values: {rock_analysis: 80.0, ground_analysis: 50.0, exploration: 5.0, rock_candidate: 5.0, recharge: 0.0}
operators:
  count: 2
  review_time_s: 30.0
  error_rate: 0.05
comms:
  robots: {latency_s: 0.05, bandwidth_bps: 250000, loss: 0.02, duplication: 0.01, reorder: 0.01, range_m: 120}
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
  rock_analysis_grind_s: 60.0
  rock_analysis_closeup_s: 10.0
  xrf_measure_s: 60.0
  ground_analysis_s: 30.0
  recharge_s: 600.0
science:
  ground_grid_m: 8.0
  dense_spacing_m: 2.0
  titanium_threshold: 0.04
  xrf_noise: 0.003
faults: []
security:
  keyring:
    mc: 6d697373696f6e2d636f6e74726f6c2d6b6579
    spot: 73706f742d6b65792d30303031
    anymal: 616e796d616c2d6b65792d30303032
    husky: 6875736b792d6b65792d30303033
  intruders: 0
# The mission's parts, each a registered name (fieldsim missions --parts lists them):
mission:
  # Where tasks come from: mission control's rough ground grid and the operators' review
  # of context images; each robot's frontiers, rock candidates and dense ground samples.
  task_sources: [ground_grid, operator_review, frontiers, rock_candidates, dense_ground_samples]
  # Task kind -> the behaviour that executes it (kinds without one: visit).
  behaviours:
    exploration: explore
    rock_candidate: context_image
    rock_analysis: rock_analysis
    ground_analysis: ground_analysis
    recharge: recharge
  evaluation: [coverage, robots, tasks, science, comms, reliability]
  recording: [robots, coverage, tasks, paths, lidar, utilities, maps, log, onboard_camera]
