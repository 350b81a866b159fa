"""Record scripted-expert episodes of a simulated arm as an RLDS dataset (TFDS on-disk layout).

``record_dataset("widowx", "cluttered_grasp", 100, "data/")`` writes
``data/sim_widowx_cluttered_grasp/1.0.0/`` with ``dataset_info.json``, ``features.json`` and
sharded ``.tfrecord`` files, readable by :class:`~xembody.data.formats.rlds.RldsReader` and by
``tensorflow_datasets.builder_from_directory``. Per step (OXE-style keys):

| key | type | meaning |
|---|---|---|
| ``steps/observation/image`` | JPEG ``[H, W, 3]`` | third-person camera (arms that have one) |
| ``steps/observation/wrist_image`` | JPEG ``[H, W, 3]`` | wrist camera (arms that have one) |
| ``steps/observation/state`` | float32 [7] | TCP position, rotation vector, gripper, arm's raw frame |
| ``steps/action`` | float32 [7] | the arm's RAW action, in its own convention |
| ``steps/language_instruction`` | text | e.g. "pick up the red cube" |
| ``steps/reward`` | float32 | 1 on the last step of a successful episode |
| ``steps/discount``, ``is_first``, ``is_last``, ``is_terminal`` | | RLDS flags |
| ``episode_metadata/seed``, ``success``, ``target`` | | the episode's seed, outcome and object |

An episode is the expert's actions plus one last step holding the final observation (after
the last action) with a zero-motion action, so the last frame shows the goal state.

Episode ``i`` is the ``i``-th seed from ``seed_start`` whose expert run succeeded (failures are
skipped unless ``keep_failures``). Worker processes record disjoint, consecutive seed ranges
and results are consumed in seed order, so the dataset is byte-identical for any worker count.
The writer builds the dataset in a hidden temporary folder and renames it when complete, so an
interrupted recording never leaves a dataset that reads as finished.
"""

from __future__ import annotations

import io
import itertools
import multiprocessing
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image
from tqdm import tqdm

from xembody.data.formats.rlds_writer import JPEG_QUALITY, write_rlds_dataset
from xembody.sim.manipulation.arms import get_embodiment
from xembody.sim.manipulation.env import ManipulationEnv
from xembody.sim.manipulation.tasks import make_task

VERSION = "1.0.0"
CAMERA_KEYS = {"third_person": "image", "wrist": "wrist_image"}


def dataset_name(embodiment: str, task: str) -> str:
    return f"sim_{embodiment}_{task}"


@dataclass(frozen=True)
class RecordConfig:
    """What to record (everything that changes the episodes' content)."""

    embodiment: str
    task: str
    image_size: tuple[int, int] = (64, 64)
    randomize: bool = True

    def make_env(self):
        return ManipulationEnv(self.embodiment, self.task, image_size=self.image_size,
                               randomize=self.randomize, goal_images=False,
                               terminate_on_success=False)

    def record(self, env, seed: int) -> dict:
        return record_episode(env, seed)


def features(config: RecordConfig) -> dict:
    """The RLDS feature description of a recording (``write_rlds_dataset`` format)."""
    arm = get_embodiment(config.embodiment)
    conv = arm.convention
    height, width = config.image_size
    observation = {
        CAMERA_KEYS[role]: {"type": "image", "shape": [height, width, 3], "encoding": "jpeg",
                            "doc": f"{role.replace('_', '-')} camera, RGB"}
        for role in ("third_person", "wrist") if role in arm.roles
    }
    observation["state"] = {
        "type": "tensor", "shape": [7], "dtype": "float32",
        "doc": (f"TCP position (raw axes {list(conv.position_axes)} in units of "
                f"1/{conv.position_scale:g} m), rotation vector from pointing down (raw axes "
                f"{list(conv.rotation_axes)}, 1/{conv.rotation_scale:g} rad), gripper in the "
                f"action's gripper code"),
    }
    gripper = conv.gripper
    return {
        "steps": {
            "observation": observation,
            "action": {
                "type": "tensor", "shape": [7], "dtype": "float32",
                "doc": (f"raw {arm.name} action: position delta along raw axes "
                        f"{list(conv.position_axes)} (x forward, y left, z up) times "
                        f"{conv.position_scale:g}/m, rotation delta along "
                        f"{list(conv.rotation_axes)} times {conv.rotation_scale:g}/rad"
                        + (f", clipped to +-{conv.clip:g}" if conv.clip else "")
                        + f", gripper ({gripper.mode}) open={gripper.open_value:g} "
                        f"closed={gripper.closed_value:g}"),
            },
            "language_instruction": {"type": "text", "doc": "task instruction"},
            "reward": {"type": "scalar", "dtype": "float32"},
            "discount": {"type": "scalar", "dtype": "float32"},
            "is_first": {"type": "tensor", "shape": [], "dtype": "bool"},
            "is_last": {"type": "tensor", "shape": [], "dtype": "bool"},
            "is_terminal": {"type": "tensor", "shape": [], "dtype": "bool"},
        },
        "episode_metadata": {
            "seed": {"type": "scalar", "dtype": "int64", "doc": "xembody.sim episode seed"},
            "success": {"type": "scalar", "dtype": "bool", "doc": "the expert solved the task"},
            "target": {"type": "text", "doc": "name of the object the episode is about"},
        },
    }


def _jpeg(image: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(image).save(buffer, format="JPEG", quality=JPEG_QUALITY)
    return buffer.getvalue()


def record_episode(env, seed: int) -> dict:
    """Run the expert of episode ``seed`` in ``env``; the episode as a writer dict (JPEG bytes)."""
    obs, _ = env.reset(seed=seed)
    expert = env.make_expert()
    frames = {role: [] for role in env.cameras}
    states, actions = [], []

    def keep(observation):
        for role in env.cameras:
            frames[role].append(_jpeg(observation[role]))
        states.append(observation["state"])

    success = False
    while not expert.done and env.steps < env.max_steps:
        keep(obs)
        action = expert.act()
        actions.append(action)
        obs, _, _, _, info = env.step(action)
        success = info["is_success"]
    keep(obs)
    actions.append(env.to_raw(np.array([0, 0, 0, 0, 0, 0, env.gripper_state])))
    length = len(actions)
    last = np.arange(length) == length - 1
    instruction = env.task_state.instruction
    return {
        "steps": {
            "observation": {**{CAMERA_KEYS[r]: frames[r] for r in env.cameras},
                            "state": np.stack(states).astype(np.float32)},
            "action": np.stack(actions).astype(np.float32),
            "language_instruction": [instruction] * length,
            "reward": (last & success).astype(np.float32),
            "discount": np.ones(length, np.float32),
            "is_first": np.arange(length) == 0,
            "is_last": last,
            "is_terminal": last & success,
        },
        "episode_metadata": {"seed": np.int64(seed), "success": bool(success),
                             "target": env.task_state.target},
    }


# A recording config is any hashable object with ``embodiment``, ``task``, ``make_env()`` and
# ``record(env, seed) -> episode dict`` whose ``episode_metadata`` has ``success``: the arms'
# RecordConfig here, the mobile robots' NavRecordConfig in sim.navigation.record.
_WORKER_ENVS: dict[object, object] = {}


def _record_range(job: tuple) -> list[dict]:
    """Worker: record seeds ``[start, stop)`` with this process's env for ``config``."""
    config, start, stop = job
    if config not in _WORKER_ENVS:
        _WORKER_ENVS[config] = config.make_env()
    env = _WORKER_ENVS[config]
    return [config.record(env, seed) for seed in range(start, stop)]


def _batches(config, seed_start: int, chunk: int, workers: int) -> Iterator[list]:
    """Recorded episodes of consecutive seed ranges ``[s, s + chunk)``, in seed order, forever."""
    starts = itertools.count(seed_start, chunk)
    if workers == 1:
        for start in starts:
            yield _record_range((config, start, start + chunk))
        return
    # spawn, not fork: a forked OpenGL context is not usable in the child
    pool = multiprocessing.get_context("spawn").Pool(workers)
    pending: deque = deque()
    try:
        while True:
            while len(pending) < 2 * workers:  # a bounded window of ranges in flight
                start = next(starts)
                pending.append(pool.apply_async(_record_range, ((config, start, start + chunk),)))
            yield pending.popleft().get()
    finally:
        # Let the few ranges in flight finish and join, rather than Pool.terminate(): killing
        # workers mid-render sometimes left terminate() waiting forever on its handler threads.
        pool.close()
        for result in pending:
            result.wait()
        pool.join()


def record_episodes(config, episodes: int, *, seed_start: int = 0,
                    workers: int = 1, keep_failures: bool = False,
                    progress: bool = True) -> Iterator[dict]:
    """Yield ``episodes`` recorded episodes of ``config`` (a :class:`RecordConfig` or any
    config of the same shape, see ``_WORKER_ENVS``), in seed order, using ``workers``
    processes."""
    if episodes < 1:
        raise ValueError(f"episodes: expected >= 1, got {episodes}")
    if workers < 1:
        raise ValueError(f"workers: expected >= 1, got {workers}")
    chunk = max(1, min(8, episodes // (4 * workers)))
    batches = _batches(config, seed_start, chunk, workers)
    done = 0
    with tqdm(total=episodes, desc=dataset_name(config.embodiment, config.task), unit="ep",
              disable=not progress) as bar:
        try:
            for batch in batches:
                for episode in batch:
                    if not (keep_failures or episode["episode_metadata"]["success"]):
                        continue
                    yield episode
                    done += 1
                    bar.update(1)
                    if done == episodes:
                        return
        finally:
            batches.close()  # terminates the worker pool


def record_dataset(embodiment: str, task: str, episodes: int, out_dir: str | Path, *,
                   workers: int = 1, seed_start: int = 0, image_size: tuple[int, int] = (64, 64),
                   randomize: bool = True, keep_failures: bool = False,
                   episodes_per_shard: int = 100, overwrite: bool = False,
                   progress: bool = True) -> Path:
    """Record ``episodes`` expert episodes into ``out_dir/sim_<embodiment>_<task>/1.0.0``.

    Returns the dataset folder. See the module docstring for the layout and guarantees.
    """
    arm = get_embodiment(embodiment)
    task_obj = make_task(task)
    config = RecordConfig(embodiment, task, tuple(image_size), randomize)
    stream = record_episodes(config, episodes, seed_start=seed_start, workers=workers,
                             keep_failures=keep_failures, progress=progress)
    description = (f"xembody.sim: {arm.description}; task {task}: {task_obj.description}. "
                   f"Scripted noisy expert, {arm.control_rate_hz:g} Hz, seeds from "
                   f"{seed_start}, {'all' if keep_failures else 'successful'} episodes.")
    try:
        return write_rlds_dataset(out_dir, dataset_name(embodiment, task), VERSION,
                                  features(config), {"train": stream}, description=description,
                                  episodes_per_shard=episodes_per_shard, overwrite=overwrite)
    finally:
        stream.close()
