"""Without MuJoCo installed (the "sim" extra), training and the other commands still run and
``xembody sim`` says what is missing."""

import subprocess
import sys

# sys.modules["mujoco"] = None makes every `import mujoco` fail as if it were not installed
RUN = "import sys; sys.modules['mujoco'] = None; from xembody.cli.main import main; " \
      "sys.exit(main(sys.argv[1:]))"


def xembody(*args):
    return subprocess.run([sys.executable, "-c", RUN, *args], capture_output=True, text=True,
                          timeout=120)


def test_sim_names_the_missing_package_and_other_commands_work(tmp_path):
    done = xembody("sim", "record", "--embodiment", "widowx", "--task", "pick", "--episodes", "2")
    assert done.returncode == 1
    assert "xembody sim needs the Python package 'mujoco'" in done.stderr
    assert "pip install 'xembody[sim]'" in done.stderr
    listing = xembody("--help")
    assert listing.returncode == 0 and "unavailable: needs mujoco" in listing.stdout
    # commands that reach the simulator inside their work say the same, without a traceback
    expert = xembody("eval", "--agent", "expert", "--suite", "manipulation", "--episodes", "1",
                     "--out", str(tmp_path / "eval"))
    assert expert.returncode == 1, expert.stderr
    assert "needs the Python package 'mujoco'" in expert.stderr
    assert "Traceback" not in expert.stderr
    model = xembody("model", "summary", "--preset", "cpu-tiny", "--json")
    assert model.returncode == 0, model.stderr
    assert '"total_params"' in model.stdout
