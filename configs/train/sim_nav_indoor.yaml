# The navigation-only policy of docs/eval.md ("The navigation suite per robot"): cpu-small on
# LoCoBot + Jackal + Go1 indoor data, the demo's sampling (goals 0-20 steps, a quarter hidden,
# steps drawn by their turn) and model settings (sample prediction, one noise draw, the
# distance as 21 bins). 8,000 steps at batch 64: about an hour on 2 CPU cores.
data:
  mixture: ../mixtures/sim_nav_indoor.yaml
  num_workers: auto
  frame_cache: true
  sampling:
    navigation_goal_range: [0, 20]
    navigation_turn_weight: 2.0
    goal_mask_prob: 0.25
preset: cpu-small
model: {noise_draws: 1, diffusion_prediction: sample, distance_bins: 21, distance_weight: 1.0}
steps: 8000
batch_size: 64
optim: {lr: 3.0e-4, warmup_steps: 200, ema_decay: 0.999}
log_every: 50
val_every: 4000
val_samples: 128
ckpt_every: 1000
keep_checkpoints: 10
out_dir: runs/sim_nav_indoor
