"""Cut an indexed episode into one goal-reaching training sample (docs/architecture.md, "A training sample").

Given a random generator, :func:`draw_sample` picks the camera, the current step t, the goal
offset and the goal mask, then reads only the frames it needs. Everything random comes from the
generator it is given, so a sample is a pure function of (data, config, generator seed).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from xembody.config import ConfigError
from xembody.data.augment import AugmentConfig
from xembody.data.index import DatasetIndex, EpisodeEntry
from xembody.data.transforms import history_indices


@dataclass
class SamplingConfig:
    """How samples are cut from episodes.

    Attributes:
        context: C, the number of past frames; the observation holds C+1 frames t-C..t.
        chunk_size: K, the number of future actions predicted.
        goal_min, goal_max: the goal frame is t+g with g uniform in [goal_min, goal_max] steps
            (paper: 20-40), clamped to the last frame.
        navigation_goal_range: (min, max) steps that replace goal_min..goal_max for navigation
            and driving datasets (min may be 0: the goal is the current frame, distance 0);
            None (the default, the paper's text) uses goal_min..goal_max everywhere. Why a map
            navigator wants short goals here: docs/data.md, "Sampling".
        navigation_far_goal_prob: share of navigation (and driving) samples whose goal is a
            frame of the same episode MORE than the goal range's maximum M steps away, before
            or after t, labelled distance M, with the goal shown and ``action_pad`` all True
            (no action loss). An episode with no frame that far gives an ordinary goal. 0 (the
            default) draws nothing extra from the generator, so existing sample streams are
            unchanged. Why: docs/data.md, "Sampling".
        navigation_place_goal_prob: share of navigation samples whose goal (t+g, drawn as
            usual) is replaced by a frame of ANOTHER trajectory taken where this one is at
            t+g (within ``navigation_place_radius``), with the same label g and this
            trajectory's actions (:mod:`xembody.data.places`). Needs a dataset with
            ``places.json``; elsewhere, where no other run passed that place, and for hidden
            goals, the goal stays. 0 (the default) draws nothing extra.
        navigation_place_goal_actions: whether a place goal labels this trajectory's actions
            too (True, the default) or teaches the distance only (False: ``action_pad`` all
            True). Another run's frame is a view from up to the place radius aside, where the
            waypoints of this run do not lead: as an action label it is noise in exactly the
            sideways offset the action head must learn to correct (docs/data.md, "Sampling").
        navigation_place_radius: (metres, radians): another run's frame is at the place when
            its pose is within this distance and heading.
        navigation_turn_weight: w >= 0; the train split of a navigation dataset draws its step t
            with probability proportional to ``1 + w * |turn_t| / mean |turn|``, turn_t being
            the summed sideways motion of t's action chunk (0 on a straight, largest in a
            corner). 0 (the default) draws every step alike, and the sample stream is the one
            without the option (docs/data.md, "Sampling").
        distance_pairs: P >= 0 more goals per sample, each a frame of the sample's episode and
            camera at t + g, g drawn like the sample's own goal offset (clamped to the last
            frame), delivered as ``pair_goals`` uint8 [P, H, W, 3] and ``pair_distance``
            float32 [P]: distance labels that a model with a distance encoder
            (``model.distance_input: pair_encoder``) learns from at one encoder pass each;
            augmentation leaves them as recorded. 0 (the default) draws nothing extra, so
            existing sample streams are unchanged (docs/data.md, "Sampling").
        imitate_drift: learn the waypoints of steps a dataset marks as drift (its spec's
            ``navigation.drift_key``: the simulated expert's excursions) like any other; False
            (the default) pads a chunk from its first drift step on, so that the frames a drift
            leaves are labelled with the driver's steering back (DART's rule: perturbed states,
            the expert's labels; docs/data.md, "Sampling").
        goal_mask_prob: probability that the goal is hidden from the model (goal_mask True).
        image_size: (height, width) of every image after the aspect-preserving resize.
        views: ``all`` (a camera drawn uniformly per sample among the spec's usable views) or
            ``wrist_only`` (manipulation datasets use their wrist camera only; the paper's
            egocentric ablation). Navigation datasets always use their forward camera.
        short_episodes: episodes shorter than max(C+1, goal min+1) steps: ``error``, ``skip``
            (counted and logged) or ``keep`` (the window repeats frames, the goal is clamped).
        val_fraction: share of episodes held out for validation where a dataset has no
            held-out split of its own.
        augment: training-time augmentation, the history and the goal drawn apart (off by
            default; see :mod:`xembody.data.augment`). Validation samples are never augmented.
    """

    context: int = 5
    chunk_size: int = 8
    goal_min: int = 20
    goal_max: int = 40
    navigation_goal_range: tuple[int, int] | None = None
    navigation_far_goal_prob: float = 0.0
    navigation_place_goal_prob: float = 0.0
    navigation_place_radius: tuple[float, float] = (0.2, 0.3)
    navigation_place_goal_actions: bool = True
    navigation_turn_weight: float = 0.0
    distance_pairs: int = 0
    imitate_drift: bool = False
    goal_mask_prob: float = 0.5
    image_size: tuple[int, int] = (96, 96)
    views: Literal["all", "wrist_only"] = "all"
    short_episodes: Literal["error", "skip", "keep"] = "error"
    val_fraction: float = 0.05
    augment: AugmentConfig = field(default_factory=AugmentConfig)

    def validate(self):
        if self.context < 0:
            raise ConfigError(f"context: must be >= 0, got {self.context}")
        if self.chunk_size < 1:
            raise ConfigError(f"chunk_size: must be >= 1, got {self.chunk_size}")
        if not 1 <= self.goal_min <= self.goal_max:
            raise ConfigError(
                f"goal_min: need 1 <= goal_min <= goal_max, got {self.goal_min}..{self.goal_max}"
            )
        if self.navigation_goal_range is not None:
            lo, hi = self.navigation_goal_range
            if not 0 <= lo <= hi:
                raise ConfigError(f"navigation_goal_range: need 0 <= min <= max, got "
                                  f"{list(self.navigation_goal_range)}")
        if not 0.0 <= self.navigation_far_goal_prob < 1.0:
            raise ConfigError(f"navigation_far_goal_prob: must be in [0, 1), got "
                              f"{self.navigation_far_goal_prob}")
        if not 0.0 <= self.navigation_place_goal_prob <= 1.0:
            raise ConfigError(f"navigation_place_goal_prob: must be in [0, 1], got "
                              f"{self.navigation_place_goal_prob}")
        if len(self.navigation_place_radius) != 2 or not all(
                v > 0 for v in self.navigation_place_radius):
            raise ConfigError(f"navigation_place_radius: need (metres > 0, radians > 0), got "
                              f"{list(self.navigation_place_radius)}")
        if not self.navigation_turn_weight >= 0.0:
            raise ConfigError(f"navigation_turn_weight: must be >= 0, got "
                              f"{self.navigation_turn_weight}")
        if self.distance_pairs < 0:
            raise ConfigError(f"distance_pairs: must be >= 0, got {self.distance_pairs}")
        if not 0.0 <= self.goal_mask_prob <= 1.0:
            raise ConfigError(f"goal_mask_prob: must be in [0, 1], got {self.goal_mask_prob}")
        if min(self.image_size) < 8:
            raise ConfigError(f"image_size: must be at least 8x8 pixels, got {list(self.image_size)}")
        if not 0.0 <= self.val_fraction < 1.0:
            raise ConfigError(f"val_fraction: must be in [0, 1), got {self.val_fraction}")

    def goal_range(self, navigation: bool) -> tuple[int, int]:
        """(min, max) goal offset in steps for a navigation (or driving) or an arm dataset."""
        if navigation and self.navigation_goal_range is not None:
            return self.navigation_goal_range
        return self.goal_min, self.goal_max

    def min_episode_length(self, navigation: bool = False) -> int:
        """Episodes shorter than this are ``short_episodes``."""
        return max(self.context + 1, self.goal_range(navigation)[0] + 1, 2)


def usable_cameras(index: DatasetIndex, entry: EpisodeEntry, views: str) -> tuple[str, ...]:
    """The cameras a sample of this episode may use under the ``views`` setting."""
    if views == "wrist_only" and not index.spec.is_navigation:
        wrist = {c.key for c in index.spec.cameras if c.role == "wrist"}
        return tuple(c for c in entry.cameras if c in wrist)
    return entry.cameras


def draw_sample(
    index: DatasetIndex,
    entry: EpisodeEntry,
    t: int,
    rng: np.random.Generator,
    config: SamplingConfig,
    split: str = "train",
) -> dict[str, np.ndarray]:
    """Build one training sample of episode ``entry`` at step ``t``.

    Returns the dict of docs/architecture.md: ``obs`` uint8 [C+1, H, W, 3], ``goal`` uint8 [H, W, 3],
    ``goal_mask`` bool, ``actions`` float32 [K, 7] (normalized), ``action_pad`` bool [K],
    ``distance`` float32 (steps), plus ``t``, ``goal_index`` (the goal's frame in its episode:
    another one for a place goal), ``place_goal`` bool (the goal is another run's frame) and
    ``camera_id`` (the camera's position in the spec's camera list) for analysis and debugging;
    with ``config.distance_pairs`` = P > 0 also ``pair_goals`` uint8 [P, H, W, 3] and
    ``pair_distance`` float32 [P] (drawn last, so the rest of the sample is the one without).
    ``split``: the split ``entry`` is in; place goals come from that split's episodes only.
    ``dataset_id``/``domain_id`` are added by the mixture.
    """
    cameras = usable_cameras(index, entry, config.views)
    if not cameras:
        raise ConfigError(
            f"sampling.views: '{config.views}' leaves no camera for dataset '{index.spec.name}' "
            f"(episode {entry.ref.episode_id} has {list(entry.cameras)})"
        )
    camera = cameras[int(rng.integers(len(cameras)))]
    goal_min, goal_max = config.goal_range(index.spec.is_navigation)
    offset = int(rng.integers(goal_min, goal_max + 1))
    goal_index = min(t + offset, entry.length - 1)
    goal_mask = bool(rng.random() < config.goal_mask_prob)
    distance = goal_index - t
    raw, pad = entry.actions.chunk(t, config.chunk_size, config.imitate_drift)
    far = None
    if (index.spec.is_navigation and config.navigation_far_goal_prob > 0
            and rng.random() < config.navigation_far_goal_prob):
        far = _far_goal(t, entry.length, goal_max, rng)
        if far is not None:  # the actions do not lead there: none is a label
            goal_index, distance, goal_mask = far, goal_max, False
            raw, pad = np.zeros_like(raw), np.ones_like(pad)
    goal_entry = entry
    # a hidden goal is never seen: no other run's episode is read for it
    if (far is None and not goal_mask and index.spec.is_navigation
            and config.navigation_place_goal_prob > 0
            and rng.random() < config.navigation_place_goal_prob):
        table = index.place_table(*config.navigation_place_radius, split=split)
        match = table.match(entry, goal_index, rng) if table is not None else None
        if match is not None and camera in match[0].cameras:
            goal_entry, goal_index = match
            if not config.navigation_place_goal_actions:
                raw, pad = np.zeros_like(raw), np.ones_like(pad)

    history = history_indices(t, config.context)
    pairs = ([min(t + int(g), entry.length - 1)
              for g in rng.integers(goal_min, goal_max + 1, size=config.distance_pairs)]
             if config.distance_pairs else [])
    wanted = sorted(set(history + pairs + ([goal_index] if goal_entry is entry else [])))
    frames = index.frames_at(entry, camera, wanted, config.image_size)  # one read, each once
    row = {i: k for k, i in enumerate(wanted)}
    if goal_entry is entry:
        goal = frames[row[goal_index]]
    else:
        goal = index.frames_at(goal_entry, camera, [goal_index], config.image_size)[0]
    extra = {}
    if config.distance_pairs:
        extra = {"pair_goals": frames[[row[i] for i in pairs]],
                 "pair_distance": np.array([i - t for i in pairs], dtype=np.float32)}
    return {
        "obs": frames[[row[i] for i in history]],
        "goal": goal,
        "goal_mask": np.bool_(goal_mask),
        "actions": index.stats.normalize(raw),
        "action_pad": pad,
        "distance": np.float32(distance),
        "camera_id": np.int64([c.key for c in index.spec.cameras].index(camera)),
        "t": np.int64(t),
        "goal_index": np.int64(goal_index),
        "place_goal": np.bool_(goal_entry is not entry),
        **extra,
    }


def _far_goal(t: int, length: int, max_steps: int, rng: np.random.Generator) -> int | None:
    """A frame index more than ``max_steps`` from ``t`` (either side), uniform over those of
    an episode of ``length`` frames; None when the episode has none."""
    before = max(0, t - max_steps)          # frames 0 .. t-max-1
    after = max(0, length - (t + max_steps + 1))  # frames t+max+1 .. length-1
    if before + after == 0:
        return None
    k = int(rng.integers(before + after))
    return k if k < before else t + max_steps + 1 + (k - before)
