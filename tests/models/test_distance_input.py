"""``distance_input: pair_encoder``: the distance head reads its own encoder's token of the
(current frame, goal) pair, and a batch's extra goal pairs (``pair_goals``) train it at one
encoder pass each, apart from the action path."""

import pytest
import torch

from xembody.config import ConfigError
from xembody.models.config import get_preset
from xembody.models.policy_model import PolicyModel

PAIRS = 3


def _model(distance_input="pair_encoder", **changes):
    torch.manual_seed(0)
    config = get_preset("cpu-tiny").replace(distance_bins=8, distance_weight=1.0,
                                            distance_input=distance_input, **changes)
    return PolicyModel(config)


def _with_pairs(batch, config, seed=1):
    g = torch.Generator().manual_seed(seed)
    b, s = batch["obs"].shape[0], config.image_size
    batch = dict(batch)
    batch["pair_goals"] = torch.randint(0, 256, (b, PAIRS, s, s, 3), dtype=torch.uint8, generator=g)
    batch["pair_distance"] = torch.randint(0, 8, (b, PAIRS), generator=g).float()
    return batch


def test_the_reading_depends_on_the_current_frame_and_goal_only(make_batch):
    model = _model().eval()
    batch = make_batch(model.config, 4)
    older = batch["obs"].clone()
    older[:, 0] = 255 - older[:, 0]  # another older history frame: z changes
    shown = torch.zeros(4, dtype=torch.bool)
    with torch.no_grad():
        z, token = model.encode_parts(batch["obs"], batch["goal"], shown)
        z2, token2 = model.encode_parts(older, batch["goal"], shown)
        assert not torch.allclose(z, z2)
        torch.testing.assert_close(model.predict_distance(z, token), model.predict_distance(z2, token2))
        pair = model.encode_distance_pair(batch["obs"][:, -1], batch["goal"])
        torch.testing.assert_close(token, pair)
        torch.testing.assert_close(model.predict_distance(z, token), model.distance_head(pair))
        with pytest.raises(ValueError, match="pair_token: this model reads the distance"):
            model.predict_distance(z)
        # a hidden goal: zero token, as the goal token is zeroed
        _, hidden = model.encode_parts(batch["obs"], batch["goal"], ~shown)
        assert not hidden.any()
    # the paper's head reads z: the older frame changes its reading; there is no pair token
    paper = _model("embedding").eval()
    assert paper.encode_parts(batch["obs"], batch["goal"], shown)[1] is None
    assert "distance_encoder" not in paper.components() and "distance_encoder" in model.components()
    with pytest.raises(ValueError, match="has no distance encoder"):
        paper.encode_distance_pair(batch["obs"][:, -1], batch["goal"])
    with torch.no_grad():
        a = paper.predict_distance(paper.encode(batch["obs"], batch["goal"], shown))
        b = paper.predict_distance(paper.encode(older, batch["goal"], shown))
    assert not torch.allclose(a, b)


def test_extra_pairs_add_their_cross_entropy_to_the_distance_loss(make_batch):
    model = _model().eval()  # eval: no dropout, so the terms can be recomputed exactly
    batch = _with_pairs(make_batch(model.config, 4), model.config)
    out = model(batch, generator=torch.Generator().manual_seed(0))
    visible = ~batch["goal_mask"]
    with torch.no_grad():
        _, token = model.encode_parts(batch["obs"], batch["goal"], batch["goal_mask"])
        own = model.distance_head.loss(token, batch["distance"])[visible]
        current = batch["obs"][:, -1].repeat_interleave(PAIRS, dim=0)
        pairs = model.distance_head.loss(
            model.encode_distance_pair(current, batch["pair_goals"].reshape(-1, *batch["goal"].shape[1:])),
            batch["pair_distance"].reshape(-1))
    expected = torch.cat([own, pairs]).mean()
    torch.testing.assert_close(out["distance_loss"], expected)
    counts = model(batch, reduction="sum", generator=torch.Generator().manual_seed(0))
    assert counts["distance_count"] == int(visible.sum()) + 4 * PAIRS
    # the pairs' labels matter: other labels, another loss; the action loss stays
    other = dict(batch, pair_distance=(batch["pair_distance"] + 3) % 8)
    out2 = model(other, generator=torch.Generator().manual_seed(0))
    assert not torch.allclose(out2["distance_loss"], out["distance_loss"])
    torch.testing.assert_close(out2["diffusion_loss"], out["diffusion_loss"])


def _trained_parts(model, loss):
    model.zero_grad()
    loss.backward()
    return {name.split(".")[0] for name, p in model.named_parameters()
            if p.grad is not None and p.grad.any()}


def test_the_two_losses_train_apart(make_batch):
    """The distance loss trains the distance encoder and head only; the action loss every part
    but those two."""
    model = _model()
    batch = _with_pairs(make_batch(model.config, 4), model.config)
    out = model(batch, generator=torch.Generator().manual_seed(0))
    assert _trained_parts(model, out["distance_loss"]) == {"distance_encoder", "distance_head"}
    out = model(batch, generator=torch.Generator().manual_seed(0))
    action = _trained_parts(model, out["diffusion_loss"])
    assert action == {"obs_encoder", "goal_encoder", "transformer", "action_head"}


def test_a_second_head_on_z_trains_the_action_path_and_the_navigator_reads_the_pair(make_batch):
    """``embedding_distance_head``: the paper's head on z adds its loss (averaged over the
    visible goals) and trains the goal encoder and transformer through z; the pair head keeps
    its own loss and parts, and ``predict_distance`` is still the pair head's reading."""
    model = _model(embedding_distance_head=True).eval()
    batch = _with_pairs(make_batch(model.config, 4), model.config)
    batch["goal_mask"][:] = torch.tensor([False, True, False, False])
    out = model(batch, generator=torch.Generator().manual_seed(0))
    without = _model().eval()
    without.load_state_dict(model.state_dict(), strict=False)  # the same weights, one head less
    base = without(batch, generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(out["distance_loss"], base["distance_loss"])
    torch.testing.assert_close(out["diffusion_loss"], base["diffusion_loss"])
    visible = ~batch["goal_mask"]
    with torch.no_grad():
        z, token = model.encode_parts(batch["obs"], batch["goal"], batch["goal_mask"])
        on_z = model.embedding_distance_head.loss(z, batch["distance"])[visible].mean()
        torch.testing.assert_close(model.predict_distance(z, token), model.distance_head(token))
    torch.testing.assert_close(out["embedding_distance_loss"], on_z)
    torch.testing.assert_close(out["loss"], out["diffusion_loss"] + out["distance_loss"] + on_z)
    assert "embedding_distance_loss" not in base
    counts = model.loss_counts(batch)
    assert (counts.distances.item(), counts.embedding_distances.item()) == (3 + 4 * PAIRS, 3)
    assert without.loss_counts(batch).embedding_distances.item() == 0
    sums = model(batch, reduction="sum", generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(sums["embedding_distance_sum"] / 3, on_z)
    assert "embedding_distance_head" in model.components()
    # gradients: the head on z reaches the action path; the pair head's loss stays apart
    model.train()
    out = model(batch, generator=torch.Generator().manual_seed(0))
    assert _trained_parts(model, out["embedding_distance_loss"]) == {
        "obs_encoder", "goal_encoder", "transformer", "embedding_distance_head"}
    out = model(batch, generator=torch.Generator().manual_seed(0))
    assert _trained_parts(model, out["distance_loss"]) == {"distance_encoder", "distance_head"}
    with pytest.raises(ConfigError, match="embedding_distance_head: is a second distance head"):
        get_preset("cpu-tiny").replace(embedding_distance_head=True)


def test_pairs_train_the_reading_toward_their_labels(make_batch):
    model = _model()
    batch = make_batch(model.config, 2)
    batch["goal_mask"][:] = True  # only the pairs carry distance labels
    batch = _with_pairs(batch, model.config)
    batch["pair_distance"] = torch.tensor([[1.0, 6.0, 3.0], [6.0, 1.0, 3.0]])
    optim = torch.optim.Adam(model.parameters(), lr=3e-3)
    for _ in range(80):
        optim.zero_grad()
        model(batch, generator=torch.Generator().manual_seed(0))["distance_loss"].backward()
        optim.step()
    model.eval()
    with torch.no_grad():
        current = batch["obs"][:, -1].repeat_interleave(PAIRS, dim=0)
        tokens = model.encode_distance_pair(current, batch["pair_goals"].reshape(-1, *batch["goal"].shape[1:]))
        reading = model.distance_head(tokens)
    assert (reading - batch["pair_distance"].reshape(-1)).abs().max() < 0.7


def test_pairs_and_bad_settings_are_refused_by_name(make_batch):
    paper = _model("embedding")
    batch = _with_pairs(make_batch(paper.config, 2), paper.config)
    with pytest.raises(ValueError, match="pair_goals: .*distance_input: embedding"):
        paper(batch)
    model = _model()
    with pytest.raises(ValueError, match="come together"):
        model({k: v for k, v in batch.items() if k != "pair_distance"})
    with pytest.raises(ValueError, match=r"pair_goals: expected uint8 \[2, 3,"):
        model(dict(batch, pair_goals=batch["pair_goals"][:, :, :4]))
    with pytest.raises(ValueError, match="pair_distance: expected finite float"):
        model(dict(batch, pair_distance=batch["pair_distance"] * float("nan")))
    with pytest.raises(ConfigError, match="distance_input: must be 'embedding'"):
        get_preset("cpu-tiny").replace(distance_input="goal_token")
    with pytest.raises(ConfigError, match="distance_input: 'pair_encoder' reads a"):
        get_preset("cpu-tiny").replace(distance_input="pair_encoder", goal_conditioned=False)
