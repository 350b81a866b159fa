import pytest
import torch


def _outputs(model, obs, goal, mask):
    with torch.no_grad():
        z = model.encode(obs, goal, mask)
        actions = model.sample_actions(z, 3, torch.Generator().manual_seed(0))
        return z, model.predict_distance(z), actions


def test_hidden_goal_has_no_effect_on_embedding_distance_or_actions(tiny, make_batch):
    b = make_batch(tiny.config, 3)
    other_goal = 255 - b["goal"]
    hidden = torch.ones(3, dtype=torch.bool)
    z1, d1, a1 = _outputs(tiny, b["obs"], b["goal"], hidden)
    z2, d2, a2 = _outputs(tiny, b["obs"], other_goal, hidden)
    assert torch.equal(z1, z2) and torch.equal(d1, d2) and torch.equal(a1, a2)


def test_no_goal_at_all_equals_a_hidden_goal(tiny, make_batch):
    b = make_batch(tiny.config, 3)
    z1, d1, a1 = _outputs(tiny, b["obs"], b["goal"], torch.ones(3, dtype=torch.bool))
    z2, d2, a2 = _outputs(tiny, b["obs"], None, None)
    assert torch.equal(z1, z2) and torch.equal(d1, d2) and torch.equal(a1, a2)


def test_visible_goal_changes_the_embedding(tiny, make_batch):
    b = make_batch(tiny.config, 3)
    shown = torch.zeros(3, dtype=torch.bool)
    z1, d1, _ = _outputs(tiny, b["obs"], b["goal"], shown)
    z2, d2, _ = _outputs(tiny, b["obs"], 255 - b["goal"], shown)
    assert (z1 - z2).abs().amax(dim=1).min() > 1e-3
    assert not torch.equal(d1, d2)


def test_goal_masking_is_per_sample(tiny, make_batch):
    b = make_batch(tiny.config, 2)
    mask = torch.tensor([True, False])
    z1, _, _ = _outputs(tiny, b["obs"], b["goal"], mask)
    z2, _, _ = _outputs(tiny, b["obs"], 255 - b["goal"], mask)
    assert torch.equal(z1[0], z2[0])
    assert not torch.allclose(z1[1], z2[1])


def test_padded_action_steps_are_not_counted(tiny, make_batch):
    batch = make_batch(tiny.config, 4)
    batch["action_pad"][1, 3:] = True
    batch["action_pad"][2, :] = True
    batch["actions"] = pad_value_of(batch)  # as the data path pads

    def loss(b):
        return tiny(b, generator=torch.Generator().manual_seed(3))

    base = loss(batch)
    sums = tiny(batch, generator=torch.Generator().manual_seed(3), reduction="sum")
    assert sums["action_count"].item() == (4 * 8 - 5 - 8) * 7
    assert torch.allclose(base["diffusion_loss"], sums["action_sum"] / sums["action_count"])
    # Control: a valid step does change it.
    changed = {**batch, "actions": batch["actions"].clone()}
    changed["actions"][1, 0] = -0.9
    assert loss(changed)["diffusion_loss"].item() != base["diffusion_loss"].item()


def test_distance_labels_of_hidden_goal_samples_do_not_change_the_loss(tiny, make_batch):
    batch = make_batch(tiny.config, 4)  # samples 1 and 3 hide their goal

    def loss(b):
        return tiny(b, generator=torch.Generator().manual_seed(3))

    base = loss(batch)
    changed = {**batch, "distance": batch["distance"].clone()}
    changed["distance"][[1, 3]] = 1000.0
    after = loss(changed)
    assert after["distance_loss"].item() == base["distance_loss"].item()
    assert after["loss"].item() == base["loss"].item()
    changed["distance"][0] += 5
    assert loss(changed)["distance_loss"].item() != base["distance_loss"].item()


def test_distance_loss_is_the_mean_over_visible_samples_only(tiny, make_batch):
    batch = make_batch(tiny.config, 4)
    with torch.no_grad():
        z = tiny.encode(batch["obs"], batch["goal"], batch["goal_mask"])
        pred = tiny.predict_distance(z)
    visible = ~batch["goal_mask"]
    expected = ((pred - batch["distance"])[visible] ** 2).mean()
    assert torch.allclose(tiny(batch)["distance_loss"], expected, rtol=1e-5)

    batch["goal_mask"][:] = True
    out = tiny(batch)
    assert out["distance_loss"].item() == 0.0
    assert out["loss"].item() == out["diffusion_loss"].item()


def test_the_pad_value_is_zero_motion_and_the_last_gripper():
    from xembody.models.policy_model import pad_value

    actions = torch.arange(2 * 4 * 7, dtype=torch.float32).view(2, 4, 7) / 100
    pad = torch.tensor([[False, False, True, True], [True, False, True, False]])
    out = pad_value(actions, pad)
    assert torch.equal(out[~pad], actions[~pad])
    assert torch.equal(out[0, 2:, :6], torch.zeros(2, 6))
    assert out[0, 2:, 6].tolist() == [actions[0, 1, 6].item()] * 2
    assert out[1, 0].tolist() == [0.0] * 7  # nothing valid before it
    assert out[1, 2, 6].item() == actions[1, 1, 6].item()


def test_a_padded_step_off_the_pad_value_is_refused(tiny, make_batch):
    batch = make_batch(tiny.config, 4)
    batch["action_pad"][1, -2:] = True
    batch["actions"][1, -2:] = pad_value_of(batch)[1, -2:]
    tiny(batch)  # padded as the data path pads: accepted
    batch["actions"][1, -1, 0] = 0.5  # motion left in a padded step would leak into the denoiser
    with pytest.raises(ValueError, match=r"actions: padded step \[sample, step\] = \[1, 7\] "
                                         r"holds \[0.5, .*expected the pad value"):
        tiny(batch)


def pad_value_of(batch):
    from xembody.models.policy_model import pad_value

    return pad_value(batch["actions"], batch["action_pad"])
