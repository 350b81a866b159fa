import pytest
import torch

from xembody.models.config import get_preset
from xembody.models.heads import DiscreteHead, masked_sum
from xembody.models.policy_model import PolicyModel, pad_value
from xembody.models.unet import ConditionalUnet1D


def test_forward_returns_finite_scalar_losses_and_trains_every_parameter(tiny, make_batch):
    tiny.train()
    out = tiny(make_batch(tiny.config, 6))
    assert set(out) == {"loss", "diffusion_loss", "distance_loss"}
    for v in out.values():
        assert v.shape == () and v.dtype == torch.float32 and torch.isfinite(v)
    w = tiny.config.distance_weight
    assert out["loss"].item() == pytest.approx(
        out["diffusion_loss"].item() + w * out["distance_loss"].item(), rel=1e-6)
    # Fresh model, unit-variance noise targets: the noise MSE starts near 1.
    assert 0.3 < out["diffusion_loss"].item() < 3.0
    out["loss"].backward()
    # No parameter may go unused (DDP would fail): every one gets a non-zero gradient.
    for name, p in tiny.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name


def test_encode_sample_and_distance_shapes(tiny, make_batch):
    cfg = tiny.config
    b = make_batch(cfg, 3)
    with torch.no_grad():
        z = tiny.encode(b["obs"], b["goal"], b["goal_mask"])
        actions = tiny.sample_actions(z, 5, generator=torch.Generator().manual_seed(0))
        dist = tiny.predict_distance(z)
    assert z.shape == (3, cfg.embed_dim) and z.dtype == torch.float32
    assert actions.shape == (3, 5, cfg.chunk, 7) and actions.dtype == torch.float32
    assert dist.shape == (3,) and dist.dtype == torch.float32
    assert torch.isfinite(z).all() and torch.isfinite(dist).all()
    # DDPM with the predicted sample clipped: actions stay in the normalized range, and
    # five draws from an untrained model are not all the same.
    assert actions.abs().max() <= 1.0
    assert actions.std(dim=1).mean() > 0.05


def test_sampling_is_reproducible_with_a_generator(tiny, make_batch):
    b = make_batch(tiny.config, 2)
    with torch.no_grad():
        z = tiny.encode(b["obs"], b["goal"], b["goal_mask"])
        a1 = tiny.sample_actions(z, 2, torch.Generator().manual_seed(7))
        a2 = tiny.sample_actions(z, 2, torch.Generator().manual_seed(7))
        a3 = tiny.sample_actions(z, 2, torch.Generator().manual_seed(8))
    assert torch.equal(a1, a2) and not torch.equal(a1, a3)
    with pytest.raises(ValueError, match="num_samples"):
        tiny.sample_actions(z, 0)


def test_sum_reduction_matches_mean_and_counts(tiny, make_batch):
    batch = make_batch(tiny.config, 4)
    batch["action_pad"][0, 5:] = True
    batch["actions"] = pad_value(batch["actions"], batch["action_pad"])  # as the data path pads
    mean = tiny(batch, generator=torch.Generator().manual_seed(1))
    sums = tiny(batch, generator=torch.Generator().manual_seed(1), reduction="sum")
    assert sums["action_count"].item() == (4 * 8 - 3) * 7
    assert sums["distance_count"].item() == 2  # samples 1 and 3 hide their goal
    assert (sums["action_sum"] / sums["action_count"]).item() == pytest.approx(
        mean["diffusion_loss"].item(), rel=1e-6)
    assert (sums["distance_sum"] / 2).item() == pytest.approx(mean["distance_loss"].item(),
                                                              rel=1e-6)


def test_explicit_noise_and_timesteps_fix_the_loss(tiny, make_batch):
    batch = make_batch(tiny.config, 3)
    noise = torch.randn(3, tiny.config.chunk, 7)
    steps = torch.tensor([0, 4, 9])
    l1 = tiny(batch, noise=noise, timesteps=steps)["loss"]
    l2 = tiny(batch, noise=noise, timesteps=steps)["loss"]
    l3 = tiny(batch, noise=noise, timesteps=torch.tensor([1, 4, 9]))["loss"]
    assert l1.item() == l2.item() != l3.item()
    with pytest.raises(ValueError, match=r"noise: expected float \[3, 1, 8, 7\]"):
        tiny(batch, noise=torch.randn(3, 4, 7), timesteps=steps)
    with pytest.raises(ValueError, match="timesteps: expected int"):
        tiny(batch, noise=noise, timesteps=torch.tensor([1, 2]))


def test_several_noise_draws_share_one_encoder_pass(tiny_cfg, make_batch):
    model = PolicyModel(tiny_cfg.replace(noise_draws=3)).eval()
    batch = make_batch(tiny_cfg, 2)
    calls = []
    model.obs_encoder.register_forward_hook(lambda *a: calls.append(1))
    noise = torch.randn(2, 3, tiny_cfg.chunk, 7)
    steps = torch.tensor([[0, 5, 9], [1, 2, 3]])
    loss = model(batch, noise=noise, timesteps=steps)["diffusion_loss"]
    assert len(calls) == 1
    # The same as averaging three single-draw losses computed one by one.
    single = PolicyModel(tiny_cfg).eval()
    single.load_state_dict(model.state_dict())
    per_draw = [single(batch, noise=noise[:, i], timesteps=steps[:, i])["diffusion_loss"]
                for i in range(3)]
    assert loss.item() == pytest.approx(sum(per_draw).item() / 3, rel=1e-5)
    with pytest.raises(ValueError, match=r"noise: expected float \[2, 3, 8, 7\]"):
        model(batch, noise=noise[:, 0], timesteps=steps)


@pytest.mark.parametrize("chunk,dims", [(8, (16, 32, 64, 128)), (5, (16, 32, 64)), (1, (16, 32))])
def test_unet_handles_chunks_that_do_not_halve_evenly(chunk, dims):
    # K=8 with 4 levels reaches length 1 at the bottom; K=5 and K=1 are padded internally.
    unet = ConditionalUnet1D(7, 12, dims, kernel=3, groups=8, step_dim=16, film_scale=True)
    x = torch.randn(3, chunk, 7)
    out = unet(x, torch.tensor([0, 3, 9]), torch.randn(3, 12))
    assert out.shape == (3, chunk, 7) and torch.isfinite(out).all()
    # A scalar step broadcasts over the batch like a per-sample step vector.
    z = torch.randn(3, 12)
    assert torch.allclose(unet(x, 4, z), unet(x, torch.tensor([4, 4, 4]), z), atol=1e-6)


def test_unet_without_film_scale_and_wider_kernel():
    unet = ConditionalUnet1D(7, 12, (16, 32), kernel=5, groups=4, step_dim=8, film_scale=False)
    assert unet.blocks[0].film_z.out_features == 16
    assert unet(torch.randn(2, 8, 7), 1, torch.randn(2, 12)).shape == (2, 8, 7)


def test_discrete_head_bins_and_sampling(tiny_cfg, make_batch):
    head = DiscreteHead(dim=4, chunk=2, action_dim=7, bins=256, sampling="argmax")
    a = torch.tensor([-1.0, -0.999, 0.0, 0.5, 0.999, 1.0])
    assert head.bin_index(a).tolist() == [0, 0, 128, 192, 255, 255]
    assert head.centers[0].item() == pytest.approx(-1 + 1 / 256)
    assert head.centers[128].item() == pytest.approx(1 / 256)
    # Bin centers round-trip to their own bin.
    assert torch.equal(head.bin_index(head.centers), torch.arange(256))

    model = PolicyModel(tiny_cfg.replace(head="discrete")).eval()
    b = make_batch(tiny_cfg, 3)
    out = model(b)
    assert set(out) == {"loss", "discrete_loss", "distance_loss"}
    # Untrained logits are near uniform: cross-entropy near log(256).
    assert out["discrete_loss"].item() == pytest.approx(torch.log(torch.tensor(256.0)).item(),
                                                         rel=0.1)
    with torch.no_grad():
        z = model.encode(b["obs"], b["goal"], b["goal_mask"])
        argmax = model.sample_actions(z, 4)
    assert argmax.shape == (3, 4, 8, 7) and torch.equal(argmax[:, 0], argmax[:, 3])
    assert set(argmax.flatten().tolist()) <= set(model.action_head.centers.tolist())

    sampler = PolicyModel(tiny_cfg.replace(head="discrete", discrete_sampling="sample")).eval()
    with torch.no_grad():
        z = sampler.encode(b["obs"], b["goal"], b["goal_mask"])
        s1 = sampler.sample_actions(z, 4, torch.Generator().manual_seed(0))
        s2 = sampler.sample_actions(z, 4, torch.Generator().manual_seed(0))
    assert torch.equal(s1, s2) and not torch.equal(s1[:, 0], s1[:, 1])
    assert s1.abs().max() < 1.0


def test_goal_free_ablation_builds_no_goal_encoder(tiny_cfg, make_batch):
    model = PolicyModel(tiny_cfg.replace(goal_conditioned=False)).eval()
    assert model.goal_encoder is None and model.components()["goal_encoder"] is None
    assert model.transformer.pos.shape[1] == tiny_cfg.num_frames
    batch = make_batch(tiny_cfg, 4)
    batch["goal_mask"][:] = False  # ignored: the goal is always hidden
    out = model(batch)
    assert out["distance_loss"].item() == 0.0
    z = model.encode(batch["obs"], None, None)
    assert z.shape == (4, tiny_cfg.embed_dim)
    del batch["goal"], batch["goal_mask"]
    assert torch.isfinite(model(batch)["loss"])


def test_masked_sum_known_answer():
    values = torch.tensor([[[1.0, 2.0], [3.0, float("nan")]], [[5.0, 6.0], [7.0, 8.0]]])
    valid = torch.tensor([[True, False], [True, True]])
    total, count = masked_sum(values, valid)
    assert total.item() == 1 + 2 + 5 + 6 + 7 + 8 and count.item() == 6
    total, count = masked_sum(torch.tensor([1.0, 2.0, 4.0]), torch.tensor([False, True, True]))
    assert (total.item(), count.item()) == (6.0, 2.0)


def test_encoder_convolutions_run_channels_last(tiny):
    conv = tiny.obs_encoder.trunk.net[0]
    assert conv.weight.is_contiguous(memory_format=torch.channels_last)
    seen = []
    conv.register_forward_pre_hook(lambda m, args: seen.append(args[0]))
    frames = torch.full((2, 32, 32, 3), 124, dtype=torch.uint8)
    tiny.obs_encoder(frames)
    x = seen[0]
    assert x.shape == (2, 3, 32, 32) and x.is_contiguous(memory_format=torch.channels_last)
    # /255 then ImageNet mean/std, per channel.
    expected = (124 / 255 - torch.tensor([0.485, 0.456, 0.406])) / torch.tensor(
        [0.229, 0.224, 0.225])
    assert torch.allclose(x[0, :, 5, 7], expected, atol=1e-6)


def test_cpu_small_preset_builds_with_its_documented_shape():
    cfg = get_preset("cpu-small")
    assert (cfg.image_size, cfg.num_frames, cfg.obs_encoder) == (64, 2, "cnn-small-spatial")
    model = PolicyModel(cfg).eval()
    s = cfg.image_size
    with torch.no_grad():
        z = model.encode(torch.zeros(2, 2, s, s, 3, dtype=torch.uint8),
                         torch.zeros(2, s, s, 3, dtype=torch.uint8), torch.tensor([False, True]))
        assert model.sample_actions(z, 2).shape == (2, 2, cfg.chunk, 7)


def test_state_dict_round_trips_through_safetensors(tiny, tiny_cfg, make_batch, tmp_path):
    from safetensors.torch import load_file, save_file

    state = tiny.state_dict()
    # Only weights: no scheduler tables, normalization constants or bin centers.
    assert all(not k.endswith(("mean", "inv_std", "centers", "freq")) for k in state)
    path = tmp_path / "model.safetensors"
    save_file({k: v.contiguous() for k, v in state.items()}, str(path))
    torch.manual_seed(123)
    other = PolicyModel(tiny_cfg).eval()
    other.load_state_dict(load_file(str(path)), strict=True)
    conv = other.obs_encoder.trunk.net[0].weight
    assert conv.is_contiguous(memory_format=torch.channels_last)
    b = make_batch(tiny_cfg, 2)
    with torch.no_grad():
        z1 = tiny.encode(b["obs"], b["goal"], b["goal_mask"])
        z2 = other.encode(b["obs"], b["goal"], b["goal_mask"])
        a1 = tiny.sample_actions(z1, 2, torch.Generator().manual_seed(0))
        a2 = other.sample_actions(z2, 2, torch.Generator().manual_seed(0))
    assert torch.equal(z1, z2) and torch.equal(a1, a2)


@pytest.mark.parametrize("prediction", ["epsilon", "sample"])
def test_diffusion_loss_compares_the_predicted_noise_or_chunk(tiny_cfg, prediction):
    # Known answer: the head's loss is the squared error of the U-Net's output against the
    # drawn noise (epsilon) or against the clean chunk (sample), at the given step.
    torch.manual_seed(0)
    head = PolicyModel(tiny_cfg.replace(diffusion_prediction=prediction)).action_head
    z = torch.randn(2, tiny_cfg.embed_dim)
    actions = torch.rand(2, tiny_cfg.chunk, 7) * 2 - 1
    noise = torch.randn(2, tiny_cfg.chunk, 7)
    steps = torch.tensor([0, 7])
    with torch.no_grad():
        loss = head.loss(z, actions, noise=noise, steps=steps)
        noisy = head.scheduler.add_noise(actions, noise, steps)
        output = head.unet(noisy, steps, z)
    target = actions if prediction == "sample" else noise
    assert loss.shape == (2, tiny_cfg.chunk, 7)
    assert torch.allclose(loss, (output - target) ** 2, atol=1e-6)
