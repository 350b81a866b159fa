# Discretized vs diffusion head: the paper's action-head ablation. The diffusion head (a
# conditional 1-D U-Net, DDPM, docs/model.md) against the RT-1-style discrete head (256 bins
# per action entry, cross-entropy; `model.head: discrete`), on the same mixture and steps.
# At budget 1: 2 arms x 4,000 cpu-small steps, 5 tasks x 50 episodes each (the seeds of
# nav_helps_manip).
title: "Discretized vs diffusion action head"
reproduces: "the paper's action-head ablation (WidowX success with the diffusion head against a discretized head)"
limitations:
  - "simulator stand-ins and CPU scale"
workers: 2
datasets:
  - {embodiment: widowx, task: two_object_reach, episodes: 1000}
  - {embodiment: widowx, task: cluttered_grasp, episodes: 1500}
  - {embodiment: widowx, task: toy_kitchen, episodes: 1000}
  - {embodiment: widowx, task: shelf, episodes: 1000}
  - {embodiment: widowx, task: pick_place, episodes: 500}
  - {embodiment: locobot, task: indoor, episodes: 400, runs_per_route: 4, excursion_rate: 0.2}
  - {embodiment: jackal, task: sidewalk, episodes: 200, excursion_rate: 0.2}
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
  - name: Diffusion head
    datasets: &mix {sim_widowx_two_object_reach: 1.0, sim_widowx_cluttered_grasp: 1.5,
                    sim_widowx_toy_kitchen: 1.0, sim_widowx_shelf: 1.0, sim_widowx_pick_place: 0.5,
                    sim_locobot_indoor: 1.0, sim_jackal_sidewalk: 1.0}
    balance: &half {manipulation: 0.5, navigation: 0.5}
  - name: Discretized head
    datasets: *mix
    balance: *half
    # noise_draws: diffusion (noise, step) draws per sample; the discrete head draws no noise
    train: {model: {head: discrete, noise_draws: 1}}
eval:
  suite: manipulation
  episodes: 50
  videos: 2
