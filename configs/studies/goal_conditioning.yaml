# Is goal conditioning important? The paper's ablation: the same policy with the goal image
# (GC) and without it (UC: `model.goal_conditioned: false` builds no goal encoder and no goal
# token, docs/model.md), on Novel Cluttered Grasp, where the goal image is what tells the arm
# which of the unseen objects to pick. Both arms train on the WidowX's tasks with GNM
# navigation, at the 50/50 rule.
# At budget 1: 2 arms x 4,000 cpu-small steps, 50 novel-object grasps each; the GC arm is
# action_head's diffusion arm (the same fingerprint: trained once, linked in).
title: "Is goal conditioning important?"
reproduces: "the paper's goal-conditioning ablation (Novel Cluttered Grasp success, goal-conditioned against unconditioned)"
limitations:
  - "simulator stand-ins and CPU scale; at CPU scale the goal-conditioned policy grasped 1 of 30 novel objects so far (docs/model.md), so the arms may not separate"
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
  - name: GC
    datasets: &mix {sim_widowx_two_object_reach: 1.0, sim_widowx_cluttered_grasp: 1.5,
                    sim_widowx_toy_kitchen: 1.0, sim_widowx_shelf: 1.0, sim_widowx_pick_place: 0.5,
                    sim_locobot_indoor: 1.0, sim_jackal_sidewalk: 1.0}
    balance: &half {manipulation: 0.5, navigation: 0.5}
    note: "goal image shown (hidden in 25% of the samples, as every other study trains)"
  - name: UC
    datasets: *mix
    balance: *half
    train: {model: {goal_conditioned: false}}
    note: "no goal: the model never sees one"
eval:
  suite: manipulation
  tasks: [widowx/novel_cluttered_grasp]
  episodes: 50
  videos: 2
