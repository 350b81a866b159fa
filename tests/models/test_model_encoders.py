import pytest
import torch
from efficientnet_pytorch import EfficientNet
from safetensors.torch import save_file
from torch import nn

from xembody.config import ConfigError
from xembody.models.config import get_preset
from xembody.models.encoders import (
    EfficientNetTrunk,
    ImageEncoder,
    SmallCNN,
    group_count,
    replace_batchnorm_with_groupnorm,
)
from xembody.models.policy_model import PolicyModel


def test_group_count_divides_the_channels_near_16_per_group():
    assert group_count(32) == 2 and group_count(1280) == 80 and group_count(16) == 1
    assert group_count(8) == 1 and group_count(24) == 2
    # NoMaD's channels // 16 would be 14 groups, which does not divide 232 (EfficientNet-b3).
    assert group_count(232) == 8
    for c in range(1, 600):
        assert c % group_count(c) == 0


def test_batchnorm_becomes_groupnorm_with_the_affine_weights():
    net = nn.Sequential(nn.Conv2d(3, 232, 1), nn.BatchNorm2d(232, eps=1e-3),
                        nn.Sequential(nn.BatchNorm2d(24)))
    with torch.no_grad():
        net[1].weight.uniform_(0.5, 1.5)
        net[1].bias.uniform_(-1, 1)
    weight = net[1].weight.clone()
    out = replace_batchnorm_with_groupnorm(net)
    assert out is net
    gn, inner = net[1], net[2][0]
    assert isinstance(gn, nn.GroupNorm) and isinstance(inner, nn.GroupNorm)
    assert (gn.num_groups, gn.num_channels, gn.eps) == (8, 232, 1e-3)
    assert torch.equal(gn.weight, weight)
    assert not any(isinstance(m, nn.BatchNorm2d) for m in net.modules())
    # GroupNorm works per sample: one image's output does not depend on the rest of the batch.
    x = torch.randn(3, 3, 4, 4)
    assert torch.allclose(net[:2](x)[:1], net[:2](x[:1]), atol=1e-6)


def test_efficientnet_b3_trunk_has_only_groupnorm_and_pools_features():
    trunk = EfficientNetTrunk("efficientnet-b3", 3, image_size=32)
    assert not any(isinstance(m, nn.BatchNorm2d) for m in trunk.modules())
    norms = [m for m in trunk.modules() if isinstance(m, nn.GroupNorm)]
    assert norms and all(m.num_channels % m.num_groups == 0 for m in norms)
    out = trunk(torch.randn(2, 3, 32, 32))
    assert out.shape == (2, 1536) and torch.isfinite(out).all()


@pytest.mark.parametrize("size, side", [(64, 4), (96, 6), (50, 4), (32, 2)])
def test_spatial_small_cnn_keeps_the_map_that_the_pooled_one_averages(size, side):
    torch.manual_seed(0)
    pooled, spatial = SmallCNN(6, size), SmallCNN(6, size, keep_spatial=True)
    spatial.load_state_dict(pooled.state_dict())  # the same convolutions, no new weights
    assert (pooled.out_features, spatial.out_features) == (128, 128 * side * side)
    x = torch.randn(3, 6, size, size)
    kept = spatial(x)
    assert kept.shape == (3, 128 * side * side)
    assert torch.allclose(kept.view(3, 128, side, side).mean((2, 3)), pooled(x), atol=1e-5)
    encoder = ImageEncoder("cnn-small-spatial", 6, size, 32)
    assert encoder.proj.in_features == 128 * side * side
    assert encoder(torch.randint(0, 256, (2, size, size, 6), dtype=torch.uint8)).shape == (2, 32)


def test_the_wide_cnn_doubles_every_width():
    small, wide = SmallCNN(6, 64, keep_spatial=True), ImageEncoder("cnn-wide-spatial", 6, 64, 32)
    convs = [m for m in wide.trunk.modules() if isinstance(m, torch.nn.Conv2d)]
    assert [c.out_channels for c in convs] == [64, 128, 128, 256]
    assert convs[0].in_channels == 6 and wide.proj.in_features == 256 * 4 * 4
    def count(net):
        return sum(p.numel() for p in net.parameters())

    assert 3.5 < count(wide.trunk) / count(small) < 4.1  # cin x cout per layer: ~4x
    pooled = ImageEncoder("cnn-wide", 3, 64, 32)
    assert pooled.trunk.out_features == 256
    assert pooled(torch.randint(0, 256, (2, 64, 64, 3), dtype=torch.uint8)).shape == (2, 32)
    with pytest.raises(ConfigError, match=r"encoder 'cnn-huge': unknown.*'cnn-wide-spatial'"):
        ImageEncoder("cnn-huge", 3, 64, 32)


def _b0_file(tmp_path, name="efficientnet-b0"):
    torch.manual_seed(0)
    net = EfficientNet.from_name(name, image_size=32)
    with torch.no_grad():
        for m in net.modules():
            if isinstance(m, nn.BatchNorm2d):
                m.weight.uniform_(0.5, 1.5)
    path = tmp_path / f"{name}.safetensors"
    save_file({k: v.contiguous() for k, v in net.state_dict().items()}, str(path))
    return net, path


def test_encoder_weights_initialize_both_efficientnet_encoders(tmp_path):
    net, path = _b0_file(tmp_path)
    cfg = get_preset("cpu-tiny").replace(obs_encoder="efficientnet-b0",
                                         goal_encoder="efficientnet-b0", encoder_weights=path)
    model = PolicyModel(cfg)
    obs = model.obs_encoder.trunk.net
    assert torch.equal(obs._blocks[3]._project_conv.weight, net._blocks[3]._project_conv.weight)
    # BatchNorm affine -> GroupNorm affine.
    assert isinstance(obs._bn0, nn.GroupNorm) and torch.equal(obs._bn0.weight, net._bn0.weight)
    # Goal stem: the 3-channel stem repeated for current frame + goal, halved.
    stem = model.goal_encoder.trunk.net._conv_stem.weight
    assert stem.shape == (32, 6, 3, 3)
    assert torch.allclose(stem, net._conv_stem.weight.repeat(1, 2, 1, 1) / 2)
    # Without load_encoder_weights (a checkpoint will overwrite them) the file is not used.
    fresh = PolicyModel(cfg, load_encoder_weights=False)
    assert not torch.equal(fresh.obs_encoder.trunk.net._conv_stem.weight, net._conv_stem.weight)


def test_encoder_weights_of_another_architecture_are_rejected(tmp_path):
    _, path = _b0_file(tmp_path, "efficientnet-b1")
    with pytest.raises(ConfigError, match=r"encoder_weights: .*efficientnet-b1.safetensors: key "
                                          r"'.*' (is missing|is not a key|has shape)"):
        ImageEncoder("efficientnet-b0", 3, 32, 16, weights=path)
    with pytest.raises(ConfigError, match="encoder_weights: cannot read"):
        ImageEncoder("efficientnet-b0", 3, 32, 16, weights=tmp_path / "missing.safetensors")
    with pytest.raises(ConfigError, match="only EfficientNet encoders load weights"):
        ImageEncoder("cnn-small", 3, 32, 16, weights=path)
