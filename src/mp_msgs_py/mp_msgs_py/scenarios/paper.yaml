# The paper's Section V run: a 10 m x 10 m square, five disc sensors on 0.25 m square
# platforms, two targets entering at different places, headings and speeds.
# Units: metres, seconds, radians (REP 103); positions in the map frame.
name: paper_section_v
# How the pursuers are used (the planner's strategy; its parameter overrides this):
# paper, the paper's method, so that this run is its Section V narrative. Without the
# field a scenario plays catch, the project's default (see the README's strategy section).
strategy: paper

workspace:
  # Convex polygon S (either orientation; stored counter-clockwise).
  boundary: [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]]
  # Convex obstacles inside S. They block robots, not sensing: targets pass over them.
  obstacles:
    - [[4.2, 1.2], [5.8, 1.2], [5.8, 2.0], [4.2, 2.0]]
    - [[1.0, 4.5], [2.2, 4.5], [1.6, 5.6]]
    - [[7.6, 4.4], [8.8, 4.8], [8.4, 5.8], [7.4, 5.4]]
    - [[4.4, 8.0], [5.6, 8.0], [5.6, 8.8], [4.4, 8.8]]

# Unicycle pursuers: pose [x, y, theta], square platform side, disc sensor radius,
# input bounds |v| <= v_max (m/s), |w| <= w_max (rad/s). The positions maximise P_S^2 with
# platforms at least 2 m apart (`place_sensors paper --seed 1 --margin 2.0`: 0.319, the
# same from seeds 2 and 3 in other corners; the hand placement of the first version reached
# 0.152). Without the margin the optimum piles three sensors into one corner and two into
# another (0.391), as the design notes warn.
pursuers:
  - {pose: [7.154, 4.253, 3.1416], platform_side: 0.25, sensor_radius: 1.5, v_max: 0.5, w_max: 1.0}
  - {pose: [6.692, 0.790, 0.0], platform_side: 0.25, sensor_radius: 1.25, v_max: 0.5, w_max: 1.0}
  - {pose: [9.472, 3.259, 3.1416], platform_side: 0.25, sensor_radius: 1.0, v_max: 0.5, w_max: 1.0}
  - {pose: [5.128, 2.552, 1.5708], platform_side: 0.25, sensor_radius: 1.0, v_max: 0.5, w_max: 1.0}
  - {pose: [9.042, 0.943, 1.5708], platform_side: 0.25, sensor_radius: 1.0, v_max: 0.5, w_max: 1.0}

# Evaders: straight lines at constant velocity, speeds in [v_min, v_max] (v_max must be
# below every pursuer's v_max). Scripted entries: time, point on the boundary, inward
# heading, speed. An optional `random` block draws more from the paper's entry model:
#   random: {rate: 0.02, max_count: 5, seed: 7, t_start: 0.0, t_end: 60.0}
targets:
  v_min: 0.05
  v_max: 0.3
  # Chosen for the paper's narrative with the sensors above: each target crosses two discs
  # while the sensors stand still, then heads where no sensor is (found by a search over
  # entries of the random model with the tracker in the loop: benchmarks/search_narrative.py,
  # whose defaults print these two).
  scripted:
    - {t_enter: 2.0, entry: [10.0, 1.96], heading: -3.0177, speed: 0.158}
    - {t_enter: 15.0, entry: [8.389, 0.0], heading: 1.6660, speed: 0.102}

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
