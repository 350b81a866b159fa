# Does manipulation help navigation? The paper's navigation figure: success per robot (LoCoBot,
# Jackal, Go1, Tello) in the two held-out office scenes for a policy trained on GNM alone,
# co-trained with manipulation, and with manipulation and driving. Navigation runs by a
# topological map with the distance head (docs/eval.md), so the training takes the settings
# that made the distance head localize in this simulator (docs/eval.md, layer 9: goals 0-20,
# far and place goals, augmentation, a 21-bin distance head at weight 1.0), and the LoCoBot
# data its recovery excursions and 4 runs per route.
# Not run yet. At budget 1: 3 arms x 4,000 cpu-small steps, then 8 cells x 20 episodes each.
title: "Does manipulation help navigation?"
reproduces: "the paper's navigation figure (success per robot in the office hallway and kitchen; bars GNM-only, GNM + Manip, GNM + Driving + Manip)"
limitations:
  - "at CPU scale a LoCoBot-only policy reaches the hallway's goal on 60-80% of runs, but every LoCoBot + Jackal + Go1 policy trained so far on 0-65% per cell (a mean of 18-20%), its distance head not localizing in closed loop (docs/eval.md, \"Twice the steps, and a token per robot\"): at budget 1 the arms may differ in route progress and collisions only"
  - "simulator stand-ins for GNM, BDD100K and the manipulation datasets, at CPU scale"
workers: 2
datasets:
  - {embodiment: locobot, task: indoor, episodes: 800, runs_per_route: 4, excursion_rate: 0.2}
  - {embodiment: jackal, task: sidewalk, episodes: 200, runs_per_route: 4, excursion_rate: 0.2}
  - {embodiment: jackal, task: offroad, episodes: 200, runs_per_route: 4, excursion_rate: 0.2}
  - {embodiment: go1, task: trail, episodes: 200, runs_per_route: 4, excursion_rate: 0.2}
  - {embodiment: car, task: road, episodes: 100}
  - {embodiment: widowx, task: two_object_reach, episodes: 1000}
  - {embodiment: widowx, task: cluttered_grasp, episodes: 1500}
  - {embodiment: widowx, task: toy_kitchen, episodes: 1000}
  - {embodiment: widowx, task: shelf, episodes: 1000}
  - {embodiment: widowx, task: pick_place, episodes: 500}
train:
  preset: cpu-small
  steps: 4000
  batch_size: 64
  model: {noise_draws: 1, diffusion_prediction: sample, distance_bins: 21, distance_weight: 1.0}
  optim: {lr: 3.0e-4, warmup_steps: 200, ema_decay: 0.999}
  data:
    sampling:
      goal_min: 20
      goal_max: 40
      navigation_goal_range: [0, 20]
      navigation_far_goal_prob: 0.2
      navigation_place_goal_prob: 0.5
      navigation_place_goal_actions: false   # place goals teach the distance only (docs/eval.md, layer 14)
      goal_mask_prob: 0.25
      views: wrist_only
      short_episodes: keep
      augment: {domains: navigation, goal_shift_px: 4, goal_shift_scope: distance_only, brightness: 0.3, contrast: 0.35, saturation: 0.2}
arms:
  - name: GNM-only
    datasets: &gnm {sim_locobot_indoor: 1.0, sim_jackal_sidewalk: 1.0, sim_jackal_offroad: 1.0,
                    sim_go1_trail: 1.0}
    balance: {navigation: 1.0}                      # by trajectories, as the paper's rule
  - name: GNM + Manip
    datasets: &gnm_manip {<<: *gnm, sim_widowx_two_object_reach: 1.0, sim_widowx_cluttered_grasp: 1.5,
                          sim_widowx_toy_kitchen: 1.0, sim_widowx_shelf: 1.0, sim_widowx_pick_place: 0.5}
    balance: {manipulation: 0.5, navigation: 0.5}
  - name: GNM + Driving + Manip
    datasets: {<<: *gnm_manip, sim_car_road: 1.0}
    balance: {manipulation: 0.5, navigation: 0.5}
eval:
  suite: navigation           # locobot, jackal, go1, tello x eval_hallway, eval_kitchen (held-out scenes)
  episodes: 20
  videos: 2
  agent: {node_spacing_s: 1.0, close_threshold: 3.0}
