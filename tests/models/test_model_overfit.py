"""cpu-tiny memorizes one fixed batch: the whole model (encoders, transformer, heads) learns."""

import torch

from xembody.models.policy_model import PolicyModel


def _fixed_batch(cfg, n=8):
    g = torch.Generator().manual_seed(1)
    s = cfg.image_size
    # Each sample: a noisy image of its own colour, and a gently sloped action chunk.
    color = torch.rand(n, 1, 1, 1, 3, generator=g) * 200
    obs = (color + torch.rand(n, cfg.num_frames, s, s, 3, generator=g) * 55).to(torch.uint8)
    goal = (color[:, 0] + torch.rand(n, s, s, 3, generator=g) * 55).to(torch.uint8)
    ramp = torch.linspace(0, 1, cfg.chunk).view(1, -1, 1)
    start = torch.rand(n, 1, 7, generator=g) * 1.6 - 0.8
    slope = torch.rand(n, 1, 7, generator=g) * 0.4 - 0.2
    return {
        "obs": obs, "goal": goal, "goal_mask": torch.zeros(n, dtype=torch.bool),
        "actions": start + slope * ramp, "action_pad": torch.zeros(n, cfg.chunk, dtype=torch.bool),
        "distance": torch.arange(n).float() * 3 + 20,
    }


def _fit(cfg, steps, lr):
    torch.manual_seed(0)
    model = PolicyModel(cfg)
    batch = _fixed_batch(cfg)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    # Constant, then a linear decay to 0 over the last quarter.
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda i: min(1.0, 4 * (1 - i / steps)))
    losses = []
    for _ in range(steps):
        out = model(batch)
        opt.zero_grad()
        out["loss"].backward()
        opt.step()
        sched.step()
        losses.append(out["loss"].item())
    return model.eval(), batch, losses


def _predict(model, batch):
    with torch.no_grad():
        z = model.encode(batch["obs"], batch["goal"], batch["goal_mask"])
        samples = model.sample_actions(z, 4, torch.Generator().manual_seed(0))
        return samples, model.predict_distance(z)


def _check_samples(samples, batch, max_mae):
    target = batch["actions"].unsqueeze(1)
    mae = (samples - target).abs().mean().item()
    # Against another sample's chunk the error is large: the actions follow the images.
    shuffled = (samples - target.roll(1, dims=0)).abs().mean().item()
    assert mae < max_mae, f"sampled-action MAE {mae:.3f}"
    assert shuffled > 3 * mae, (mae, shuffled)


def test_diffusion_head_overfits_one_batch(tiny_cfg):
    # 8 (noise, step) draws per sample steady the gradient; 300 steps take ~15 s on 1 core.
    model, batch, losses = _fit(tiny_cfg.replace(noise_draws=8), 300, 3e-3)
    samples, distance = _predict(model, batch)
    assert losses[0] > 1.0
    assert sum(losses[-20:]) / 20 < 0.03, losses[-20:]
    _check_samples(samples, batch, max_mae=0.1)
    assert (distance - batch["distance"]).abs().mean() < 2.0


def test_sample_predicting_diffusion_head_overfits_one_batch(tiny_cfg):
    # The loss is the chunk's own squared error: it starts near the actions' mean square.
    model, batch, losses = _fit(tiny_cfg.replace(diffusion_prediction="sample", noise_draws=2),
                                150, 3e-3)
    samples, _ = _predict(model, batch)
    assert sum(losses[-20:]) / 20 < 0.3 * losses[0], (losses[0], losses[-20:])
    _check_samples(samples, batch, max_mae=0.1)


def test_discrete_head_overfits_one_batch(tiny_cfg):
    model, batch, losses = _fit(tiny_cfg.replace(head="discrete"), 120, 3e-3)
    assert losses[0] > 5.0  # ~log(256) + lambda * distance error
    assert sum(losses[-10:]) / 10 < 0.1, losses[-10:]
    samples, distance = _predict(model, batch)
    # Bin centers are within half a bin (1/256) of the target once the right bin wins.
    _check_samples(samples, batch, max_mae=0.03)
    assert (distance - batch["distance"]).abs().mean() < 2.0
    # Drawing bins from the learned, now peaked distribution lands in nearly the same place.
    model.action_head.sampling = "sample"
    drawn, _ = _predict(model, batch)
    _check_samples(drawn, batch, max_mae=0.05)
