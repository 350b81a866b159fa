# Does navigation help manipulation? The paper's manipulation table: the WidowX's success on
# its five tasks for a policy trained on manipulation data alone and co-trained with
# navigation (GNM), driving (BDD100K) or both, at the paper's 50/50 manipulation/navigation
# rule. Here every dataset is a simulator recording (`xembody sim list`): the WidowX's training
# tasks for manipulation, the GNM robots' training scenes for GNM, the car for driving.
# At budget 1 each arm trains cpu-small for 4,000 steps and evaluates 5 tasks x 50 episodes:
# 70 minutes in all on 2 CPU cores (recording 16, then 12-13.5 training + 1-1.5 evaluation
# per arm; results in docs/studies.md). `xembody study nav_helps_manip --budget 0.01` checks
# it in minutes.
title: "Does navigation help manipulation?"
reproduces: "the paper's manipulation table (WidowX success on two-object reach, cluttered grasp, novel cluttered grasp, toy kitchen and shelf; rows Manip-only, GNM + Manip, Driving + Manip, GNM + Driving + Manip)"
limitations:
  - "simulator stand-ins for the paper's datasets (its 18 real datasets, configs/mixtures/paper.yaml, are no input of a study yet) and CPU scale (cpu-small, 4,000 steps) instead of its models and steps"
workers: 2
datasets:                     # recorded once into runs/studies/_data, shared by every arm and study
  # manipulation: the WidowX's training tasks (novel_cluttered_grasp is held out: evaluation only)
  - {embodiment: widowx, task: two_object_reach, episodes: 1000}
  - {embodiment: widowx, task: cluttered_grasp, episodes: 1500}
  - {embodiment: widowx, task: toy_kitchen, episodes: 1000}
  - {embodiment: widowx, task: shelf, episodes: 1000}
  - {embodiment: widowx, task: pick_place, episodes: 500}
  # GNM: the stand-ins of its families (GO Stanford / SACSoN, SCAND, RECON, Seattle / TartanDrive)
  - {embodiment: locobot, task: indoor, episodes: 400, runs_per_route: 4, excursion_rate: 0.2}
  - {embodiment: jackal, task: sidewalk, episodes: 200, excursion_rate: 0.2}
  - {embodiment: jackal, task: offroad, episodes: 200, excursion_rate: 0.2}
  - {embodiment: go1, task: trail, episodes: 200, excursion_rate: 0.2}
  # driving: the BDD100K stand-in
  - {embodiment: car, task: road, episodes: 100}
train:                        # every arm's training config (docs/training.md)
  preset: cpu-small
  steps: 4000
  batch_size: 64
  model: {noise_draws: 1, diffusion_prediction: sample}
  optim: {lr: 3.0e-4, warmup_steps: 200, ema_decay: 0.999}
  data:
    sampling: {goal_min: 20, goal_max: 40, navigation_goal_range: [0, 20], goal_mask_prob: 0.25,
               views: wrist_only, short_episodes: keep}
arms:
  - name: Manip-only
    datasets: &manip {sim_widowx_two_object_reach: 1.0, sim_widowx_cluttered_grasp: 1.5,
                      sim_widowx_toy_kitchen: 1.0, sim_widowx_shelf: 1.0, sim_widowx_pick_place: 0.5}
  - name: GNM + Manip
    datasets: {<<: *manip, sim_locobot_indoor: 1.0, sim_jackal_sidewalk: 1.0,
               sim_jackal_offroad: 1.0, sim_go1_trail: 1.0}
    balance: {manipulation: 0.5, navigation: 0.5}   # navigation by trajectories (the paper's rule)
  - name: Driving + Manip
    datasets: {<<: *manip, sim_car_road: 1.0}
    balance: {manipulation: 0.5, navigation: 0.5}
  - name: GNM + Driving + Manip
    datasets: {<<: *manip, sim_locobot_indoor: 1.0, sim_jackal_sidewalk: 1.0,
               sim_jackal_offroad: 1.0, sim_go1_trail: 1.0, sim_car_road: 1.0}
    balance: {manipulation: 0.5, navigation: 0.5}
eval:                         # the same seeds (from 100000) for every arm
  suite: manipulation         # two_object_reach, cluttered_grasp, novel_cluttered_grasp, toy_kitchen, shelf
  episodes: 50
  videos: 2
