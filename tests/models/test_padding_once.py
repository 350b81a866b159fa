"""The loader already pads chunks as the model's ``pad_like_the_data`` would: on every loader
sample with at least one valid step the model's pass changes nothing. (Far-goal samples, all
padded, keep their real actions; their action loss is masked entirely, so the model's reset of
them changes no loss either.) The model keeps its pass for batches from other sources
(tests/models/test_model_masking.py)."""

from pathlib import Path

import torch

from xembody.config import from_dict
from xembody.data.loader import make_loader
from xembody.data.mixture import Mixture, MixtureConfig
from xembody.data.sampling import SamplingConfig
from xembody.models.policy_model import pad_like_the_data

ROOT = Path(__file__).resolve().parents[2]


def test_loader_chunks_are_already_padded_like_the_model_pads_them():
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
        reset = pad_like_the_data(actions, pad)
        assert torch.equal(reset[some_valid], actions[some_valid])
        partly += int((pad.any(dim=1) & some_valid).sum())
        all_padded += int((~some_valid).sum())
    assert partly > 0 and all_padded > 0  # both kinds were drawn
