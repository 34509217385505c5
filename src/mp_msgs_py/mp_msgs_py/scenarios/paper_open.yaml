# The paper's Section V run without obstacles (the variant the notes ask for).
# platforms, two targets entering at different places, headings and speeds.
# Units: metres, seconds, radians (REP 103); positions in the map frame.
name: paper_section_v_open
# How the pursuers are used (the planner's strategy; its parameter overrides this):
# paper, the paper's method, so that this run is its Section V narrative. Without the
# field a scenario plays catch, the project's default (see the README's strategy section).
strategy: paper

workspace:
  # Convex polygon S (either orientation; stored counter-clockwise).
  boundary: [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]]
  # Convex obstacles inside S. They block robots, not sensing: targets pass over them.
  obstacles: []

# Unicycle pursuers: pose [x, y, theta], square platform side, disc sensor radius,
# input bounds |v| <= v_max (m/s), |w| <= w_max (rad/s).
pursuers:
  - {pose: [2.5, 2.5, 0.0], platform_side: 0.25, sensor_radius: 1.5, v_max: 0.5, w_max: 1.0}
  - {pose: [7.5, 7.5, 3.1416], platform_side: 0.25, sensor_radius: 1.25, v_max: 0.5, w_max: 1.0}
  - {pose: [7.5, 2.5, 1.5708], platform_side: 0.25, sensor_radius: 1.0, v_max: 0.5, w_max: 1.0}
  - {pose: [2.5, 7.5, -1.5708], platform_side: 0.25, sensor_radius: 1.0, v_max: 0.5, w_max: 1.0}
  - {pose: [5.0, 5.0, 0.0], platform_side: 0.25, sensor_radius: 1.0, v_max: 0.5, w_max: 1.0}

# Evaders: straight lines at constant velocity, speeds in [v_min, v_max] (v_max must be
# below every pursuer's v_max). Scripted entries: time, point on the boundary, inward
# heading, speed. An optional `random` block draws more from the paper's entry model:
#   random: {rate: 0.02, max_count: 5, seed: 7, t_start: 0.0, t_end: 60.0}
targets:
  v_min: 0.05
  v_max: 0.3
  scripted:
    - {t_enter: 2.0, entry: [0.0, 3.0], heading: 0.2915, speed: 0.2}
    - {t_enter: 12.0, entry: [10.0, 8.6], heading: -2.6, speed: 0.18}

# Disc sensors: sampling rate (Hz), position noise sigma (m), probability of detection,
# false alarms per second per sensor (uniform in the disc).
sensing: {rate: 10.0, noise_sigma: 0.05, p_detect: 1.0, clutter_rate: 0.0}

# Track-before-detect: detection events (passes through a disc) to confirm a track.
tracking: {k_confirm: 3}
# Coverage P_S^k used to place the sensors: detections required per track.
coverage: {k: 2}
# Capture: distance below `threshold` (m) for `timeframe` (s).
capture: {threshold: 0.25, timeframe: 0.5}
# Reward R = w1 P_R + w2 dP_S^k - w3 d. The paper uses w1 = w2 = w3 = 1, with which an
# observation is worth one metre of travel, so no sensor goes further than about a metre to
# observe a hypothesised track; w1 = 5 lets the best sensor travel to observe it, as the
# paper's narrative has it (the benchmark shows the weights' effect).
rewards: {w1: 5.0, w2: 1.0, w3: 1.0}
# Integration step (s; must divide the sensor period), run length (s), seed of all noise.
simulation: {duration: 120.0, step: 0.05, seed: 1}
