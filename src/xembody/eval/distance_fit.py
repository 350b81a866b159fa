"""How the distance head reads pairs cut from recorded navigation episodes, by their label.

The simulator probes (:mod:`xembody.eval.distance_probe`, :mod:`xembody.eval.steering_probe`)
measure the head on runs and poses no training run saw. When the head fails there, the first
question is whether it reads its *own training pairs* any better: a head that reads the
training split as badly as the held-out one is underfit (it needs more learning: steps,
capacity, loss), one that reads the training split well and the rest badly does not
generalize (it needs other data).

Pairs are cut as in training: the history at step ``t`` of an episode (the model's context)
and the frame ``t + g`` of the same episode as the goal, labelled ``g`` steps, for each
offset ``g``. Two kinds of ``t``:

- ``path``: a step the data does not mark as drift (the expert driving its route);
- ``drift``: a step of an excursion (the spec's ``navigation.drift_key``: the simulated
  expert's perturbations, its view turned away from the route), whose goals ``g`` steps on
  are the view turning back and, past the excursion, the route again. This is the pair the
  closed loop asks for when the robot has turned away: its place, seen along the route.

Each pair also carries the turn between its two frames (the heading change from ``t`` to
``t + g``, degrees).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from xembody.config import ConfigError
from xembody.data.mixture import Mixture
from xembody.data.sampling import usable_cameras
from xembody.data.transforms import history_indices

DEFAULT_FIT_OFFSETS = (0, 2, 5, 10, 15, 20)
KINDS = ("path", "drift")


@dataclass
class DistanceFitConfig:
    """What to read.

    Attributes:
        split: ``train`` (the episodes the checkpoint trained on) or ``val`` (held out).
        episodes: episodes per dataset (at most; chosen at random with ``seed``).
        per_episode: steps ``t`` per kind (``path``, ``drift``) per episode.
        offsets: goal offsets ``g`` in steps (pairs past the episode's end are skipped).
        datasets: navigation datasets of the mixture to read (None: all of them).
        seed: which episodes and steps.
        batch_size: pairs per forward pass.
    """

    split: str = "train"
    episodes: int = 32
    per_episode: int = 8
    offsets: tuple[int, ...] = DEFAULT_FIT_OFFSETS
    datasets: tuple[str, ...] | None = None
    seed: int = 0
    batch_size: int = 128

    def validate(self) -> None:
        if self.split not in ("train", "val"):
            raise ConfigError(f"split: expected 'train' or 'val', got {self.split!r}")
        if self.episodes < 1 or self.per_episode < 1:
            raise ConfigError(f"episodes and per_episode: must be >= 1, got {self.episodes} "
                              f"and {self.per_episode}")
        if not self.offsets or min(self.offsets) < 0:
            raise ConfigError(f"offsets: need one or more offsets >= 0, got {list(self.offsets)}")
        if self.batch_size < 1:
            raise ConfigError(f"batch_size: must be >= 1, got {self.batch_size}")


def turn_degrees(yaw: np.ndarray, t: int, goal: int) -> float:
    """|yaw[goal] - yaw[t]| wrapped to [0, 180] degrees."""
    return float(np.degrees(abs(np.angle(np.exp(1j * (yaw[goal] - yaw[t]))))))


def summarize_fit(pairs: dict[str, dict[int, list[tuple[float, float]]]]) -> dict:
    """Per kind and offset: median, quartiles and mean absolute error of the readings, the
    pairs, and the median turn between the two frames. ``pairs[kind][g]`` holds
    ``(reading, turn_degrees)`` tuples."""
    table: dict[str, dict[str, dict]] = {}
    for kind, by_offset in pairs.items():
        rows = {}
        for g, values in sorted(by_offset.items()):
            if not values:
                continue
            reading = np.array([v[0] for v in values], dtype=np.float64)
            turn = np.array([v[1] for v in values], dtype=np.float64)
            rows[str(g)] = {"median": float(np.median(reading)),
                            "q25": float(np.quantile(reading, 0.25)),
                            "q75": float(np.quantile(reading, 0.75)),
                            "mae": float(np.abs(reading - g).mean()),
                            "pairs": int(reading.size), "turn_deg": float(np.median(turn))}
        if rows:
            table[kind] = rows
    return table


@torch.no_grad()
def distance_fit(policy, mixture: Mixture, config: DistanceFitConfig) -> dict:
    """Read the distance head of ``policy`` on pairs of ``mixture``'s navigation episodes.

    ``mixture`` should sample at the model's context and image size
    (:func:`xembody.eval.embedding.probe_sampling`). Returns ``{"split", "offsets",
    "datasets": [{"dataset", "episodes", "drift_flags", "readings": {kind: {g: {median,
    q25, q75, mae, pairs, turn_deg}}}}]}``. Raises ConfigError for a dataset name not in the
    mixture or not a navigation dataset, and for a mixture without navigation data.
    """
    config.validate()
    navigation = [ix for ix in mixture.indexes if ix.spec.is_navigation]
    names = [ix.name for ix in mixture.indexes]
    for name in config.datasets or ():
        if name not in names:
            raise ConfigError(f"dataset {name!r}: not in the mixture; it has {names}")
        if name not in [ix.name for ix in navigation]:
            raise ConfigError(f"dataset {name!r}: not a navigation dataset (no distances "
                              "along a route to read)")
    if not navigation:
        raise ConfigError(f"the mixture has no navigation dataset ({names}): nothing to read")
    size = (policy.config.image_size, policy.config.image_size)
    context = policy.config.context
    offsets = sorted(set(config.offsets))
    rows = []
    for index in navigation:
        if config.datasets and index.name not in config.datasets:
            continue
        # each usable episode with its cameras (looked up once)
        entries = [(e, cams) for e in index.entries[config.split]
                   if (cams := usable_cameras(index, e, mixture.sampling.views))]
        rng = np.random.default_rng([config.seed, names.index(index.name)])
        chosen = sorted(rng.choice(len(entries), min(config.episodes, len(entries)),
                                   replace=False)) if entries else []
        pairs: dict[str, dict[int, list[tuple[float, float]]]] = {
            k: {g: [] for g in offsets} for k in KINDS}
        has_drift = False
        for e in chosen:
            entry, cameras = entries[e]
            camera = cameras[0]
            actions = entry.actions
            drift = (actions.drift[: entry.length] if actions.drift is not None
                     else np.zeros(entry.length, dtype=bool))
            has_drift |= actions.drift is not None
            todo: list[tuple[str, int, int]] = []  # (kind, t, g)
            for kind, steps in (("path", np.flatnonzero(~drift)), ("drift", np.flatnonzero(drift))):
                if steps.size == 0:
                    continue
                for t in rng.choice(steps, min(config.per_episode, steps.size), replace=False):
                    todo += [(kind, int(t), g) for g in offsets if t + g < entry.length]
            if not todo:
                continue
            wanted = sorted({i for _, t, g in todo for i in (*history_indices(t, context), t + g)})
            frames = dict(zip(wanted, index.frames_at(entry, camera, wanted, size)))
            for start in range(0, len(todo), config.batch_size):
                part = todo[start:start + config.batch_size]
                obs = np.stack([np.stack([frames[i] for i in history_indices(t, context)])
                                for _, t, _ in part])
                goal = np.stack([frames[t + g] for _, t, g in part])
                z, pair_token = policy.model.encode_parts(
                    torch.from_numpy(obs).to(policy.device), torch.from_numpy(goal).to(policy.device),
                    torch.zeros(len(part), dtype=torch.bool, device=policy.device),
                    dataset_id=policy.dataset_ids(index.name, len(part)))
                reading = (policy.model.predict_distance(z, pair_token)
                           .float().cpu().numpy().reshape(-1))
                for (kind, t, g), r in zip(part, reading):
                    pairs[kind][g].append((float(r), turn_degrees(actions.yaw, t, t + g)))
        rows.append({"dataset": index.name, "episodes": len(chosen), "drift_flags": has_drift,
                     "readings": summarize_fit(pairs)})
    return {"checkpoint": str(policy.checkpoint), "split": config.split, "offsets": offsets,
            "datasets": rows}


def format_fit(result: dict) -> str:
    """The table: per dataset and kind, the median reading [quartiles] per offset g, and the
    median turn between the pair's frames."""
    offsets = result["offsets"]
    lines = [f"distance head on the {result['split']} split's own pairs (median [quartiles], "
             "steps; the label is g; turn = heading change from the history to the goal)"]
    for row in result["datasets"]:
        lines.append(f"{row['dataset']}: {row['episodes']} episodes"
                     + ("" if row["drift_flags"] else " (no drift flags: path only)"))
        header = f"  {'from':<6}" + "".join(f"{'g = ' + str(g):>22}" for g in offsets)
        lines += [header, "  " + "-" * (len(header) - 2)]
        for kind, by_offset in row["readings"].items():
            cells, turns = [], []
            for g in offsets:
                c = by_offset.get(str(g))
                if c is None:
                    cells.append(f"{'-':>22}")
                    turns.append(f"{'':>22}")
                    continue
                cells.append(f"{c['median']:>6.1f} [{c['q25']:.1f}-{c['q75']:.1f}] n={c['pairs']}"
                             .rjust(22))
                turns.append(f"turn {c['turn_deg']:.0f} deg".rjust(22))
            lines.append(f"  {kind:<6}" + "".join(cells))
            lines.append(f"  {'':<6}" + "".join(turns))
    return "\n".join(lines)
