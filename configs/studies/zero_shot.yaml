# Zero-shot embodiments: robots never in the training data. Egg Nav/Pick/Place on the mobile
# ALOHA stand-in (the base navigates by a map on its forward camera, the arm grasps on the
# wrist camera in the WidowX's action units; each phase a row, docs/eval.md) and the DJI Tello
# stand-in (a wide, distorting lens, flying the held-out office scenes with corner markers).
# Not run yet. At budget 1: 2 arms x 4,000 cpu-small steps, then the egg episode and the two
# Tello scenes x 20 episodes each.
title: "Zero-shot embodiments: Egg Nav/Pick/Place and the Tello"
reproduces: "the paper's zero-shot rows (Egg Nav / Pick / Place on the mobile manipulator; the Tello's navigation success)"
limitations:
  - "the Tello reached 0-5% of its goals zero-shot with every navigation checkpoint trained so far at CPU scale, and multi-robot policies 0-65% per cell, a mean of 18-20% (docs/eval.md), so the Nav phase and the Tello may score near 0 for both arms at budget 1"
  - "simulator stand-ins for the mobile ALOHA and the Tello"
workers: 2
datasets:
  - {embodiment: widowx, task: two_object_reach, episodes: 1000}
  - {embodiment: widowx, task: cluttered_grasp, episodes: 1500}
  - {embodiment: widowx, task: toy_kitchen, episodes: 1000}
  - {embodiment: widowx, task: shelf, episodes: 1000}
  - {embodiment: widowx, task: pick_place, episodes: 500}
  - {embodiment: locobot, task: indoor, episodes: 800, runs_per_route: 4, excursion_rate: 0.2}
  - {embodiment: jackal, task: sidewalk, episodes: 200, runs_per_route: 4, excursion_rate: 0.2}
  - {embodiment: go1, task: trail, episodes: 200, runs_per_route: 4, excursion_rate: 0.2}
  - {embodiment: car, task: road, episodes: 100}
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
  - name: GNM + Manip
    datasets: &gnm_manip {sim_widowx_two_object_reach: 1.0, sim_widowx_cluttered_grasp: 1.5,
                          sim_widowx_toy_kitchen: 1.0, sim_widowx_shelf: 1.0, sim_widowx_pick_place: 0.5,
                          sim_locobot_indoor: 1.0, sim_jackal_sidewalk: 1.0, sim_go1_trail: 1.0}
    balance: &half {manipulation: 0.5, navigation: 0.5}
  - name: GNM + Driving + Manip
    datasets: {<<: *gnm_manip, sim_car_road: 1.0}
    balance: *half
eval:
  suite: all
  tasks: [mobile_aloha/egg, tello/eval_hallway, tello/eval_kitchen]
  episodes: 20
  videos: 2
