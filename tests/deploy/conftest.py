"""Deploy-test fixtures: a real (untrained) checkpoint on disk, and scripted fake policies."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from xembody.deploy.robot import ArmLimits, CameraInfo, RobotInfo
from xembody.policy_output import PolicyOutput
from xembody.testing import write_untrained_checkpoint


@pytest.fixture(autouse=True, scope="package")
def _one_torch_thread():
    """One intra-op thread: on a shared 2-core machine, torch's default spin-waiting threads
    made a cpu-tiny call take seconds instead of milliseconds."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory) -> Path:
    """cpu-tiny checkpoint trained on nothing, knowing go_stanford (navigation) and bridge."""
    return write_untrained_checkpoint(tmp_path_factory.mktemp("ckpt") / "checkpoints")


class ScriptedPolicy:
    """A stand-in for ``Policy`` whose outputs come from plain functions (no network).

    ``distance_fn(obs [B, C+1, H, W, 3], goal [B, H, W, 3] | None) -> [B]`` and
    ``chunk_fn(call_index, obs, goal) -> raw chunk [B, K, 7]``; every call is recorded in
    ``calls`` as a dict of its arguments.
    """

    def __init__(self, num_frames: int = 2, chunk: int = 8, distance_fn=None, chunk_fn=None,
                 spacing: float = 0.5, datasets=("nav", "arm")):
        self.config = SimpleNamespace(num_frames=num_frames, chunk=chunk, image_size=8,
                                      context=num_frames - 1)
        self.datasets = {name: None for name in datasets}
        self.spacing = spacing
        self.distance_fn = distance_fn or (lambda obs, goal: np.zeros(len(obs)))
        self.chunk_fn = chunk_fn or (lambda i, obs, goal: np.zeros((len(obs), chunk, 7)))
        self.calls: list[dict] = []

    def predict(self, obs_history, goal=None, *, dataset, num_samples=1, goal_mask=None,
                seed=None):
        obs = np.asarray(obs_history)
        goal = None if goal is None else np.asarray(goal)
        self.calls.append({"obs": obs.copy(), "goal": None if goal is None else goal.copy(),
                           "dataset": dataset, "num_samples": num_samples, "seed": seed,
                           "goal_mask": goal_mask})
        b = len(obs)
        raw = np.asarray(self.chunk_fn(len(self.calls) - 1, obs, goal), dtype=np.float64)
        raw = np.repeat(raw[:, None], num_samples, axis=1)  # [B, S, K, 7]
        deltas = np.stack([-raw[..., 2] * self.spacing, raw[..., 1] * self.spacing], -1)
        return PolicyOutput(actions=np.clip(raw, -1, 1).astype(np.float32),
                            raw_actions=raw.astype(np.float32),
                            distance=np.asarray(self.distance_fn(obs, goal), dtype=np.float32),
                            embedding=np.zeros((b, 4), dtype=np.float32),
                            waypoints=np.cumsum(deltas, axis=-2) if dataset == "nav" else None)


@pytest.fixture
def scripted():
    """``scripted(**kwargs)``: a new :class:`ScriptedPolicy`."""
    return ScriptedPolicy


def node_image(index: int, size: int = 8) -> np.ndarray:
    """A map image whose pixels hold its node index (the scripted distance reads it back)."""
    return np.full((size, size, 3), index, dtype=np.uint8)


def frame(value: int, shape=(4, 6, 3)) -> np.ndarray:
    """A camera frame whose pixels all hold ``value`` (scripted policies read it back)."""
    return np.full(shape, value, np.uint8)


def numbered_chunks(i, obs, goal, k=8, base=100):
    """Scripted chunk for call ``i``: dim 0 of step j is ``base * i + j``, [B, k, 7]."""
    chunk = np.zeros((len(obs), k, 7))
    chunk[:, :, 0] = base * i + np.arange(k)
    return chunk


class ArmRobot:
    """A fixed-camera arm adapter that shows ``image`` and records the commands it gets."""

    def __init__(self, image: np.ndarray, limits: ArmLimits | None = None):
        h, w, _ = image.shape
        self.info = RobotInfo("arm", {"wrist": CameraInfo("wrist", "wrist", h, w)}, 5.0,
                              arm=limits)
        self.image = image
        self.commands: list = []

    def reset(self) -> None:
        self.commands = []

    def observe(self) -> dict[str, np.ndarray]:
        return {"wrist": self.image}

    def apply(self, command) -> None:
        self.commands.append(command)
