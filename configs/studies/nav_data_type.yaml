# What type of navigation data helps? The paper co-trains manipulation with one GNM family at a
# time (indoor, sidewalk, trail, offroad) and compares the arm's success. Each family is
# recorded here by the robot that stands in for its datasets (`xembody sim list`): LoCoBot
# indoors (GO Stanford / SACSoN), Jackal on sidewalks (SCAND) and off road (RECON), Go1 on
# trails (Seattle / TartanDrive), the same number of trajectories each.
# Not run yet. At budget 1: 5 arms x 4,000 cpu-small steps, 5 tasks x 20 episodes each.
title: "What type of navigation data helps?"
reproduces: "the paper's table of navigation data types (WidowX success co-trained with each GNM family: indoor, sidewalk, trail, offroad)"
limitations:
  - "one simulated robot per family instead of the paper's datasets, and CPU scale"
workers: 2
datasets:
  - {embodiment: widowx, task: two_object_reach, episodes: 1000}
  - {embodiment: widowx, task: cluttered_grasp, episodes: 1500}
  - {embodiment: widowx, task: toy_kitchen, episodes: 1000}
  - {embodiment: widowx, task: shelf, episodes: 1000}
  - {embodiment: widowx, task: pick_place, episodes: 500}
  - {embodiment: locobot, task: indoor, episodes: 400, excursion_rate: 0.2}
  - {embodiment: jackal, task: sidewalk, episodes: 400, excursion_rate: 0.2}
  - {embodiment: go1, task: trail, episodes: 400, excursion_rate: 0.2}
  - {embodiment: jackal, task: offroad, episodes: 400, excursion_rate: 0.2}
train:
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
  - name: Indoor + Manip
    datasets: {<<: *manip, sim_locobot_indoor: 1.0}
    balance: &half {manipulation: 0.5, navigation: 0.5}
  - name: Sidewalk + Manip
    datasets: {<<: *manip, sim_jackal_sidewalk: 1.0}
    balance: *half
  - name: Trail + Manip
    datasets: {<<: *manip, sim_go1_trail: 1.0}
    balance: *half
  - name: Offroad + Manip
    datasets: {<<: *manip, sim_jackal_offroad: 1.0}
    balance: *half
eval:
  suite: manipulation
  episodes: 20
  videos: 2
