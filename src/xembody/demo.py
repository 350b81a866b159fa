"""``xembody demo``: the whole system end to end on one CPU machine.

1. **Record** a small cross-embodiment mixture in the simulator, through the real formats: the
   WidowX arm's two-object reaching as RLDS (TFDS layout) and the LoCoBot base driving indoor
   scenes in the GNM layout (plus, in the full demo, the car as BDD100K video + GPS).
2. **Train** ``cpu-small`` on the 50/50 manipulation/navigation mixture (the paper's rule),
   with a progress bar; checkpoints, TensorBoard logs and the configs used land in the run.
3. **Evaluate** in closed loop on held-out seeds and scenes: two-object reaching (wrist camera,
   goal image) and LoCoBot navigation by a recorded map in the held-out hallway, next to the
   expert and random references of the same harness.
4. **Report**: ``report.md`` with the data, training and evaluation tables, plots, rollout
   videos and ``results.json``.

``--quick`` runs every stage at toy size (minutes), to check an installation.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import yaml

from xembody.atomic import atomic_path, write_json_atomic
from xembody.data.mixture import Mixture, MixtureConfig
from xembody.eval.agents import AgentSpec
from xembody.eval.report import markdown_table, write_report
from xembody.eval.run import evaluate
from xembody.eval.suites import EvalTask
from xembody.sim.navigation.record import (
    RECORDING_FORMAT,
    SIM_INFO,
    record_bdd100k_dataset,
    record_gnm_dataset,
)
from xembody.sim.record import record_dataset
from xembody.train.config import TrainConfig
from xembody.train.loop import train


@dataclass(frozen=True)
class DemoPlan:
    """Sizes of every stage."""

    reach_episodes: int
    nav_trajectories: int
    car_clips: int
    train_steps: int
    batch_size: int
    eval_episodes: int
    nav_eval_episodes: int
    manipulation_share: float = 0.5
    workers: int = 2
    image_size: int = 64
    # the LoCoBot expert drifts off its path about once per 5 s and steers back (recovery
    # data, see xembody.sim.navigation.expert); measured in docs/eval.md
    nav_excursion_rate: float = 0.2


FULL = DemoPlan(reach_episodes=1500, nav_trajectories=300, car_clips=40, train_steps=2000,
                batch_size=64, eval_episodes=20, nav_eval_episodes=8)
QUICK = DemoPlan(reach_episodes=24, nav_trajectories=8, car_clips=0, train_steps=30,
                 batch_size=16, eval_episodes=2, nav_eval_episodes=2)


def _record(plan: DemoPlan, data: Path) -> list[dict]:
    """Record the mixture's datasets (skipping any already complete in ``data``)."""
    size = (plan.image_size, plan.image_size)
    datasets = []
    reach = data / "sim_widowx_two_object_reach" / "1.0.0"
    if not reach.exists():
        record_dataset("widowx", "two_object_reach", plan.reach_episodes, data,
                       workers=plan.workers, image_size=size)
    datasets.append({"spec": "sim_widowx", "name": "sim_widowx_two_object_reach",
                     "path": str(reach.relative_to(data)), "weight": 1.0})
    nav = data / "sim_locobot_indoor"
    if not nav.exists():
        record_gnm_dataset("locobot", "indoor", plan.nav_trajectories, data,
                           workers=plan.workers, image_size=size,
                           excursion_rate=plan.nav_excursion_rate)
    _check_recording(nav, plan.nav_excursion_rate)
    datasets.append({"spec": "sim_locobot", "name": "sim_locobot_indoor",
                     "path": str(nav.relative_to(data))})
    if plan.car_clips:
        car = data / "sim_car_road"
        if not car.exists():
            record_bdd100k_dataset(plan.car_clips, data, workers=plan.workers, image_size=size)
        datasets.append({"spec": "sim_car", "name": "sim_car_road",
                         "path": str(car.relative_to(data))})
    return datasets


def _check_recording(dataset: Path, rate: float) -> None:
    """Refuse a navigation dataset left by an earlier demo that recorded another way."""
    info = json.loads((dataset / SIM_INFO).read_text())
    found = {"excursion_rate": (info.get("excursion_rate", 0.0), rate),
             "recording_format": (info.get("recording_format", 1), RECORDING_FORMAT)}
    for key, (recorded, wanted) in found.items():
        if recorded != wanted:
            raise ValueError(f"{dataset / SIM_INFO}: '{key}' is {recorded}, this demo "
                             f"records {wanted}; delete {dataset} (or use another --out) to "
                             "record it again")


def _configs(plan: DemoPlan, out: Path, datasets: list[dict]) -> Path:
    """Write the mixture and training configs of the run (so it can be rerun or changed)."""
    configs = out / "configs"
    configs.mkdir(parents=True, exist_ok=True)
    mixture = {"data_root": str((out / "data").resolve()),
               "balance": {"manipulation": plan.manipulation_share,
                           "navigation": 1.0 - plan.manipulation_share},
               "datasets": datasets}
    (configs / "mixture.yaml").write_text(yaml.safe_dump(mixture, sort_keys=False))
    train = {
        "data": {"mixture": "mixture.yaml", "num_workers": "auto",
                 # Arm goals 20-40 steps ahead (the paper); navigation goals 0-20 (GNM /
                 # NoMaD's min_dist_cat 0), so the distance head learns the short distances
                 # the topological navigator localizes with, down to "standing on the node".
                 # corners drawn in proportion to their turn: the hallway's failures are at
                 # corners (docs/eval.md, layer 15)
                 "sampling": {"goal_min": 20, "goal_max": 40, "navigation_goal_range": [0, 20],
                              "navigation_turn_weight": 2.0,
                              "goal_mask_prob": 0.25, "views": "wrist_only",
                              "short_episodes": "keep"}},
        # the denoiser predicts the clean chunk, with one noise draw: as much learnt per step
        # as epsilon with 4 draws on reaching, more turning on navigation, at 1.6x the steps/s
        # (docs/model.md, "Noise or sample prediction")
        "preset": "cpu-small", "model": {"noise_draws": 1, "diffusion_prediction": "sample"},
        "steps": plan.train_steps,
        "batch_size": plan.batch_size,
        "optim": {"lr": 3.0e-4, "warmup_steps": min(200, plan.train_steps // 5), "ema_decay": 0.999},
        "log_every": max(1, min(50, plan.train_steps // 10)), "val_every": plan.train_steps,
        "val_samples": 128, "ckpt_every": max(1, plan.train_steps // 3),
        "out_dir": str((out / "run").resolve()),
    }
    path = configs / "train.yaml"
    path.write_text(yaml.safe_dump(train, sort_keys=False))
    return path


def _loss_plot(run: Path, out: Path) -> str | None:
    """Training curves from the run's TensorBoard logs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(run / "tensorboard"))
    events.Reload()
    tags = [t for t in ("train/diffusion_loss", "train/distance_loss") if t in events.Tags()["scalars"]]
    if not tags:
        return None
    fig, axes = plt.subplots(1, len(tags), figsize=(4 * len(tags), 2.8), squeeze=False)
    for ax, tag in zip(axes[0], tags):
        values = events.Scalars(tag)
        ax.plot([v.step for v in values], [v.value for v in values])
        ax.set_title(tag, fontsize=8)
        ax.set_xlabel("step", fontsize=7)
        ax.set_yscale("log")
    fig.tight_layout()
    with atomic_path(out / "training.png") as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return "training.png"


def run_demo(out: Path, *, quick: bool = False) -> dict:
    """Run every stage; returns the summary also written to ``<out>/summary.json``."""
    plan = QUICK if quick else FULL
    out.mkdir(parents=True, exist_ok=True)
    timings = {}

    t0 = time.perf_counter()
    print(f"== 1/4 recording the mixture into {out / 'data'}")
    datasets = _record(plan, out / "data")
    timings["record_s"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    config_path = _configs(plan, out, datasets)
    config = TrainConfig.from_file(config_path)
    mixture = Mixture(MixtureConfig.from_file(config.mixture_path()), config.sampling_config())
    data_rows = mixture.summary()
    print(f"== 2/4 training {config.preset} for {config.steps} steps (batch {config.batch_size})")
    trained = train(config)
    timings["train_s"] = time.perf_counter() - t0
    checkpoint = trained["checkpoint"]

    t0 = time.perf_counter()
    print("== 3/4 closed-loop evaluation on held-out seeds and scenes")
    manipulation = (EvalTask("manipulation", "two_object_reach", "widowx"),)
    navigation = (EvalTask("navigation", "eval_hallway", "locobot"),)
    evals = out / "eval"
    results = []
    for spec in (AgentSpec("policy", checkpoint=checkpoint, dataset="sim_widowx_two_object_reach"),
                 AgentSpec("expert"), AgentSpec("random")):
        manip = evaluate(manipulation, spec, plan.eval_episodes, workers=plan.workers,
                         image_size=plan.image_size, out=evals,
                         videos=2 if spec.kind == "policy" else 0)
        nav_spec = AgentSpec(spec.kind, checkpoint=spec.checkpoint, dataset=(
            "sim_locobot_indoor" if spec.kind == "policy" else None))
        nav = evaluate(navigation, nav_spec, plan.nav_eval_episodes, workers=plan.workers,
                       image_size=plan.image_size, out=evals,
                       videos=2 if spec.kind == "policy" else 0)
        label = "cpu-small (this run)" if spec.kind == "policy" else spec.kind
        results.append({**manip, "agent": label, "tasks": {**manip["tasks"], **nav["tasks"]}})
    files = write_report(results, evals, title="xembody demo")
    timings["eval_s"] = time.perf_counter() - t0

    print("== 4/4 report")
    curves = _loss_plot(out / "run", out)
    summary = {"plan": asdict(plan), "checkpoint": checkpoint, "data": data_rows,
               "train_metrics": trained["metrics"], "timings_s": timings,
               "results": results, "eval_files": files}
    write_json_atomic(out / "results.json", summary)
    _write_report(out, summary, markdown_table(results), curves)
    print((out / "report.md").read_text())
    return summary


def _write_report(out: Path, s: dict, table: str, curves: str | None) -> None:
    t = s["timings_s"]
    lines = ["# xembody demo", "",
             f"Recording {t['record_s'] / 60:.1f} min, training {t['train_s'] / 60:.1f} min, "
             f"evaluation {t['eval_s'] / 60:.1f} min. Checkpoint: `{s['checkpoint']}`.", "",
             "## Data (recorded in the simulator, read back through the real formats)", "",
             f"Domain shares: manipulation {s['plan']['manipulation_share']:.2f}, navigation "
             f"(with driving) {1 - s['plan']['manipulation_share']:.2f} (the paper: 0.50 / 0.50).",
             "",
             "| dataset | domain | train / val episodes | steps | sampling weight |",
             "|---|---|---|---|---|"]
    for row in s["data"]:
        lines.append(f"| {row['dataset']} | {row['domain']} | {row['train_episodes']} / "
                     f"{row['val_episodes']} | {row['train_steps']} | {row['weight']:.2f} |")
    m = s["train_metrics"]
    lines += ["", "## Training", "",
              "| metric | value |", "|---|---|"]
    lines += [f"| {k} | {v:.4g} |" for k, v in m.items()]
    if curves:
        lines += ["", f"![training]({curves})"]
    lines += ["", "## Closed-loop evaluation (held-out seeds; the hallway is a held-out scene)", "",
              table, "", "![evaluation](eval/manipulation.png)", "",
              "![navigation](eval/navigation.png)", "",
              "Rollout videos: `eval/videos/`. Full numbers: `results.json`.", ""]
    with atomic_path(out / "report.md") as tmp:
        tmp.write_text("\n".join(lines))
