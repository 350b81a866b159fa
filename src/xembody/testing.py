"""Helpers for tests and benchmarks that need real artifacts without training for them.

Nothing here is for deployment: a checkpoint from :func:`write_untrained_checkpoint` has random
weights, and its normalization stats come from random (plausibly scaled) unified actions.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from xembody.config import to_dict
from xembody.data.alignment import navigation_to_unified
from xembody.data.normalization import compute_stats
from xembody.data.registry import get_spec
from xembody.models.config import get_preset
from xembody.models.policy_model import PolicyModel
from xembody.train.checkpoint import save_checkpoint


def _unified_actions(name: str, rng: np.random.Generator) -> np.ndarray:
    """Plausible raw unified actions [200, 7] for spec ``name`` (to compute real stats from)."""
    spec = get_spec(name)
    if spec.is_navigation:
        spacing = spec.navigation.metric_waypoint_spacing
        deltas = np.stack([rng.normal(spacing, 0.3 * spacing, 200),
                           rng.normal(0.0, 0.2 * spacing, 200)], -1)
        return navigation_to_unified(deltas, spacing)
    actions = rng.normal(0.0, 0.01, (200, 7))
    actions[:, 6] = rng.choice([-1.0, 1.0], 200)
    return actions


def write_untrained_checkpoint(root: Path, preset: str = "cpu-tiny",
                               datasets: tuple[str, ...] = ("go_stanford", "bridge"),
                               seed: int = 0) -> Path:
    """A checkpoint directory as training writes it, with freshly initialized weights."""
    torch.manual_seed(seed)
    config = get_preset(preset)
    model = PolicyModel(config)
    rng = np.random.default_rng(seed)
    normalization: dict = {"datasets": list(datasets)}
    for name in datasets:
        stats = compute_stats(name, [_unified_actions(name, rng)])
        normalization[name] = {"spec": get_spec(name).to_json(), "stats": stats.to_json()}
    state = model.state_dict()
    return save_checkpoint(
        root, 0, config={"train": {"preset": preset}, "model": to_dict(config), "preset": preset},
        model_state=state, ema_state=state, normalization=normalization,
        train_state={"step": 0})
