import os
from pathlib import Path

import pytest

FIXTURES = Path(__file__).parent / "fixtures"


@pytest.fixture(autouse=True, scope="session")
def _isolated_cache(tmp_path_factory):
    """Index/stats caches go to a temp folder, never into tests/fixtures; session-wide, so
    that module- and session-scoped fixtures (a shared training run) are covered too."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("XEMBODY_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "xembody-cache"))
        os.environ.setdefault("MUJOCO_GL", "egl")
        yield


@pytest.fixture
def fixtures() -> Path:
    return FIXTURES


@pytest.fixture(scope="session")
def trained(tmp_path_factory):
    """(``checkpoints/last`` of a 3-step cpu-tiny run on the fixtures, its TrainConfig):
    a checkpoint exactly as training writes it, shared by the tests that only read it."""
    from xembody.train.config import TrainConfig
    from xembody.train.loop import train

    out = tmp_path_factory.mktemp("run")
    config = TrainConfig.from_file(Path(__file__).resolve().parents[1] / "configs/train/fixtures_tiny.yaml",
                                   [f"out_dir={out}", "steps=3", "val_every=0", "ckpt_every=0"])
    train(config, progress=False)
    return out / "checkpoints" / "last", config
