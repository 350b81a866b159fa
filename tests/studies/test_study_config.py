"""Study configs: every file under configs/studies loads; bad input is refused at load time with
a message naming the field (and the arm, the dataset, the known studies)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from xembody.cli.main import main
from xembody.config import ConfigError
from xembody.studies.config import load_study, study_names
from xembody.studies.run_folder import fingerprint

STUDIES = Path(__file__).resolve().parents[2] / "configs" / "studies"
PAPER = ["action_head", "embedding", "goal_conditioning", "manip_helps_nav", "model_scale",
         "nav_data_type", "nav_helps_manip", "third_person", "zero_shot"]


def smoke_data() -> dict:
    return yaml.safe_load((STUDIES / "smoke.yaml").read_text())


def write(tmp_path: Path, data: dict, name: str = "smoke") -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def refused(tmp_path, data, match):
    with pytest.raises(ConfigError, match=match):
        load_study(write(tmp_path, data))


def test_every_study_of_the_paper_has_a_config():
    assert set(PAPER) | {"smoke"} == set(study_names(STUDIES))


@pytest.mark.parametrize("name", PAPER + ["smoke"])
def test_every_study_config_loads_at_full_and_smoke_budget(name):
    study = load_study(name, STUDIES)
    assert study.name == name and study.title and study.reproduces
    small = study.at_budget(0.01)
    for arm in small.arms:
        config = small.arm_train(arm)
        assert 10 <= config.steps <= study.arm_train(arm).steps
        assert config.val_every == config.steps  # validation at the end
    assert small.eval.episodes == min(2, study.eval.episodes) or small.eval.episodes >= 2
    assert all(r.episodes >= min(4, big.episodes) for r, big in zip(small.datasets, study.datasets))


def test_the_studies_set_what_their_question_varies():
    gc = load_study("goal_conditioning", STUDIES)
    assert [gc.arm_train(a).model_config().goal_conditioned for a in gc.arms] == [True, False]
    assert [t.key for t in gc.eval.task_list()] == ["widowx/novel_cluttered_grasp"]
    head = load_study("action_head", STUDIES)
    assert [head.arm_train(a).model_config().head for a in head.arms] == ["diffusion", "discrete"]
    views = load_study("third_person", STUDIES)
    assert [views.arm_train(a).data.sampling.views for a in views.arms] == ["wrist_only", "all"]
    scale = load_study("model_scale", STUDIES)
    assert [scale.arm_train(a).preset for a in scale.arms] == [
        "paper-27m", "paper-56m", "paper-66m", "paper-112m", "paper-176m", "paper-186m"]
    nav = load_study("manip_helps_nav", STUDIES)
    assert len(nav.eval.task_list()) == 8 and [a.name for a in nav.arms] == [
        "GNM-only", "GNM + Manip", "GNM + Driving + Manip"]
    zero = load_study("zero_shot", STUDIES)
    assert {t.embodiment for t in zero.eval.task_list()} == {"mobile_aloha", "tello"}


def test_an_unknown_study_names_the_known_ones(capsys):
    with pytest.raises(ConfigError, match=r"unknown study 'nope'; the studies in .*'smoke'"):
        load_study("nope", STUDIES)
    assert main(["study", "nope", "--configs", str(STUDIES)]) == 1
    err = capsys.readouterr().err
    assert "error: unknown study 'nope'" in err and "nav_helps_manip" in err


def test_an_arm_naming_an_unrecorded_dataset_names_the_arm_and_the_dataset(tmp_path):
    data = smoke_data()
    data["arms"][1]["datasets"]["sim_jackal_sidewalk"] = 1.0
    refused(tmp_path, data, r"arms\[1\] 'Reach \+ LoCoBot'\.datasets: 'sim_jackal_sidewalk' is "
                            r"not a recording of this study; recordings: "
                            r"\['sim_locobot_indoor', 'sim_widowx_two_object_reach'\]")


@pytest.mark.parametrize("change, match", [
    (lambda d: d["train"]["model"].update(hed="discrete"),
     r"smoke.yaml: train\.model\.hed: not a ModelConfig field"),
    (lambda d: d["arms"][1].update(train={"optim": {"lr": "fast"}}),
     r"arms\[1\] 'Reach \+ LoCoBot'\.train\.optim\.lr: expected a number, got 'fast'"),
    (lambda d: d["train"].pop("steps"), r"train\.steps: required"),
    (lambda d: d["train"].update(out_dir="x"), r"train\.out_dir: set by the runner"),
    (lambda d: d["datasets"][0].update(excursion_rate=0.2),
     r"datasets\[0\]\.excursion_rate: an option of the GNM robots only, not of widowx"),
    (lambda d: d["datasets"][1].update(task="eval_hallway"),
     r"datasets\[1\]\.task: 'locobot' records in the training scenes \['indoor'"),
    (lambda d: d["datasets"].append({"embodiment": "tello", "task": "indoor", "episodes": 2}),
     r"datasets\[2\]\.embodiment: 'tello' is a zero-shot embodiment"),
    (lambda d: d["eval"].update(tasks=["widowx/stacking"]),
     r"eval\.tasks: 'widowx/stacking' is not a task of the manipulation suite"),
    (lambda d: d["eval"].update(agent={"camera": 3}), r"eval\.agent\.camera: expected a string"),
    (lambda d: d["eval"].update(agent={"checkpoint": "x"}), r"eval\.agent\.checkpoint: set by the runner"),
    (lambda d: d.update(budget=0.5), r"budget: unknown field of StudyConfig"),
    (lambda d: d["arms"][1].update(balance={"manipulation": 1.0}),
     r"arms\[1\] 'Reach \+ LoCoBot'\.balance: no share for its navigation recordings"),
    (lambda d: d["arms"].append({"name": "reach only", "datasets": {"sim_widowx_two_object_reach": 1}}),
     r"arms: two arms share the folder name of 'Reach-only'"),
    (lambda d: d["embedding"].update(split="train"),
     r"embedding\.split: 'train' probes episodes that arm 'Reach-only' trains on"),
])
def test_a_bad_field_is_named(tmp_path, change, match):
    data = smoke_data()
    change(data)
    refused(tmp_path, data, match)


def test_evaluation_seeds_and_held_out_objects_never_make_training_data(tmp_path):
    data = smoke_data()
    data["datasets"][0]["seed_start"] = 99_990
    refused(tmp_path, data, r"datasets: 'sim_widowx_two_object_reach' may record seeds "
                            r"99990-100109 .* meet the evaluation's seeds 100000-100001")
    data = smoke_data()
    data["datasets"].append({"embodiment": "widowx", "task": "novel_cluttered_grasp", "episodes": 4})
    data["arms"][0]["datasets"]["sim_widowx_novel_cluttered_grasp"] = 1.0
    data["eval"]["tasks"] = ["widowx/novel_cluttered_grasp"]
    refused(tmp_path, data, r"arms\[0\] 'Reach-only'\.datasets: 'sim_widowx_novel_cluttered_grasp' "
                            r"records the held-out objects")


def test_navigation_tasks_need_navigation_data_and_goals(tmp_path):
    data = smoke_data()
    data["eval"] = {"suite": "navigation", "tasks": ["locobot/eval_hallway"]}
    refused(tmp_path, data, r"arms\[0\] 'Reach-only'\.datasets: no navigation recording, and the "
                            r"evaluation's locobot/eval_hallway navigates by a map")
    del data["arms"][0]
    data["arms"][0]["train"] = {"model": {"goal_conditioned": False}}
    refused(tmp_path, data, r"train\.model\.goal_conditioned: false, and the evaluation's "
                            r"locobot/eval_hallway navigates towards goal images")


def test_budget_scales_steps_and_episodes_with_minimums():
    study = load_study("nav_helps_manip", STUDIES)
    half, tiny = study.at_budget(0.5), study.at_budget(0.0001)
    arm = study.arms[0]
    assert (study.arm_train(arm).steps, half.arm_train(arm).steps, tiny.arm_train(arm).steps) == (
        4000, 2000, 10)
    assert half.arm_train(arm).optim.warmup_steps == 100
    assert [r.episodes for r in tiny.datasets] == [4] * len(study.datasets)
    assert (half.eval.episodes, tiny.eval.episodes) == (25, 2)
    assert tiny.arm_train(arm).val_samples == 16
    with pytest.raises(ConfigError, match=r"--budget: must be > 0"):
        study.at_budget(0)


def test_the_fingerprint_follows_what_determines_an_arm():
    study = load_study("smoke", STUDIES)
    arm = study.arms[1]
    base = fingerprint(study.arm_material(arm))
    assert fingerprint(load_study("smoke", STUDIES).arm_material(arm)) == base  # stable
    assert fingerprint(study.at_budget(0.5).arm_material(arm)) != base  # the budget
    more = load_study("smoke", STUDIES)
    more.datasets[1].episodes += 1  # a recording the arm trains on
    assert fingerprint(more.arm_material(more.arms[1])) != base
    assert fingerprint(more.arm_material(more.arms[0])) == fingerprint(
        study.arm_material(study.arms[0]))  # ... and one it does not
    other = load_study("smoke", STUDIES)
    other.workers, other.eval.videos = 2, 0  # change no number
    assert fingerprint(other.eval_material(arm)) == fingerprint(study.eval_material(arm))
    other.eval.episodes += 1
    assert fingerprint(other.eval_material(arm)) != fingerprint(study.eval_material(arm))
    assert fingerprint(other.arm_material(arm)) == base  # evaluation is not training


def test_study_list_and_help(capsys):
    assert main(["study", "list", "--configs", str(STUDIES)]) == 0
    out = capsys.readouterr().out
    for name in PAPER:
        assert f"  {name}: " in out
    assert "Does navigation help manipulation?" in out and "cannot run yet:" in out
    with pytest.raises(SystemExit):
        main(["study", "--help"])
    text = capsys.readouterr().out
    assert "runs/studies/NAME/" in text and "--retrain-changed" in text and "--budget" in text


def test_how_a_run_executes_is_not_in_the_fingerprint(tmp_path):
    data = smoke_data()
    base = load_study(write(tmp_path, data))
    data["train"].update(threads=2, log_every=1, ckpt_every=5, keep_checkpoints=9,
                         keep_freed_memory=False)
    data["train"]["data"]["num_workers"] = 1
    faster = load_study(write(tmp_path, data))
    assert [fingerprint(faster.arm_material(a)) for a in faster.arms] == [
        fingerprint(base.arm_material(a)) for a in base.arms]
    data["train"]["data"]["sampling"]["goal_max"] = 9  # what it learns from
    assert fingerprint(load_study(write(tmp_path, data)).arm_material(base.arms[0])) != (
        fingerprint(base.arm_material(base.arms[0])))
