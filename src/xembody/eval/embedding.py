"""How much of the temporal distance to the goal a checkpoint's embedding holds, linearly.

The paper's "Embedding Analysis" (its table of R^2 between the transformer's pooled features
and the number of steps to the goal, higher for policies co-trained with navigation data):
held-out episodes are cut into (history, goal) pairs exactly as in training, each pair is
encoded to the embedding z [D] that the action and distance heads read, and a linear map from
z to the temporal distance is fitted. With a scalar target, the squared first canonical
correlation of CCA is the R^2 of that least-squares fit.

Two figures per dataset: ``r2_in_sample`` (the fit scored on the pairs it was fitted on: the
paper's CCA figure, inflated by about D / N when there are few pairs) and ``r2_held_out``
(fitted on half the episodes, scored on the other half, both ways: what the embedding holds
beyond what a D-dimensional fit can memorize).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from xembody.config import from_dict
from xembody.data.mixture import Mixture
from xembody.data.sampling import SamplingConfig, draw_sample, usable_cameras

RIDGE = 1e-3  # x the mean feature variance: keeps the fit stable when pairs are few


def r2_score(truth: np.ndarray, pred: np.ndarray) -> float:
    """1 - residual / total sum of squares about ``truth``'s mean (nan for a constant truth)."""
    total = float(((truth - truth.mean()) ** 2).sum())
    return 1.0 - float(((truth - pred) ** 2).sum()) / total if total > 0 else float("nan")


def linear_r2(features: np.ndarray, target: np.ndarray, fit: np.ndarray,
              score: np.ndarray, ridge: float = RIDGE) -> tuple[np.ndarray, float]:
    """Ridge least squares of ``target`` on ``features`` (with intercept) fitted on the rows
    ``fit`` (bool [N]); returns the predictions for the rows ``score`` and the R^2 there."""
    x, y = features.astype(np.float64), target.astype(np.float64)
    mean_x, mean_y = x[fit].mean(0), y[fit].mean()
    xc = x[fit] - mean_x
    gram = xc.T @ xc
    lam = ridge * np.trace(gram) / max(1, gram.shape[0])
    w = np.linalg.solve(gram + lam * np.eye(gram.shape[0]), xc.T @ (y[fit] - mean_y))
    pred = (x[score] - mean_x) @ w + mean_y
    return pred, r2_score(y[score], pred)


def distance_r2(features: np.ndarray, distance: np.ndarray, episode: np.ndarray) -> dict[str, float]:
    """``r2_in_sample`` and ``r2_held_out`` (2-fold over episodes: even / odd episode number)."""
    every = np.ones(len(distance), dtype=bool)
    _, in_sample = linear_r2(features, distance, every, every)
    odd = episode % 2 == 1
    pred = np.empty(len(distance))
    for fit in (odd, ~odd):
        if fit.all() or not fit.any():
            return {"r2_in_sample": in_sample, "r2_held_out": float("nan")}
        pred[~fit], _ = linear_r2(features, distance, fit, ~fit)
    return {"r2_in_sample": in_sample, "r2_held_out": r2_score(distance.astype(np.float64), pred)}


def probe_sampling(policy) -> SamplingConfig:
    """The checkpoint's training sampling (goal offsets as trained) with every goal shown and
    from its own episode, at the model's context, chunk and image size."""
    c = policy.config
    saved = from_dict(SamplingConfig, policy.sampling, "sampling") if policy.sampling else SamplingConfig()
    return dataclasses.replace(saved, context=c.context, chunk_size=c.chunk,
                               image_size=(c.image_size, c.image_size), goal_mask_prob=0.0,
                               navigation_far_goal_prob=0.0, navigation_place_goal_prob=0.0)


@torch.no_grad()
def embedding_analysis(policy, mixture: Mixture, *, split: str = "val", episodes: int = 64,
                       per_episode: int = 16, seed: int = 0, batch_size: int = 64,
                       datasets: list[str] | None = None) -> list[dict]:
    """One row per dataset of ``mixture`` (or of ``datasets``): ``r2_in_sample``,
    ``r2_held_out``, the episodes and pairs used and the distances' range (steps).

    Up to ``episodes`` episodes of ``split`` per dataset, ``per_episode`` pairs each, at
    random steps with the goal offset drawn as in training (``mixture.sampling``).
    """
    names = [ix.name for ix in mixture.indexes]
    for name in datasets or []:
        if name not in names:
            raise ValueError(f"dataset {name!r}: not in the mixture; it has {names}")
    rows = []
    for index in mixture.indexes:
        if datasets and index.name not in datasets:
            continue
        entries = [e for e in index.entries[split]
                   if usable_cameras(index, e, mixture.sampling.views)]
        if len(entries) < 2:
            rows.append({"dataset": index.name, "episodes": len(entries), "samples": 0,
                         "embedding_dim": policy.config.embed_dim,
                         "r2_in_sample": float("nan"), "r2_held_out": float("nan")})
            continue
        rng = np.random.default_rng([seed, names.index(index.name)])
        chosen = sorted(rng.choice(len(entries), min(episodes, len(entries)), replace=False))
        samples, episode_of = [], []
        for j, e in enumerate(chosen):  # j: the folds of r2_held_out alternate over episodes
            for t in rng.integers(0, entries[e].length - 1, per_episode):  # as training: t <= T-2
                samples.append(draw_sample(index, entries[e], int(t), rng, mixture.sampling, split))
                episode_of.append(j)
        features = []
        for start in range(0, len(samples), batch_size):
            part = samples[start:start + batch_size]
            obs = torch.from_numpy(np.stack([s["obs"] for s in part])).to(policy.device)
            goal = torch.from_numpy(np.stack([s["goal"] for s in part])).to(policy.device)
            mask = torch.zeros(len(part), dtype=torch.bool, device=policy.device)
            ids = policy.dataset_ids(index.name, len(part))
            features.append(policy.model.encode(obs, goal, mask, dataset_id=ids).float().cpu().numpy())
        z = np.concatenate(features)
        distance = np.array([s["distance"] for s in samples], dtype=np.float64)
        rows.append({"dataset": index.name, "episodes": len(chosen), "samples": len(samples),
                     "embedding_dim": int(z.shape[1]),
                     "distance_min": float(distance.min()), "distance_max": float(distance.max()),
                     **distance_r2(z, distance, np.asarray(episode_of))})
    return rows
