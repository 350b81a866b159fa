# Third-person co-training: does training on the arms' third-person views as well (a camera
# drawn per sample among the usable views, `data.sampling.views: all`) help a policy that acts
# from the wrist camera? The paper's egocentric setup trains on the wrist view only
# (`views: wrist_only`). The WidowX records both views; evaluation always sees the wrist.
# At budget 1: 2 arms x 4,000 cpu-small steps, 5 tasks x 50 episodes each; the wrist-only arm
# is action_head's diffusion arm (the same fingerprint: trained once, linked in).
title: "Third-person co-training: wrist and third-person views against wrist only"
reproduces: "the paper's third-person co-training ablation (WidowX success from the wrist camera, trained on wrist + third-person views against wrist only)"
limitations:
  - "one arm's two views (the WidowX's) instead of the paper's third-person datasets, and CPU scale"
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
  - name: Wrist only
    datasets: &mix {sim_widowx_two_object_reach: 1.0, sim_widowx_cluttered_grasp: 1.5,
                    sim_widowx_toy_kitchen: 1.0, sim_widowx_shelf: 1.0, sim_widowx_pick_place: 0.5,
                    sim_locobot_indoor: 1.0, sim_jackal_sidewalk: 1.0}
    balance: &half {manipulation: 0.5, navigation: 0.5}
  - name: Wrist + third-person
    datasets: *mix
    balance: *half
    train: {data: {sampling: {views: all}}}
eval:
  suite: manipulation
  episodes: 50
  videos: 2
  agent: {camera: wrist}
