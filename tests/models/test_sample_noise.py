"""Per-sample dropout and drop-connect draws: the counter-based hash, the masks, and a training
forward whose per-sample loss does not depend on the batch it is in."""

from __future__ import annotations

import pytest
import torch

from xembody.models.policy_model import PolicyModel
from xembody.models.sample_noise import SampleNoise, _mix32, drop_rows, dropout


def _lowbias32(v: int) -> int:  # the published reference, on Python ints
    m = 0xFFFFFFFF
    v ^= v >> 16
    v = (v * 0x7FEB352D) & m
    v ^= v >> 15
    v = (v * 0x846CA68B) & m
    return v ^ (v >> 16)


def test_the_hash_is_lowbias32_on_the_whole_32_bit_range():
    values = [0, 1, 2, 12345, 0x7FFFFFFF, 0x80000000, 0xFFFFFFFE, 0xFFFFFFFF]
    got = _mix32(torch.tensor(values, dtype=torch.int64)).tolist()
    assert got == [_lowbias32(v) for v in values]
    assert _lowbias32(1) == 1753845952  # a known answer, independent of the code above


def test_a_samples_draws_depend_on_its_seed_and_the_draw_only():
    a, b = SampleNoise(torch.tensor([7, 8, 9])), SampleNoise(torch.tensor([9, 7]))
    ua, ub = a.uniform(6, (50,)), b.uniform(4, (50,))  # two rows per sample
    assert torch.equal(ua[4:6], ub[0:2]) and torch.equal(ua[0:2], ub[2:4])  # seeds 9 and 7
    assert not torch.equal(ua[0:2], ua[2:4])  # seeds 7 and 8 differ
    second = a.uniform(6, (50,))  # the next draw of the forward is another one
    assert (second - ua).abs().mean() > 0.2
    big = SampleNoise(torch.arange(64)).uniform(64, (4096,))
    assert big.min() >= 0 and big.max() < 1
    assert big.mean().item() == pytest.approx(0.5, abs=0.005)
    assert big.std().item() == pytest.approx(12 ** -0.5, abs=0.005)
    # neighbouring seeds and positions are not correlated
    assert abs(torch.corrcoef(big[:2])[0, 1].item()) < 0.05
    assert abs(torch.corrcoef(torch.stack([big[0, :-1], big[0, 1:]]))[0, 1].item()) < 0.05


def test_bad_rows_and_seeds_are_refused():
    with pytest.raises(ValueError, match="5 rows for 2 samples"):
        SampleNoise(torch.tensor([1, 2])).uniform(5, (3,))
    with pytest.raises(ValueError, match="dropout_seed: expected int"):
        SampleNoise(torch.tensor([1.0, 2.0]))


def test_dropout_and_drop_rows_drop_that_share_and_rescale_the_rest():
    x = torch.ones(8, 1000)
    noise = SampleNoise(torch.arange(8))
    out = dropout(x, 0.3, True, noise)
    assert out.unique().tolist() == [0.0, pytest.approx(1 / 0.7)]
    assert (out == 0).float().mean().item() == pytest.approx(0.3, abs=0.02)
    assert torch.equal(dropout(x, 0.3, False, noise), x)
    assert torch.equal(dropout(x, 0.0, True, noise), x)
    rows = drop_rows(torch.ones(4000, 2, 3, 3), 0.25, True, SampleNoise(torch.arange(4000)))
    per_row = rows.flatten(1)
    assert (per_row == per_row[:, :1]).all()  # a whole row is kept or dropped
    assert (per_row[:, 0] == 0).float().mean().item() == pytest.approx(0.25, abs=0.03)


@pytest.mark.parametrize("encoder", ["cnn-small", "efficientnet-b0"])
def test_a_training_forward_is_the_same_for_a_sample_whatever_its_batch(tiny_cfg, make_batch,
                                                                        encoder):
    cfg = tiny_cfg.replace(dropout=0.5, obs_encoder=encoder, goal_encoder=encoder)
    torch.manual_seed(0)
    model = PolicyModel(cfg).train()
    if encoder.startswith("efficientnet"):  # drop connect strong enough to matter
        for enc in (model.obs_encoder, model.goal_encoder):
            enc.trunk.net._global_params = enc.trunk.net._global_params._replace(
                drop_connect_rate=0.6)
    batch = make_batch(cfg, 4, seed=3)
    batch["dropout_seed"] = torch.tensor([11, 12, 13, 14])
    g = torch.Generator().manual_seed(0)
    noise, steps = torch.randn(4, cfg.chunk, 7, generator=g), torch.randint(0, 10, (4,), generator=g)

    def sums(idx):
        part = {k: v[idx] for k, v in batch.items()}
        with torch.no_grad():
            out = model(part, noise=noise[idx], timesteps=steps[idx], reduction="sum")
        return torch.stack([out["action_sum"], out["distance_sum"]])

    whole = sums([0, 1, 2, 3])
    torch.testing.assert_close(sums([2, 0]) + sums([3, 1]), whole, rtol=1e-5, atol=1e-5)
    # the masks are drawn and matter: other seeds, or no dropout at all, give other losses
    batch["dropout_seed"] = torch.tensor([21, 22, 23, 24])
    assert (sums([0, 1, 2, 3]) - whole).abs().max() > 1e-3
    model.eval()
    assert (sums([0, 1, 2, 3]) - whole).abs().max() > 1e-3
