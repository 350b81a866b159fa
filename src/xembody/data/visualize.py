"""Draw a dataset's ALIGNED actions on its frames, to check an axis mapping by eye.

The paper's authors checked every dataset's action frame by hand, looking at (observation,
action, next observation) triples. ``xembody data visualize`` makes that a one-command check:
a strip of consecutive frames, each with the unified action of that step drawn on it

- an arrow for the motion in the image plane, drawn as the wrist camera would see it
  (unified +y = left -> arrow left, unified +x = forward -> arrow up);
- a marker for the motion along the viewing axis: a cross (x in a circle) for moving INTO the
  image (unified -z, "down" for the wrist camera, "forward" for a mobile robot), a dot in a
  circle for moving out of it;
- the gripper state (open / closed) and a bar chart of the 7 normalized values.

On a wrist or forward camera a correct mapping shows the arrows pointing where the next frames'
view moves to; see docs/datasets.md for how to read third-person views and which sign to flip.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from xembody.atomic import atomic_path, write_json_atomic
from xembody.data.index import DatasetIndex, EpisodeEntry

DIM_NAMES = ["x", "y", "z", "roll", "pitch", "yaw", "grip"]


def aligned_steps(entry: EpisodeEntry, steps: list[int]) -> np.ndarray:
    """The unified raw action of each step (the first row of the chunk at that step), [N, 7];
    drift steps show the motion recorded, as every other step does."""
    return np.stack([entry.actions.chunk(t, 1, imitate_drift=True)[0][0] for t in steps])


def render_action_strip(
    index: DatasetIndex,
    entry: EpisodeEntry,
    out: str | Path,
    *,
    camera: str | None = None,
    start: int = 0,
    count: int = 8,
    stride: int = 1,
) -> Path:
    """Write a PNG strip of ``count`` frames from step ``start`` with their aligned actions.

    Also writes ``<out>.json`` with the steps, raw and normalized actions that were drawn.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    episode = index.episode(entry)
    camera = camera or entry.cameras[0]
    frames_src = episode.camera(camera)
    steps = [t for t in range(start, min(entry.length, start + count * stride), stride)]
    if not steps:
        raise ValueError(f"start step {start} is past the episode's {entry.length} steps")
    frames = frames_src.decode_many(steps)
    raw = aligned_steps(entry, steps)
    norm = index.stats.normalize(raw)

    n = len(steps)
    fig, axes = plt.subplots(2, n, figsize=(2.1 * n, 3.6), squeeze=False,
                             gridspec_kw={"height_ratios": [2.2, 1]})
    for i, (t, frame, a) in enumerate(zip(steps, frames, norm)):
        ax = axes[0, i]
        h, w = frame.shape[:2]
        ax.imshow(frame)
        cx, cy, reach = w / 2, h / 2, 0.42 * min(h, w)
        # image-plane motion as the egocentric camera sees it: +y left, +x up
        dx, dy = -a[1] * reach, -a[0] * reach
        if abs(dx) + abs(dy) > 0.02 * reach:
            ax.annotate("", xy=(cx + dx, cy + dy), xytext=(cx, cy),
                        arrowprops={"arrowstyle": "-|>", "color": "yellow", "lw": 2.2})
        if abs(a[2]) > 0.02:
            radius = (0.05 + 0.12 * abs(a[2])) * min(h, w)
            ax.add_patch(Circle((cx, cy), radius, fill=False, color="cyan", lw=1.8))
            if a[2] < 0:  # into the image
                ax.plot([cx - radius * 0.7, cx + radius * 0.7], [cy - radius * 0.7, cy + radius * 0.7],
                        color="cyan", lw=1.5)
                ax.plot([cx - radius * 0.7, cx + radius * 0.7], [cy + radius * 0.7, cy - radius * 0.7],
                        color="cyan", lw=1.5)
            else:
                ax.plot([cx], [cy], "o", color="cyan", ms=3)
        if not index.spec.is_navigation:
            closed = a[6] > 0
            ax.text(2, h - 3, "closed" if closed else "open", color="white", fontsize=7,
                    bbox={"facecolor": "red" if closed else "green", "pad": 1, "lw": 0})
        ax.set_title(f"t={t}", fontsize=8)
        ax.axis("off")
        bars = axes[1, i]
        bars.bar(range(7), a, color=["C0", "C1", "C2", "C3", "C4", "C5", "C7"])
        bars.set_ylim(-1.05, 1.05)
        bars.axhline(0, color="k", lw=0.5)
        bars.set_xticks(range(7), DIM_NAMES, fontsize=5, rotation=90)
        bars.tick_params(axis="y", labelsize=5)
    fig.suptitle(
        f"{index.name} / {entry.ref.episode_id} / {camera}: aligned action "
        "(arrow: image-plane motion, +y left, +x up; X in circle: into image (-z); dot: out)",
        fontsize=7,
    )
    fig.tight_layout()
    out = Path(out)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    write_json_atomic(out.with_suffix(".json"), {
        "dataset": index.name, "episode": entry.ref.episode_id, "camera": camera,
        "steps": steps, "raw_unified": raw.tolist(), "normalized": norm.tolist(),
    })
    return out
