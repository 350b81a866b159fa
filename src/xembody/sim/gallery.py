"""``xembody sim gallery``: pictures and videos of every simulated robot, task and scene.

Writes, under the output folder, for the arms:

- ``<embodiment>/<task>_<camera>.png``: the first frame of episode ``seed`` from every camera,
  and ``<embodiment>/<task>_<camera>_goal.png``: its goal image (the expert's end state);
- ``overview.png``: one contact sheet of all first frames (rows: arm and camera, columns: task);
- ``videos/<task>.mp4``: one expert episode per task on the reference arm, cameras side by side
  (H.264 through PyAV; a GIF where PyAV is missing);
- ``mjcf/<embodiment>_<task>.xml``: the generated MuJoCo scenes;
- ``manifest.json``: the files and, per episode, target, instruction and expert outcome.

For the mobile robots (``manifest["navigation"]``), per robot and scene:

- ``nav/<robot>/<scene>_forward.png``: the forward camera a few steps into the expert's run,
  ``nav/<robot>/<scene>_chase.png``: a view from behind the robot at the same moment;
- ``nav/grid/<robot>_<scene>.png``: the scene's occupancy grid for that robot (north up,
  blocked dark, the robot's keep-out margin grey) with the planned path (red), start (green)
  and goal (blue);
- ``nav/overview.png``: the forward views (rows: robot, columns: scene);
- ``nav/aliasing.md`` and each entry's ``aliasing``: the share of the route's nodes a robot
  could mistake for a place more than 20 steps away (see ``benchmarks/aliasing.py``);
- ``videos/nav_<robot>.mp4``: one expert run per robot, forward camera and chase view side by
  side; ``mobile_aloha`` adds its wrist camera and the whole Egg Nav/Pick/Place task.

Every file is written under a temporary name and renamed when complete.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw
from tqdm import tqdm

from xembody.sim.envs import make_env
from xembody.sim.manipulation.arms import EMBODIMENTS
from xembody.sim.manipulation.env import ManipulationEnv
from xembody.sim.manipulation.tasks import TASKS
from xembody.sim.mobile_manipulation import EMBODIMENT, SCENE
from xembody.sim.navigation.robots import ROBOTS
from xembody.sim.navigation.scenes import EVALUATION_SCENES
from xembody.sim.navigation.scenes.aliasing import aliasing, route_images


def _replace_into(path: Path, write) -> None:
    """Call ``write(tmp_path)`` then rename the temporary file to ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def save_png(path: Path, image: np.ndarray) -> None:
    _replace_into(path, lambda tmp: Image.fromarray(image).save(tmp, format="PNG"))


def save_video(path: Path, frames: list[np.ndarray], fps: float) -> Path:
    """H.264 mp4 with PyAV (or an animated GIF next to ``path`` without PyAV); returns the file."""
    try:
        import av
    except ImportError:
        gif = path.with_suffix(".gif")
        images = [Image.fromarray(f) for f in frames]
        _replace_into(gif, lambda tmp: images[0].save(
            tmp, format="GIF", save_all=True, append_images=images[1:],
            duration=int(1000 / fps), loop=0))
        return gif
    height, width = frames[0].shape[:2]

    def write(tmp: Path) -> None:
        with av.open(str(tmp), "w", format="mp4") as container:
            stream = container.add_stream("libx264", rate=max(1, int(round(fps))))
            stream.width, stream.height = width - width % 2, height - height % 2
            stream.pix_fmt = "yuv420p"
            for frame in frames:
                video_frame = av.VideoFrame.from_ndarray(
                    np.ascontiguousarray(frame[: stream.height, : stream.width]), format="rgb24")
                container.mux(stream.encode(video_frame))
            container.mux(stream.encode())

    _replace_into(path, write)
    return path


def _label(image: np.ndarray, text: str) -> np.ndarray:
    canvas = Image.fromarray(image)
    draw = ImageDraw.Draw(canvas)
    draw.rectangle((0, 0, canvas.width, 11), fill=(0, 0, 0))
    draw.text((2, 0), text, fill=(255, 255, 255))
    return np.asarray(canvas)


def write_gallery(out_dir: str | Path, *, image_size: int = 128, seed: int = 0,
                  embodiments: list[str] | None = None, tasks: list[str] | None = None,
                  video_embodiment: str = "widowx", progress: bool = True) -> dict:
    """Write the gallery (see the module docstring) and return the manifest.

    ``embodiments`` and ``tasks`` may name arms and tabletop tasks, mobile robots and scenes;
    naming only arms (or only tasks) leaves the other family out. With neither, everything.
    """
    scenes_requested = list(tasks or [])
    out = Path(out_dir)
    everything = embodiments is None and tasks is None
    requested = list(embodiments or [])
    embodiments = [e for e in (embodiments or EMBODIMENTS) if e in EMBODIMENTS]
    tasks = [t for t in (tasks or TASKS) if t in TASKS]
    size = (image_size, image_size)
    blank = np.zeros((*size, 3), np.uint8)
    manifest: dict = {"seed": seed, "image_size": image_size, "episodes": [], "videos": []}
    sheet_rows = []
    combos = [(e, t) for e in embodiments for t in tasks]
    for embodiment, task in tqdm(combos, desc="gallery", disable=not progress):
        env = ManipulationEnv(embodiment, task, image_size=size, terminate_on_success=False)
        obs, info = env.reset(seed=seed)
        files = []
        for role in env.cameras:
            for suffix, image in (("", obs[role]), ("_goal", info["goal_images"][role])):
                path = out / embodiment / f"{task}_{role}{suffix}.png"
                save_png(path, image)
                files.append(str(path.relative_to(out)))
        xml_path = out / "mjcf" / f"{embodiment}_{task}.xml"
        _replace_into(xml_path, lambda tmp, text=env.xml: tmp.write_text(text))
        manifest["episodes"].append({
            "embodiment": embodiment, "task": task, "target": info["target"],
            "instruction": info["instruction"], "goal_reached": bool(env.goal_reached),
            "files": files, "mjcf": str(xml_path.relative_to(out))})
        for role in env.cameras:
            label = f"{embodiment} {role}"
            row = next((r for r in sheet_rows if r[0] == label), None)
            if row is None:
                row = (label, {})
                sheet_rows.append(row)
            row[1][task] = _label(obs[role], f"{embodiment}/{task}/{role}")
        if embodiment == video_embodiment:
            manifest["videos"].append(_video(env, seed, out / "videos" / f"{task}.mp4", out))
        env.close()
    if sheet_rows:
        sheet = np.concatenate([np.concatenate([cells.get(t, blank) for t in tasks], axis=1)
                                for _, cells in sheet_rows], axis=0)
        save_png(out / "overview.png", sheet)
        manifest["overview"] = "overview.png"
    robots = [r for r in requested if r not in EMBODIMENTS] if not everything else None
    scenes = [t for t in (scenes_requested or []) if t not in TASKS]
    if everything or robots or scenes:
        manifest["navigation"] = write_navigation_gallery(
            out, image_size=image_size, seed=seed, robots=robots or None,
            scenes=scenes or None, progress=progress)
    _replace_into(out / "manifest.json",
                  lambda tmp: tmp.write_text(json.dumps(manifest, indent=2) + "\n"))
    return manifest


def _video(env, seed: int, path: Path, root: Path) -> dict:
    """Record the expert episode of ``seed`` as a video, cameras side by side."""
    obs, _ = env.reset(seed=seed)
    expert = env.make_expert()
    frames = [np.concatenate([obs[r] for r in env.cameras], axis=1)]
    success = False
    while not expert.done and env.steps < env.max_steps:
        obs, _, _, _, info = env.step(expert.act())
        frames.append(np.concatenate([obs[r] for r in env.cameras], axis=1))
        success = info["is_success"]
    written = save_video(path, frames, env.control_rate_hz)
    return {"task": env.task.name, "embodiment": env.arm.name, "file": str(written.relative_to(root)),
            "frames": len(frames), "success": bool(success)}


def navigation_pairs(robots: list[str] | None = None,
                     scenes: list[str] | None = None) -> list[tuple[str, str]]:
    """The (robot, scene) pairs the gallery shows: each mobile robot in its training scenes
    and in both evaluation scenes (the car on its roads), ``mobile_aloha`` in ``egg_kitchen``;
    restricted to ``robots`` and ``scenes`` when given."""
    pairs = []
    for name, robot in ROBOTS.items():
        own = list(robot.training_scenes)
        if robot.kind != "ackermann":
            own += list(EVALUATION_SCENES)
        pairs += [(name, scene) for scene in own]
    pairs.append((EMBODIMENT, SCENE))
    return [(r, s) for r, s in pairs
            if (robots is None or r in robots) and (scenes is None or s in scenes)]


def grid_picture(env, scale: int | None = None) -> np.ndarray:
    """The env's occupancy grid for its robot with the episode's path, start and goal, north
    up, upscaled to about 320 pixels (uint8 [H, W, 3])."""
    costmap = env.costmap
    grid = costmap.grid
    image = np.full((*grid.shape, 3), 235, np.uint8)
    image[~costmap.free] = 170
    image[grid.blocked] = 40
    i, j = grid.cell(env.path)
    image[i, j] = (220, 30, 30)
    for xy, colour in ((env.start_pose[:2], (30, 170, 60)), (env.goal, (40, 80, 220))):
        ci, cj = (int(v) for v in grid.cell(np.asarray(xy)))
        image[max(0, ci - 2):ci + 3, max(0, cj - 2):cj + 3] = colour
    scale = scale or max(1, 320 // max(grid.shape))
    return np.ascontiguousarray(image[::-1].repeat(scale, axis=0).repeat(scale, axis=1))


def write_navigation_gallery(out_dir: str | Path, *, image_size: int = 128, seed: int = 0,
                             robots: list[str] | None = None, scenes: list[str] | None = None,
                             steps_in: int = 8, progress: bool = True) -> list[dict]:
    """The mobile robots' part of the gallery (module docstring); returns its manifest."""
    out = Path(out_dir) / "nav"
    size = (image_size, image_size)
    entries, rows, videos_done = [], {}, set()
    pairs = navigation_pairs(robots, scenes)
    columns = list(dict.fromkeys(s for _, s in pairs))
    for robot_name, scene in tqdm(pairs, desc="gallery (navigation)", disable=not progress):
        env = make_env(robot_name, scene, image_size=size, terminate_on_success=False)
        obs, info = env.reset(seed=seed)
        expert = env.make_expert()
        first = [obs]
        for _ in range(steps_in):
            obs, *_ = env.step(expert.act())
            first.append(obs)
        files = {}
        views = {"forward": obs["image"], "chase": env.render_camera("chase", size)}
        if "wrist_image" in obs:
            views["wrist"] = obs["wrist_image"]
        for view, image in views.items():
            path = out / robot_name / f"{scene}_{view}.png"
            save_png(path, image)
            files[view] = str(path.relative_to(out.parent))
        grid_path = out / "grid" / f"{robot_name}_{scene}.png"
        save_png(grid_path, grid_picture(env))
        files["grid"] = str(grid_path.relative_to(out.parent))
        rows.setdefault(robot_name, {})[scene] = _label(obs["image"], f"{robot_name}/{scene}")
        entry = {"embodiment": robot_name, "scene": scene, "layout_seed": int(env.scene.seed),
                 "description": env.scene.description, "files": files,
                 "aliasing": _aliasing(robot_name, scene, seed)}
        if robot_name not in videos_done:
            videos_done.add(robot_name)
            entry["video"] = _nav_video(env, seed, out.parent / "videos" / f"nav_{robot_name}.mp4",
                                        out.parent)
        entries.append(entry)
        env.close()
    if rows:
        blank = np.zeros((*size, 3), np.uint8)
        sheet = np.concatenate([np.concatenate([cells.get(c, blank) for c in columns], axis=1)
                                for cells in rows.values()], axis=0)
        save_png(out / "overview.png", sheet)
    if entries:
        lines = ["# Visual aliasing of the routes", "",
                 f"Share of a route's 64 px nodes whose most similar node more than "
                 f"{ALIAS_FAR} steps away is closer (cosine distance of mean-centred pixels) "
                 f"than the node {ALIAS_NEAR} steps ahead: where a robot cannot tell places "
                 f"apart by their look. Layout {seed}; `benchmarks/aliasing.py` measures more "
                 "layouts.", "", "| robot | scene | nodes | aliased | share |", "|---|---|---|---|---|"]
        lines += [f"| {e['embodiment']} | {e['scene']} | {e['aliasing']['nodes']} | "
                  f"{e['aliasing']['aliased']} | {100 * e['aliasing']['share']:.1f}% |"
                  for e in entries]
        _replace_into(out / "aliasing.md", lambda tmp: tmp.write_text("\n".join(lines) + "\n"))
    return entries


ALIAS_NEAR, ALIAS_FAR = 5, 20


def _aliasing(robot: str, scene: str, layout: int) -> dict:
    """The aliasing measure of the route of ``scene``'s layout ``layout`` at 64 px, as
    ``benchmarks/aliasing.py`` takes it (:mod:`xembody.sim.navigation.scenes.aliasing`)."""
    result = aliasing(route_images(robot, scene, layout, size=64), near=ALIAS_NEAR, far=ALIAS_FAR)
    return {"nodes": int(result.nodes), "aliased": int(result.aliased),
            "share": float(result.share), "near": ALIAS_NEAR, "far": ALIAS_FAR, "image_size": 64}


def _nav_video(env, seed: int, path: Path, root: Path) -> dict:
    """One expert run of ``env``'s robot from ``seed``: forward (and wrist) camera and chase
    view side by side."""
    size = env.image_size

    def frame(obs):
        parts = [obs["image"]] + ([obs["wrist_image"]] if "wrist_image" in obs else [])
        return np.concatenate(parts + [env.render_camera("chase", size)], axis=1)

    obs, _ = env.reset(seed=seed)
    expert = env.make_expert()
    frames = [frame(obs)]
    info = {}
    while not expert.done and env.steps < env.max_steps:
        obs, _, _, _, info = env.step(expert.act())
        frames.append(frame(obs))
    written = save_video(path, frames, env.control_rate_hz)
    return {"file": str(written.relative_to(root)), "frames": len(frames),
            "success": bool(info.get("is_success")), "collisions": int(info.get("collisions", 0))}
