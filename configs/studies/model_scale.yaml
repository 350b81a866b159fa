# Model scale: the paper's table of architectures by parameter count (27M ... 186M; the
# presets paper-27m ... paper-186m, docs/model.md, `xembody model summary --preset NAME`),
# each trained on the same mixture and evaluated on the same seeds. The paper presets see 96 px
# images with a 5-frame context through EfficientNet encoders: a GPU job (the CPU presets train
# at about 3 steps/s; these are 12-85x their FLOPs). The steps and batch below are a GPU budget
# chosen for this config, not the paper's schedule.
# Not run yet.
title: "Model scale: success by parameter count"
reproduces: "the paper's table of architectures by parameter count (27M, 56M, 66M, 112M, 176M, 186M), by success on the WidowX tasks"
limitations:
  - "needs a GPU (every arm is an EfficientNet model at 96 px); on this project's 2-core CPU machine only --budget smoke runs are practical"
  - "simulator stand-ins for the paper's datasets; its training schedule is not reproduced (steps and batch here are this config's choice)"
workers: 4
datasets:
  - {embodiment: widowx, task: two_object_reach, episodes: 1000, image_size: 96}
  - {embodiment: widowx, task: cluttered_grasp, episodes: 1500, image_size: 96}
  - {embodiment: widowx, task: toy_kitchen, episodes: 1000, image_size: 96}
  - {embodiment: widowx, task: shelf, episodes: 1000, image_size: 96}
  - {embodiment: widowx, task: pick_place, episodes: 500, image_size: 96}
  - {embodiment: locobot, task: indoor, episodes: 400, image_size: 96, excursion_rate: 0.2}
  - {embodiment: jackal, task: sidewalk, episodes: 200, image_size: 96, excursion_rate: 0.2}
  - {embodiment: car, task: road, episodes: 100, image_size: 96}
train:
  preset: paper-27m
  steps: 20000
  batch_size: 256
  optim: {lr: 1.0e-4, warmup_steps: 500}
  data:
    sampling: {goal_min: 20, goal_max: 40, navigation_goal_range: [0, 20], goal_mask_prob: 0.5,
               views: wrist_only, short_episodes: keep}
arms:
  - name: 27M
    datasets: &mix {sim_widowx_two_object_reach: 1.0, sim_widowx_cluttered_grasp: 1.5,
                    sim_widowx_toy_kitchen: 1.0, sim_widowx_shelf: 1.0, sim_widowx_pick_place: 0.5,
                    sim_locobot_indoor: 1.0, sim_jackal_sidewalk: 1.0, sim_car_road: 1.0}
    balance: &half {manipulation: 0.5, navigation: 0.5}
    train: {preset: paper-27m}
  - {name: 56M, datasets: *mix, balance: *half, train: {preset: paper-56m}}
  - {name: 66M, datasets: *mix, balance: *half, train: {preset: paper-66m}}
  - {name: 112M, datasets: *mix, balance: *half, train: {preset: paper-112m}}
  - {name: 176M, datasets: *mix, balance: *half, train: {preset: paper-176m}}
  - {name: 186M, datasets: *mix, balance: *half, train: {preset: paper-186m}}
eval:
  suite: manipulation
  episodes: 20
  videos: 2
