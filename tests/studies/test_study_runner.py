"""The study runner end to end on configs/studies/smoke.yaml (two cpu-tiny arms, 20 steps, two
reach episodes each), then what a second run does: skip finished arms, evaluate again only
an arm whose done.json is gone, continue a part-trained arm from its checkpoint, refuse a
changed arm (and retrain it, keeping the old one, when asked), refuse another format's folder.

The smoke study costs about 15 s of CPU (imports, two recordings, 2 x 20 steps, 2 x 2 episodes);
the two tests that train again are marked slow."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import yaml

from xembody.cli.main import main
from xembody.config import ConfigError
from xembody.studies.config import load_study
from xembody.studies.runner import run_study

SMOKE = Path(__file__).resolve().parents[2] / "configs" / "studies" / "smoke.yaml"
ARMS = ("reach_only", "reach_locobot")


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """(run folder, recordings cache, stdout) of the smoke study run once."""
    import contextlib
    import io

    root = tmp_path_factory.mktemp("study")
    out, data = root / "smoke", root / "data"
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        run_study(load_study(SMOKE), out, data_dir=data)
    return out, data, stdout.getvalue()


def copy_of(finished, tmp_path) -> Path:
    out = tmp_path / "smoke"
    shutil.copytree(finished[0], out, symlinks=True)
    return out


def state(out: Path) -> dict:
    """Every file of the arms (but the log) with its modification time."""
    return {str(p.relative_to(out)): p.stat().st_mtime_ns for p in (out / "arms").rglob("*")
            if p.is_file()}


def log_lines(out: Path, since: int = 0) -> list[str]:
    return (out / "study.log").read_text().splitlines()[since:]


def test_the_smoke_study_writes_results_per_arm(finished):
    out, data, stdout = finished
    results = json.loads((out / "results.json").read_text())
    assert results["study"] == "smoke" and results["budget"] == 1.0 and results["pending"] == []
    assert results["eval"]["seeds"] == [100000, 100001]
    assert [a["arm"] for a in results["arms"]] == ["Reach-only", "Reach + LoCoBot"]
    for arm in results["arms"]:
        cell = arm["tasks"]["widowx/two_object_reach"]
        assert cell["episodes"] == 2 and len(cell["ci95"]) == 2
        assert 0 <= cell["ci95"][0] <= cell["success_rate"] <= cell["ci95"][1] <= 1
        assert arm["steps"] == 20 and arm["train_minutes"] > 0
        assert [r["dataset"] for r in arm["embedding"]] == ["sim_widowx_two_object_reach"]
        assert (out / cell["videos"][0]).exists()
    table = (out / "results.md").read_text()
    rows = [line for line in table.splitlines() if line.startswith("| Reach")]
    assert [r.split(" | ")[0] for r in rows[:2]] == ["| Reach-only", "| Reach + LoCoBot"]
    assert "| arm | widowx/two_object_reach | mean |" in table
    assert (out / "manipulation.png").stat().st_size > 0
    assert len(list(data.glob("*/recording.json"))) == 2  # recorded once for both arms
    for k, name in enumerate(("Reach-only", "Reach + LoCoBot"), 1):
        assert f"arm {k}/2 '{name}': done: widowx/two_object_reach" in stdout
    assert any("training 20 steps" in line for line in log_lines(out))


def test_a_second_run_trains_no_arm(finished, tmp_path, capsys):
    out = copy_of(finished, tmp_path)
    before, n = state(out), len(log_lines(out))
    assert main(["study", "run", str(SMOKE), "--out", str(out), "--data", str(finished[1])]) == 0
    assert state(out) == before  # nothing of either arm rewritten
    new = log_lines(out, n)
    assert sum("skipped" in line for line in new) == 2
    assert not any("training" in line or "recording" in line for line in new)
    assert "arm 2/2 'Reach + LoCoBot': done" in capsys.readouterr().out


def test_an_arm_another_study_trained_is_linked_in_not_trained_again(finished, tmp_path):
    smoke, data, _ = finished
    config = yaml.safe_load(SMOKE.read_text())
    # the same recordings and training as smoke's Reach-only, under another name and evaluation
    config["arms"] = [{**config["arms"][0], "name": "Alone", "note": "reach, nothing else"}]
    config["eval"]["episodes"] = 1
    (tmp_path / "other.yaml").write_text(yaml.safe_dump(config))
    before = state(smoke)
    recordings = sorted(data.glob("*/recording.json"))
    out = smoke.parent / "other"  # beside smoke, as runs/studies/NAME are
    run_study(load_study(tmp_path / "other.yaml"), out, data_dir=data)
    lines = log_lines(out)
    assert any("'Alone': trained to step 20 under the same fingerprint in study "
               "smoke/reach_only: its run linked in, not trained again" in x for x in lines)
    assert not any("training 20 steps" in x for x in lines)
    assert sorted(data.glob("*/recording.json")) == recordings  # nothing recorded
    theirs = (smoke / "arms/reach_only/run/checkpoints/last/ema.safetensors").resolve()
    ours = (out / "arms/alone/run/checkpoints/last/ema.safetensors").resolve()
    assert ours != theirs and ours.read_bytes() == theirs.read_bytes()
    session = json.loads((out / "arms/alone/arm.json").read_text())["sessions"][-1]
    source = json.loads((smoke / "arms/reach_only/arm.json").read_text())["sessions"][-1]
    assert session["reused_from"] == "smoke/reach_only"
    assert session["seconds"] == source["seconds"] and session["metrics"] == source["metrics"]
    results = json.loads((out / "results.json").read_text())
    cell = results["arms"][0]["tasks"]["widowx/two_object_reach"]
    assert cell["episodes"] == 1  # evaluated here, by this study's evaluation
    assert results["arms"][0]["trained_in"] == "smoke/reach_only"
    assert "(study smoke/reach_only)" in (out / "results.md").read_text()
    assert state(smoke) == before  # the other study's arm untouched
    # a second run of this study finds its arm done
    run_study(load_study(tmp_path / "other.yaml"), out, data_dir=data)
    assert "'Alone': done" in log_lines(out)[-2]
    shutil.rmtree(out)  # the module's other tests see smoke alone beside it


def test_an_arm_killed_before_its_done_file_alone_runs_again(finished, tmp_path):
    out = copy_of(finished, tmp_path)
    (out / "arms/reach_locobot/done.json").unlink()
    before = state(out)
    run_study(load_study(SMOKE), out, data_dir=finished[1], echo=False)
    after = state(out)
    assert {k: v for k, v in after.items() if k.startswith("arms/reach_only")} == {
        k: v for k, v in before.items() if k.startswith("arms/reach_only")}
    checkpoints = [k for k in before if k.startswith("arms/reach_locobot/run/checkpoints/")]
    assert checkpoints and all(after[k] == before[k] for k in checkpoints)  # not trained again
    assert (out / "arms/reach_locobot/done.json").exists()
    new = "\n".join(log_lines(out, -8))
    assert "'Reach + LoCoBot': evaluating" in new and "training" not in new


@pytest.mark.slow  # trains 20 more steps and evaluates (about 10 s, more on a busy machine)
def test_a_part_trained_arm_continues_from_its_checkpoint(finished, tmp_path):
    from xembody.train.config import TrainConfig
    from xembody.train.loop import train

    out = copy_of(finished, tmp_path)
    arm = out / "arms/reach_only"
    shutil.rmtree(arm / "run")
    (arm / "done.json").unlink()
    config = TrainConfig.from_file(arm / "configs/train.yaml", [f"out_dir={arm / 'run'}"])
    train(config, progress=False, stop_after=10)  # killed at step 10
    run_study(load_study(SMOKE), out, data_dir=finished[1], threads=2, echo=False)
    assert yaml.safe_load((arm / "configs/train.yaml").read_text())["threads"] == 2  # --threads
    assert any("'Reach-only': training 20 steps from step 10 (resumed)" in line
               for line in log_lines(out, -8))
    done = json.loads((arm / "done.json").read_text())
    assert done["steps"] == 20 and done["checkpoint"].endswith("step_0000020")
    sessions = json.loads((arm / "arm.json").read_text())["sessions"]
    assert [(s["from_step"], s["to_step"]) for s in sessions][-1] == (10, 20)


def changed_smoke(tmp_path: Path, arm: int, override: dict) -> Path:
    data = yaml.safe_load(SMOKE.read_text())
    data["arms"][arm]["train"] = override
    path = tmp_path / "cfg" / "smoke.yaml"
    path.parent.mkdir()
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_a_changed_arm_is_refused_and_nothing_is_touched(finished, tmp_path):
    out = copy_of(finished, tmp_path)
    before = state(out)
    config = changed_smoke(tmp_path, 1, {"optim": {"lr": 2.0e-3}})
    with pytest.raises(ConfigError) as err:
        run_study(load_study(config), out, data_dir=finished[1], echo=False)
    message = str(err.value)
    assert "arm 'Reach + LoCoBot' (finished): train.optim.lr: 0.001 -> 0.002" in message
    assert "Reach-only" not in message and "--retrain-changed" in message
    assert state(out) == before


@pytest.mark.slow  # trains the changed arm again (about 10 s, more on a busy machine)
def test_retrain_changed_keeps_the_old_arm(finished, tmp_path):
    out = copy_of(finished, tmp_path)
    old = json.loads((out / "arms/reach_locobot/done.json").read_text())
    first = state(out)
    config = changed_smoke(tmp_path, 1, {"optim": {"lr": 2.0e-3}})
    run_study(load_study(config), out, data_dir=finished[1], retrain_changed=True, echo=False)
    retired = list((out / "retired").glob("reach_locobot-*"))
    assert len(retired) == 1
    assert json.loads((retired[0] / "done.json").read_text()) == old  # kept, not deleted
    new = json.loads((out / "arms/reach_locobot/done.json").read_text())
    assert new["fingerprint"] != old["fingerprint"]
    assert {k: v for k, v in state(out).items() if k.startswith("arms/reach_only")} == {
        k: v for k, v in first.items() if k.startswith("arms/reach_only")}


def test_a_run_folder_of_another_format_or_study_is_refused(finished, tmp_path):
    out = copy_of(finished, tmp_path)
    meta = json.loads((out / "study.json").read_text())
    (out / "study.json").write_text(json.dumps({**meta, "study_format": 0, "xembody": "0.0.1"}))
    before = state(out)
    with pytest.raises(ConfigError, match=r"smoke: a run folder of study format 0 \(xembody "
                                           r"0\.0\.1\); this xembody writes format 1"):
        run_study(load_study(SMOKE), out, data_dir=finished[1], echo=False)
    assert state(out) == before
    (out / "study.json").write_text(json.dumps({**meta, "study": "nav_helps_manip"}))
    with pytest.raises(ConfigError, match=r"the run folder of study 'nav_helps_manip', not 'smoke'"):
        run_study(load_study(SMOKE), out, data_dir=finished[1], echo=False)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError, match=r"other: not a study run folder \(no study.json\)"):
        run_study(load_study(SMOKE), tmp_path / "other", data_dir=finished[1], echo=False)


def test_sigterm_stops_a_study_as_ctrl_c_does():
    import os
    import signal

    from xembody.studies.runner import Terminated, _terminate_as_interrupt

    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(Terminated), _terminate_as_interrupt():
        os.kill(os.getpid(), signal.SIGTERM)
        for _ in range(1000):  # the handler runs between two bytecodes
            pass
    assert signal.getsignal(signal.SIGTERM) is before


@pytest.mark.slow  # starts a second xembody process (imports torch: seconds)
def test_detach_runs_the_study_in_the_background(finished, tmp_path, capsys):
    import time

    out = copy_of(finished, tmp_path)
    n = len(log_lines(out))
    assert main(["study", "run", str(SMOKE), "--out", str(out), "--data", str(finished[1]),
                 "--detach"]) == 0
    assert "runs in the background (pid " in capsys.readouterr().out
    for _ in range(240):
        if any("2 arms done" in line for line in log_lines(out, n)):
            break
        time.sleep(0.5)
    assert sum("skipped" in line for line in log_lines(out, n)) == 2
    assert "study smoke (budget 1" in (out / "study.out").read_text()
