"""Image encoders: uint8 pixels in, one token per image out.

``ImageEncoder`` = a convolutional trunk (EfficientNet b0..b7 from efficientnet-pytorch with
GroupNorm, or the small CPU CNN) + global average pooling + a linear map to the token width.
Pixel normalization (/255, ImageNet mean/std) lives here, inside the model, so training and
deployment cannot preprocess differently.
"""

from __future__ import annotations

from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

from xembody.config import ConfigError
from xembody.models.config import EFFICIENTNETS, SMALL_CNNS
from xembody.models.sample_noise import SampleNoise, drop_rows

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
CNN_SMALL_CHANNELS = (32, 64, 64, 128)
# The small CNNs by name (without the ``-spatial`` suffix): their 4 layers' widths.
CNN_CHANNELS = {"cnn-small": CNN_SMALL_CHANNELS, "cnn-wide": (64, 128, 128, 256)}


def group_count(channels: int, channels_per_group: int = 16) -> int:
    """GroupNorm group count for ``channels``: the divisor of ``channels`` nearest to
    ``channels / channels_per_group`` (NoMaD uses ``channels // 16``, which does not divide
    e.g. EfficientNet-b3's 232 channels)."""
    target = max(1.0, channels / channels_per_group)
    divisors = [g for g in range(1, channels + 1) if channels % g == 0]
    return min(divisors, key=lambda g: (abs(g - target), -g))


def replace_batchnorm_with_groupnorm(module: nn.Module, channels_per_group: int = 16) -> nn.Module:
    """Swap every ``BatchNorm2d`` inside ``module`` (in place) for a ``GroupNorm``.

    Group counts come from :func:`group_count`; the BatchNorm's eps and affine weight/bias are
    carried over (running statistics have no GroupNorm counterpart and are dropped). Returns
    ``module``; a bare ``BatchNorm2d`` is returned converted.
    """
    if isinstance(module, nn.BatchNorm2d):
        return _to_groupnorm(module, channels_per_group)
    for name, child in module.named_children():
        if isinstance(child, nn.BatchNorm2d):
            setattr(module, name, _to_groupnorm(child, channels_per_group))
        else:
            replace_batchnorm_with_groupnorm(child, channels_per_group)
    return module


def _to_groupnorm(bn: nn.BatchNorm2d, channels_per_group: int) -> nn.GroupNorm:
    device = bn.weight.device if bn.affine else None
    gn = nn.GroupNorm(group_count(bn.num_features, channels_per_group), bn.num_features,
                      eps=bn.eps, affine=bn.affine, device=device)
    if bn.affine:
        with torch.no_grad():
            gn.weight.copy_(bn.weight)
            gn.bias.copy_(bn.bias)
    return gn


class SmallCNN(nn.Module):
    """4 stride-2 3x3 convolutions (``channels``, default 32-64-64-128) with GroupNorm and SiLU.

    Input float [N, in_channels, H, W]. ``keep_spatial=False``: average pooled, output
    [N, C] (C = the last width, 128). ``keep_spatial=True``: the final ceil(H/16) x ceil(W/16)
    x C map flattened, output [N, C * ceil(H/16) * ceil(W/16)] (2048 at 64 px and C = 128),
    so *where* a feature fired survives: average pooling keeps only *that* it fired, and a
    goal-reaching policy must tell the red box on the left from the red box on the right. About 0.1M
    parameters at the default widths (0.4M at ``cnn-wide``'s 64-128-128-256): the encoder
    that makes training on a 2-core CPU practical (docs/model.md).
    """

    def __init__(self, in_channels: int, image_size: int, keep_spatial: bool = False,
                 channels: tuple[int, ...] = CNN_SMALL_CHANNELS):
        super().__init__()
        layers: list[nn.Module] = []
        for width in channels:
            layers += [nn.Conv2d(in_channels, width, 3, stride=2, padding=1),
                       nn.GroupNorm(8, width), nn.SiLU()]
            in_channels = width
        side = image_size
        for _ in channels:
            side = (side + 1) // 2
        pool = [] if keep_spatial else [nn.AdaptiveAvgPool2d(1)]
        self.net = nn.Sequential(*layers, *pool, nn.Flatten())
        self.out_features = channels[-1] * (side * side if keep_spatial else 1)

    def forward(self, x: torch.Tensor, noise: SampleNoise | None = None) -> torch.Tensor:
        return self.net(x)  # (no stochastic layer: ``noise`` is not drawn from)


class EfficientNetTrunk(nn.Module):
    """EfficientNet feature extractor (no classifier) with GroupNorm, average pooled.

    Input float [N, in_channels, H, W]; output [N, F] with F = 1280 (b0) ... 2560 (b7).
    """

    def __init__(self, name: str, in_channels: int, image_size: int,
                 weights: Path | None = None):
        super().__init__()
        from efficientnet_pytorch import EfficientNet

        # image_size fixes the "same" padding of every conv for our resolution.
        net = EfficientNet.from_name(name, in_channels=in_channels, image_size=image_size)
        if weights is not None:
            _load_efficientnet_weights(net, Path(weights), in_channels)
        self.out_features = net._fc.in_features
        del net._fc, net._dropout
        self.net = replace_batchnorm_with_groupnorm(net)

    def forward(self, x: torch.Tensor, noise: SampleNoise | None = None) -> torch.Tensor:
        """float [N, C, H, W] -> [N, F]. In training, each block's drop connect (stochastic
        depth, efficientnet-pytorch's rates) draws per row from ``noise`` when given (rows
        sample-major), from the global RNG otherwise."""
        if noise is None or not self.training:
            return self.net.extract_features(x).mean(dim=(2, 3))
        net = self.net
        x = net._swish(net._bn0(net._conv_stem(x)))
        rate = net._global_params.drop_connect_rate or 0.0
        for idx, block in enumerate(net._blocks):
            out = block(x)  # without its drop connect, applied here to the residual branch
            args = block._block_args
            if block.id_skip and args.stride == 1 and args.input_filters == args.output_filters:
                out = x + drop_rows(out - x, rate * idx / len(net._blocks), True, noise)
            x = out
        x = net._swish(net._bn1(net._conv_head(x)))
        return x.mean(dim=(2, 3))


def _affine_weights(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    # What a GroupNorm trunk keeps of an EfficientNet state dict: no classifier, no BN stats.
    return {k: v for k, v in state.items() if not k.startswith("_fc.")
            and not k.endswith(("running_mean", "running_var", "num_batches_tracked"))}


def _load_efficientnet_weights(net: nn.Module, path: Path, in_channels: int) -> None:
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    try:
        state = load_file(str(path))
    except (OSError, SafetensorError) as exc:
        raise ConfigError(f"encoder_weights: cannot read {path}: {exc}") from exc
    state = _affine_weights(state)
    stem = state.get("_conv_stem.weight")
    if stem is not None and stem.shape[1] == 3 and in_channels != 3:
        # A 3-channel stem on a stacked input: repeat it per 3 channels and rescale so the
        # stem's response to an image stacked with itself is unchanged.
        reps = -(-in_channels // 3)
        state["_conv_stem.weight"] = stem.repeat(1, reps, 1, 1)[:, :in_channels] * (3 / in_channels)
    own = _affine_weights(net.state_dict())
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    if missing or unexpected:
        key, what = (missing[0], "is missing") if missing else (unexpected[0], "is not a key of")
        raise ConfigError(
            f"encoder_weights: {path}: key '{key}' {what} this {type(net).__name__} "
            f"({len(missing)} missing, {len(unexpected)} unexpected keys); expected an "
            "efficientnet-pytorch state dict of the obs_encoder architecture"
        )
    for key, value in state.items():
        if value.shape != own[key].shape:
            raise ConfigError(
                f"encoder_weights: {path}: key '{key}' has shape {list(value.shape)}, this "
                f"encoder expects {list(own[key].shape)} (another EfficientNet size?)"
            )
    net.load_state_dict(state, strict=False)


class ImageEncoder(nn.Module):
    """uint8 channels-last images -> tokens.

    ``forward(images, noise=None)``: uint8 [N, H, W, 3*k] (k images stacked on channels) ->
    float [N, D]; ``noise``: the per-sample draws of a training forward (:class:`SampleNoise`,
    rows sample-major), for the EfficientNet trunks' drop connect.
    Normalizes each 3-channel group with ImageNet mean/std and runs the trunk in
    ``torch.channels_last`` memory format.
    """

    def __init__(self, name: str, in_channels: int, image_size: int, out_dim: int,
                 weights: Path | None = None):
        super().__init__()
        if name in EFFICIENTNETS:
            self.trunk: nn.Module = EfficientNetTrunk(name, in_channels, image_size, weights)
        elif name in SMALL_CNNS:
            if weights is not None:
                raise ConfigError(f"encoder_weights: only EfficientNet encoders load weights, "
                                  f"the obs_encoder is {name}")
            base = name.removesuffix("-spatial")
            self.trunk = SmallCNN(in_channels, image_size, keep_spatial=name != base,
                                  channels=CNN_CHANNELS[base])
        else:
            raise ConfigError(f"encoder {name!r}: unknown, expected one of "
                              f"{list(SMALL_CNNS) + list(EFFICIENTNETS)}")
        self.proj = nn.Linear(self.trunk.out_features, out_dim)
        reps = in_channels // 3
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN * reps).view(1, -1, 1, 1),
                             persistent=False)
        self.register_buffer("inv_std", 1.0 / torch.tensor(IMAGENET_STD * reps).view(1, -1, 1, 1),
                             persistent=False)
        self.trunk.to(memory_format=torch.channels_last)

    def forward(self, images: torch.Tensor, noise: SampleNoise | None = None) -> torch.Tensor:
        # NHWC -> NCHW view keeps the channels-last strides; the float ops preserve them.
        x = images.permute(0, 3, 1, 2).to(self.mean.dtype)
        x = (x / 255.0 - self.mean) * self.inv_std
        return self.proj(self.trunk(x, noise))


class PointwiseConv2d(nn.Module):
    """A 1x1, stride-1, ungrouped Conv2d that runs as one GEMM with the pixels of the whole
    batch as the tall operand ([N*H*W, C] @ [C, O] on the channels-last activations, views
    both ways) where that pays, and as the conv elsewhere.

    Why: at one intra-op thread PyTorch runs a 1x1 conv as one GEMM per image, reading every
    weight once per frame of the history (docs/deploy.md, "What predict costs", has the
    measurements). The GEMM route is taken from 2 images up for weights of at least
    ``MIN_WEIGHT`` entries; below that the conv is faster. Holds the conv's own weight and
    bias parameters, so the state dict is unchanged.
    """

    MIN_WEIGHT = 16384

    def __init__(self, conv: nn.Conv2d):
        super().__init__()
        self.weight = conv.weight
        self.bias = conv.bias

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        n, c, h, w = x.shape
        if n < 2 or self.weight.shape[0] * c < self.MIN_WEIGHT:
            return F.conv2d(x, self.weight, self.bias)
        rows = x.permute(0, 2, 3, 1).reshape(n * h * w, c)  # a view for channels-last x
        weight = self.weight.view(self.weight.shape[0], c).t()
        out = rows @ weight if self.bias is None else torch.addmm(self.bias, rows, weight)
        return out.view(n, h, w, -1).permute(0, 3, 1, 2)


def _is_pointwise(conv: nn.Module) -> bool:
    return (isinstance(conv, nn.Conv2d) and conv.kernel_size == (1, 1)
            and tuple(conv.stride) == (1, 1) and tuple(conv.dilation) == (1, 1)
            and conv.groups == 1 and conv.padding in ((0, 0), "valid")
            and conv.padding_mode == "zeros"
            and isinstance(getattr(conv, "static_padding", nn.Identity()), nn.Identity)
            and type(conv).forward in (nn.Conv2d.forward, _static_same_forward()))


def _static_same_forward():
    try:
        from efficientnet_pytorch.utils import Conv2dStaticSamePadding
    except ImportError:
        return None
    return Conv2dStaticSamePadding.forward


def prepare_for_inference(module: nn.Module) -> nn.Module:
    """Make the EfficientNet trunks inside ``module`` cheaper to run, in place; same outputs
    within float rounding (tests/models/test_fast_sampling.py). Returns ``module``.

    - efficientnet-pytorch's swish (``x * sigmoid(x)``: a custom autograd Function with two
      kernels and a temporary) becomes ``nn.SiLU(inplace=True)``, one fused kernel writing
      into the GroupNorm (or squeeze conv) output it follows;
    - a symmetric static "same" padding (an explicit ``ZeroPad2d``: a fill and a copy of the
      whole activation before each conv) becomes the conv's own zero padding;
    - every 1x1 conv (the expansion, projection and squeeze-excitation convs) becomes a
      :class:`PointwiseConv2d`: one GEMM over all frames' pixels where that pays.

    For deployment only (``Policy`` calls it): training keeps the original modules, so
    training numerics do not change. The parameters and the state dict are unchanged.
    """
    try:
        from efficientnet_pytorch.utils import Conv2dStaticSamePadding, MemoryEfficientSwish, Swish
    except ImportError:  # no EfficientNet installed, so none to prepare
        return module
    for sub in module.modules():
        for name, child in list(sub.named_children()):
            if isinstance(child, (MemoryEfficientSwish, Swish)):
                setattr(sub, name, nn.SiLU(inplace=True))
        if isinstance(sub, Conv2dStaticSamePadding) and isinstance(sub.static_padding, nn.ZeroPad2d):
            left, right, top, bottom = sub.static_padding.padding
            if left == right and top == bottom and sub.padding == (0, 0):
                sub.padding = (top, left)
                sub.static_padding = nn.Identity()
    for sub in list(module.modules()):
        if isinstance(sub, EfficientNetTrunk):
            for parent in list(sub.modules()):
                for name, child in list(parent.named_children()):
                    if _is_pointwise(child):
                        setattr(parent, name, PointwiseConv2d(child))
    return module
