# A check of the study runner, not a study of the paper: two tiny arms (two-object reaching
# alone, and with a little LoCoBot navigation), cpu-tiny at 32 px, 20 steps, 2 evaluation
# episodes. About a minute on 2 CPU cores; the tests run it (tests/studies/).
title: "Smoke: two-object reaching alone and with LoCoBot navigation"
reproduces: "nothing (a check of the runner)"
limitations:
  - "a check of the runner: its numbers mean nothing"
workers: 1
datasets:
  - {embodiment: widowx, task: two_object_reach, episodes: 12, image_size: 32}
  - {embodiment: locobot, task: indoor, episodes: 3, image_size: 32, excursion_rate: 0.2}
train:
  preset: cpu-tiny
  steps: 20
  batch_size: 8
  model: {unet_dims: [16, 32]}
  val_samples: 16
  threads: 1         # one thread: much faster than two on a machine busy with other work
  optim: {lr: 1.0e-3, warmup_steps: 4}
  data:
    sampling: {goal_min: 4, goal_max: 8, navigation_goal_range: [0, 20], goal_mask_prob: 0.25,
               views: wrist_only, short_episodes: keep, val_fraction: 0.3}
arms:
  - name: Reach-only
    datasets: {sim_widowx_two_object_reach: 1.0}
  - name: Reach + LoCoBot
    datasets: {sim_widowx_two_object_reach: 1.0, sim_locobot_indoor: 1.0}
    balance: {manipulation: 0.5, navigation: 0.5}
eval:
  suite: manipulation
  tasks: [widowx/two_object_reach]
  episodes: 2
  videos: 1
embedding:
  datasets: [sim_widowx_two_object_reach]
  episodes: 4
  per_episode: 4
