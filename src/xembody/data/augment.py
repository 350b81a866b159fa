"""Training-time image augmentation: the history and the goal drawn apart.

Within one recorded trajectory the light and the camera mount never change, so a goal frame
``g`` steps ahead differs from the observation only by the motion between them, and a distance
head can learn "pixel difference = distance". At deployment the map was recorded on another
run: a start 15 cm to the side, another light, and every node looks "far". Drawing one random
shift and one colour change for the history (the same for all its frames, so the motion
between them stays) and another for the goal teaches the model that those differences are not
distance. The paper trains without augmentation; this is off unless configured.

Only the goal is shifted (DrQ's random shift: pad by edge replication, crop back at a random
offset). A small yaw or sideways offset of the camera moves the image by a few pixels; shifting
the goal says "the same place, seen from a little aside", which does not change the distance,
while shifting the history would stand for a turned robot whose waypoints (in its own frame)
are then wrong. A goal seen from aside is also a goal a little elsewhere, which the unchanged
waypoints do not reach, so ``goal_shift_scope: distance_only`` shifts only the goals of
samples that carry no action label. Written here in numpy on
the uint8 sample because it runs in the sampler process per sample, seeded by the sample's own
generator (so resume and DDP stay exact); torchvision's transforms would draw from the global
torch RNG.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from xembody.config import ConfigError

# ITU-R 601 luma weights, as torchvision's rgb_to_grayscale
_LUMA = np.array([0.299, 0.587, 0.114], dtype=np.float32)


@dataclass
class AugmentConfig:
    """Per-sample augmentation of training images (never of validation samples).

    Attributes:
        domains: which datasets' samples are augmented: ``navigation`` (navigation and driving),
            ``all``, or ``none`` (the default: the paper trains without augmentation).
        goal_shift_px: the goal is shifted by up to this many pixels in x and y (uniform
            integers); the history is not.
        goal_shift_scope: ``all`` (the default) shifts every augmented sample's goal;
            ``distance_only`` only the goals of samples without an action label (every
            ``action_pad`` True: far goals, place goals that teach the distance only), so that
            the waypoints are learnt from goals seen from where they lead.
        brightness, contrast, saturation: factors uniform in ``[1 - v, 1 + v]`` (0 =
            unchanged), drawn once for the whole history and once for the goal; brightness
            scales the pixels, contrast scales them about the image mean, saturation about the
            grey image.
    """

    domains: Literal["none", "navigation", "all"] = "none"
    goal_shift_px: int = 0
    goal_shift_scope: Literal["all", "distance_only"] = "all"
    brightness: float = 0.0
    contrast: float = 0.0
    saturation: float = 0.0

    def validate(self):
        if self.goal_shift_px < 0:
            raise ConfigError(f"goal_shift_px: must be >= 0 pixels, got {self.goal_shift_px}")
        for name in ("brightness", "contrast", "saturation"):
            value = getattr(self, name)
            if not 0.0 <= value < 1.0:
                raise ConfigError(f"{name}: must be in [0, 1), got {value}")

    def applies_to(self, navigation: bool) -> bool:
        """Whether samples of a navigation (or driving) or an arm dataset are augmented."""
        return self.domains == "all" or (self.domains == "navigation" and navigation)


def shift_frames(frames: np.ndarray, dy: int, dx: int) -> np.ndarray:
    """Shift uint8 ``[N, H, W, 3]`` by (dy, dx) pixels (down, right), repeating the edge into
    the gap. Training's goal shift; the navigator's view shifts (a camera turned by a small
    yaw sees the scene moved sideways) use it too.

    The same pixels as padding by edge replication and cropping back (DrQ), read by clipped
    row, then column, indices (3x faster than building the padded copy)."""
    h, w = frames.shape[1:3]
    rows = np.clip(np.arange(h) - dy, 0, h - 1)
    cols = np.clip(np.arange(w) - dx, 0, w - 1)
    return frames.take(rows, axis=1).take(cols, axis=2)


def _colour(frames: np.ndarray, brightness: float, contrast: float,
            saturation: float) -> np.ndarray:
    """Brightness, then contrast about each frame's mean grey, then saturation; uint8 out.

    The three are linear in the pixels, so they are applied as one affine map (one pass over
    the frames instead of six): with ``L`` the luma weights (summing to 1) and ``m`` a
    frame's mean grey after brightness, saturation is ``x @ M`` with
    ``M = s I + (1 - s) L 1^T``, and the whole change ``x -> c b (x @ M) + (1 - c) m``.
    """
    n = frames.shape[0]
    pixels = frames.reshape(-1, 3).astype(np.float32)  # [N*H*W, 3]: 2-D matmuls are fast
    mix = saturation * np.eye(3, dtype=np.float32) + (1.0 - saturation) * _LUMA[:, None]
    mean_grey = brightness * (pixels @ _LUMA).reshape(n, -1).mean(axis=1)  # [N]
    out = (pixels @ (contrast * brightness * mix).astype(np.float32)).reshape(n, -1, 3)
    out += ((1.0 - contrast) * mean_grey).astype(np.float32)[:, None, None]
    np.clip(out, 0, 255, out=out)
    return np.rint(out, out=out).astype(np.uint8).reshape(frames.shape)


def augment_group(frames: np.ndarray, config: AugmentConfig, rng: np.random.Generator,
                  shift_px: int = 0, hold_still: bool = False) -> np.ndarray:
    """One random shift (up to ``shift_px``) and colour change, alike for every frame.

    Args:
        frames: uint8 ``[N, H, W, 3]`` (a history, oldest first, or a single goal ``N = 1``).
        config: the colour settings.
        rng: the sample's generator; a fixed number of draws whatever the settings.
        shift_px: the largest shift in x and y, in pixels.
        hold_still: draw the shift but do not apply it (so the generator's later draws, and
            with them the rest of the sample stream, do not depend on whether it applied).

    Returns:
        uint8 ``[N, H, W, 3]``.
    """
    s = shift_px
    dy, dx = (int(v) for v in rng.integers(-s, s + 1, size=2))
    factors = rng.uniform(-1.0, 1.0, size=3) * np.array(
        [config.brightness, config.contrast, config.saturation]) + 1.0
    out = shift_frames(frames, dy, dx) if (dy or dx) and not hold_still else frames
    if np.any(factors != 1.0):
        out = _colour(out, *factors)
    return out


def augment_sample(sample: dict[str, np.ndarray], config: AugmentConfig,
                   rng: np.random.Generator) -> dict[str, np.ndarray]:
    """The sample with its history (colour) and its goal (shift and colour) drawn apart."""
    sample = dict(sample)
    labelled_goal = (config.goal_shift_scope == "distance_only"
                     and not sample["action_pad"].all())
    sample["obs"] = augment_group(sample["obs"], config, rng)
    sample["goal"] = augment_group(sample["goal"][None], config, rng, config.goal_shift_px,
                                   hold_still=labelled_goal)[0]
    return sample
