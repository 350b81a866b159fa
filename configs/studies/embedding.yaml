# Embedding analysis: why navigation data helps a manipulator. The paper fits its pooled
# transformer features to the number of steps to the goal (CCA R^2, Novel Cluttered Grasp:
# 0.740 co-trained against 0.703 manipulation only). Per arm, `xembody model embedding`'s
# analysis (docs/eval.md) on the same episodes: novel-object grasps recorded for this probe only
# (no arm trains on them, so every episode is held out) and the held-out episodes of the
# training-object grasps; beside it the closed-loop Novel Cluttered Grasp success.
# Not run yet. At budget 1: 2 arms x 4,000 cpu-small steps, 20 grasps and the probe each.
title: "Embedding analysis: does co-training make the embedding read the steps to the goal?"
reproduces: "the paper's embedding analysis (R^2 between the embedding and the steps to the goal on Novel Cluttered Grasp, manipulation-only against co-trained)"
limitations:
  - "simulator stand-ins and CPU scale; docs/eval.md measured the same analysis at this scale (held-out R^2 0.839 grasp alone, 0.843 co-trained)"
workers: 2
datasets:
  - {embodiment: widowx, task: cluttered_grasp, episodes: 1500}
  - {embodiment: locobot, task: indoor, episodes: 800, runs_per_route: 4, excursion_rate: 0.2}
  # the probe's novel objects: recorded from seed 50000, trained on by no arm
  - {embodiment: widowx, task: novel_cluttered_grasp, episodes: 100, seed_start: 50000}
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
    datasets: {sim_widowx_cluttered_grasp: 1.0}
  - name: GNM + Manip
    datasets: {sim_widowx_cluttered_grasp: 1.0, sim_locobot_indoor: 1.0}
    balance: {manipulation: 0.5, navigation: 0.5}
eval:
  suite: manipulation
  tasks: [widowx/novel_cluttered_grasp]
  episodes: 20
  videos: 2
embedding:
  datasets: [sim_widowx_novel_cluttered_grasp]
  split: train                # the whole recording: no arm trains on it
  episodes: 100
  per_episode: 16
