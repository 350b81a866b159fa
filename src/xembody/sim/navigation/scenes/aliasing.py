"""Visual aliasing along a route: how often a far-away place looks more like here than the
place a few steps ahead does.

:func:`aliasing` is the measure (pure numpy); :func:`route_images` drives the expert along a
route at 4 Hz and returns the forward images, as ``xembody sim record-map`` does (for a
training family: the route the env draws for the layout seed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from xembody.sim.envs import mobile_env_class

TIE = 1e-9


@dataclass(frozen=True)
class Aliasing:
    """Result of :func:`aliasing`: ``aliased`` of ``nodes`` counted nodes (``share`` =
    aliased / nodes); ``worst`` lists ``(node, far node)`` pairs of the aliased ones."""

    nodes: int
    aliased: int
    worst: tuple[tuple[int, int], ...]

    @property
    def share(self) -> float:
        return self.aliased / self.nodes if self.nodes else 0.0


def cosine_distances(images: np.ndarray) -> np.ndarray:
    """``[N, N]`` cosine distances (0 same .. 2 opposite) of the images ``[N, ...]`` after
    subtracting each image's own mean (so brightness offsets do not count)."""
    x = np.asarray(images, dtype=np.float64).reshape(len(images), -1)
    x = x - x.mean(axis=1, keepdims=True)
    norm = np.linalg.norm(x, axis=1, keepdims=True)
    x = x / np.where(norm > 0, norm, 1.0)
    return 1.0 - x @ x.T


def aliasing(images: np.ndarray, *, near: int = 5, far: int = 20) -> Aliasing:
    """Nodes ``i`` (images ``[N, H, W, C]`` in route order, one per step) whose most similar
    node more than ``far`` steps away (``|j - i| > far``) is closer, by
    :func:`cosine_distances`, than node ``i + near`` (by more than :data:`TIE`: rounding
    noise between equal images is no aliasing). Counted: nodes with a node ``near``
    steps ahead and at least one node more than ``far`` steps away."""
    if near < 1 or far < near:
        raise ValueError(f"need 1 <= near <= far, got near={near}, far={far}")
    n = len(images)
    d = cosine_distances(images)
    idx = np.arange(n)
    counted, aliased, pairs = 0, 0, []
    for i in range(n - near):
        away = np.abs(idx - i) > far
        if not away.any():
            continue
        counted += 1
        j = int(np.argmin(np.where(away, d[i], np.inf)))
        if d[i, j] < d[i, i + near] - TIE:
            aliased += 1
            pairs.append((i, j))
    return Aliasing(counted, aliased, tuple(pairs))


def route_images(embodiment: str, scene: str, layout: int, *, size: int = 64,
                 noise: float = 0.3) -> np.ndarray:
    """Forward images ``uint8 [T, size, size, 3]`` of the route expert (nominal speed, less
    noise) on layout ``layout`` of ``scene``, episode seed = layout seed, with the drawn look:
    exactly the nodes ``record-map`` saves (training families: the route drawn for it)."""
    env = mobile_env_class(embodiment)(embodiment, scene, image_size=(size, size),
                                       layout_seed=layout, terminate_on_success=False)
    try:
        obs, _ = env.reset(seed=layout)
        expert = env.make_route_expert(noise)
        frames = [obs["image"]]
        while not expert.done and env.steps < env.max_steps:
            obs, *_ = env.step(expert.act())
            frames.append(obs["image"])
    finally:
        env.close()
    return np.stack(frames)
