"""Validation on held-out episodes: action MSE and distance MAE, goal shown and hidden, overall
and per domain, and the distance MAE to other held-out runs' frames of the same place.

Runs on rank 0 with the EMA weights (:func:`xembody.train.loop.train` calls it); the samples
are the same at every call (the loader is seeded with ``config.seed``).
"""

from __future__ import annotations

import torch

from xembody.data.alignment import SIDEWAYS
from xembody.data.loader import make_loader
from xembody.data.mixture import Mixture
from xembody.data.registry.spec import DOMAINS
from xembody.train.config import TrainConfig
from xembody.train.runtime import Runtime, to_device


@torch.no_grad()
def validate(model: torch.nn.Module, mixture: Mixture, config: TrainConfig, runtime: Runtime,
             batch_size: int) -> dict[str, float]:
    """Action MSE (normalized units, unpadded entries) and distance MAE (steps) on held-out
    episodes, with the goal shown and with it hidden. The same samples every time.

    Keys ``action_mse_goal``, ``action_mse_no_goal``, ``distance_mae_goal``,
    ``distance_mae_no_goal`` cover every sample; the same four prefixed by a domain
    (``manipulation/action_mse_goal`` ...) cover that domain's samples, so one can see in
    which domain the policy uses the goal (shown < hidden) and in which it ignores it. These
    samples never take place goals. Where held-out runs pass the same places
    (:mod:`xembody.data.places`), ``distance_mae_place`` and ``navigation/distance_mae_place``
    are the distance MAE, goal shown, with the goal image taken from ANOTHER held-out run at
    the place (what a map is to the run navigating by it), over ``val_samples`` more samples.

    ``navigation/turn_gain_goal`` and ``navigation/turn_gain_no_goal`` (navigation samples
    only): the least-squares slope of the sampled chunk's summed sideways motion (unified dim
    1, over unpadded steps) on the label's, ``sum(pred * label) / sum(label^2)``. 1 = the head
    turns as much as the data does, 0 = it drives straight whatever the data does; a sampling
    draw's scatter averages out of the slope, so one draw per sample measures it.
    """
    model.eval()
    own = mixture.with_sampling(navigation_place_goal_prob=0.0)
    loader, _ = make_loader(own, batch_size, seed=config.seed, split="val",
                            num_samples=config.val_samples, num_workers=0)
    sums: dict[str, float] = {}

    def add(key: str, value: torch.Tensor) -> None:
        sums[key] = sums.get(key, 0.0) + float(value)

    generator = torch.Generator(device=runtime.device).manual_seed(config.seed)
    for batch in loader:
        batch = to_device(batch, runtime.device)
        valid = ~batch["action_pad"]
        groups = _domain_rows(batch.get("domain_id"), valid)
        for name, hidden in (("goal", False), ("no_goal", True)):
            mask = torch.full_like(batch["goal_mask"], hidden)
            with torch.autocast(runtime.device.type, dtype=runtime.amp_dtype,
                                enabled=runtime.amp_dtype is not None):
                z, pair_token = model.encode_parts(batch["obs"], batch["goal"], mask,
                                                   dataset_id=batch.get("dataset_id"))
                actions = model.sample_actions(z, 1, generator=generator)[:, 0].float()
                distance = model.predict_distance(z, pair_token).float()
            err = ((actions - batch["actions"]) ** 2).mean(-1)
            dist_err = (distance - batch["distance"]).abs()
            turn = (actions[..., SIDEWAYS] * valid).sum(1)
            turn_label = (batch["actions"][..., SIDEWAYS] * valid).sum(1)
            for prefix, rows in groups:
                add(f"{prefix}action_mse_{name}", err[valid & rows[:, None]].sum())
                add(f"{prefix}distance_mae_{name}", dist_err[rows].sum())
                if prefix == "navigation/":
                    add(f"{prefix}turn_cross_{name}", (turn * turn_label)[rows].sum())
                    add(f"{prefix}turn_square_{name}", (turn_label ** 2)[rows].sum())
        for prefix, rows in groups:
            add(f"{prefix}steps", (valid & rows[:, None]).sum())
            add(f"{prefix}samples", rows.sum())
    out = {}
    for prefix in dict.fromkeys(k.rpartition("/")[0] for k in sums):
        prefix = f"{prefix}/" if prefix else ""
        for name in ("goal", "no_goal"):
            out[f"{prefix}action_mse_{name}"] = (sums[f"{prefix}action_mse_{name}"]
                                                 / max(1.0, sums[f"{prefix}steps"]))
            out[f"{prefix}distance_mae_{name}"] = (sums[f"{prefix}distance_mae_{name}"]
                                                   / max(1.0, sums[f"{prefix}samples"]))
            if sums.get(f"{prefix}turn_square_{name}", 0.0) > 0:
                out[f"{prefix}turn_gain_{name}"] = (sums[f"{prefix}turn_cross_{name}"]
                                                    / sums[f"{prefix}turn_square_{name}"])
    if mixture.has_place_goals("val"):
        out.update(_place_distance_error(model, mixture, config, runtime, batch_size))
    model.train()
    return out


def _domain_rows(domain_id: torch.Tensor | None,
                 like: torch.Tensor) -> list[tuple[str, torch.Tensor]]:
    """The groups validation reports over a batch of ``len(like)`` rows: ``("", every row)``
    and, per domain present in ``domain_id`` (when given), ``("<domain>/", its rows)``."""
    groups = [("", torch.ones(len(like), dtype=torch.bool, device=like.device))]
    if domain_id is not None:
        groups += [(f"{domain}/", domain_id == i) for i, domain in enumerate(DOMAINS)
                   if bool((domain_id == i).any())]
    return groups


def _place_distance_error(model, mixture: Mixture, config: TrainConfig, runtime: Runtime,
                          batch_size: int) -> dict[str, float]:
    """Distance MAE (steps) on held-out samples whose goal is another held-out run's frame at
    the place (:func:`validate`); every such sample is a navigation one."""
    place = mixture.with_sampling(navigation_place_goal_prob=1.0, navigation_far_goal_prob=0.0,
                                  goal_mask_prob=0.0)
    loader, _ = make_loader(place, batch_size, seed=config.seed, split="val",
                            num_samples=config.val_samples, num_workers=0)
    sums: dict[str, list[float]] = {}  # key prefix -> [error sum, samples]
    for batch in loader:
        batch = to_device(batch, runtime.device)
        rows = batch["place_goal"]
        if not bool(rows.any()):
            continue
        with torch.autocast(runtime.device.type, dtype=runtime.amp_dtype,
                            enabled=runtime.amp_dtype is not None):
            z, pair_token = model.encode_parts(batch["obs"][rows], batch["goal"][rows],
                                               batch["goal_mask"][rows],
                                               dataset_id=batch["dataset_id"][rows])
            distance = model.predict_distance(z, pair_token).float()
        err = (distance - batch["distance"][rows]).abs()
        for prefix, keep in _domain_rows(batch["domain_id"][rows], err):
            acc = sums.setdefault(prefix, [0.0, 0])
            acc[0] += float(err[keep].sum())
            acc[1] += int(keep.sum())
    return {f"{prefix}distance_mae_place": total / count for prefix, (total, count) in sums.items()}
