"""Chunks are padded once, by the data path (``xembody.data.alignment``; far goals by the
sampler): every loader sample holds the pad value in its padded steps, all-padded far goals
included, so the model's check accepts them; the model pads nothing itself and refuses a batch
from another source that breaks the contract (tests/models/test_model_masking.py)."""

from pathlib import Path

import torch

from xembody.config import from_dict
from xembody.data.loader import make_loader
from xembody.data.mixture import Mixture, MixtureConfig
from xembody.data.sampling import SamplingConfig
from xembody.models.policy_model import pad_value

ROOT = Path(__file__).resolve().parents[2]


def test_loader_chunks_hold_the_pad_value_in_every_padded_step():
    mixture = Mixture(from_dict(MixtureConfig, {
        "data_root": str(ROOT / "tests/fixtures"),
        "datasets": [{"spec": "bridge", "path": "rlds/bridge/0.1.0", "weight": 1.0},
                     {"spec": "viola", "path": "rlds/viola/0.1.0", "weight": 1.0},
                     {"spec": "go_stanford", "path": "gnm/go_stanford", "weight": 1.0}]}),
        SamplingConfig(context=1, chunk_size=8, goal_min=3, goal_max=6, image_size=(16, 16),
                       navigation_far_goal_prob=0.3, short_episodes="keep"), use_cache=False)
    loader, _ = make_loader(mixture, 16, seed=0, num_samples=96, num_workers=0)
    partly = all_padded = 0
    for batch in loader:
        actions, pad = batch["actions"], batch["action_pad"]
        some_valid = ~pad.all(dim=1)
        assert torch.equal(pad_value(actions, pad), actions)
        partly += int((pad.any(dim=1) & some_valid).sum())
        all_padded += int((~some_valid).sum())
    assert partly > 0 and all_padded > 0  # both kinds were drawn
