"""Physically impossible input is refused with the episode and step, never folded into the
statistics: one 3e38 action, a gripper value of 7 on a 0..1 gripper, a GPS-like jump of
1,000 km."""

import pickle
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from xembody.data.episode import DataError
from xembody.data.formats.gnm import load_traj_data
from xembody.data.index import DatasetIndex
from xembody.data.registry import get_spec

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
ARM_SPEC = Path(__file__).resolve().parents[2] / "configs/datasets/lerobot_sim_arm.yaml"


def _edit_action(root: Path, row: int, dim: int, value: float) -> None:
    data = root / "data/chunk-000/file-000.parquet"
    table = pq.read_table(data)
    action = np.stack(table.column("action").to_numpy(zero_copy_only=False)).astype(np.float32)
    action[row, dim] = value
    column = pa.array(list(action), type=table.schema.field("action").type)
    pq.write_table(table.set_column(table.schema.get_field_index("action"), "action", column),
                   data)


@pytest.fixture
def arm(tmp_path):
    root = tmp_path / "sim_arm_images"
    shutil.copytree(FIXTURES / "lerobot/sim_arm_images", root)
    return root


def test_one_huge_action_is_refused_with_its_episode_and_step(arm):
    spec = get_spec(ARM_SPEC)
    before = DatasetIndex(spec, FIXTURES / "lerobot/sim_arm_images", use_cache=False).stats
    _edit_action(arm, 15, 1, 3e38)  # episode 1 starts at row 12
    with pytest.raises(DataError, match=r"episode_000001: unified action dim 1 is 3e\+38 at "
                                        r"step 3, over 10000 x"):
        DatasetIndex(spec, arm, use_cache=False)
    index = DatasetIndex(spec, arm, use_cache=False, skip_bad=True)
    assert len(index.skipped) == 1 and "episode_000001" in index.skipped[0]
    # the scale comes from the real motions, not from the outlier
    assert index.stats.scale[1] < 10 * before.scale[1]


def test_a_gripper_value_outside_the_declared_range_is_refused(arm):
    _edit_action(arm, 14, 6, 7.0)
    with pytest.raises(DataError, match=r"gripper value 7 at step 2 is outside the spec's range "
                                        r"1 \(open\) .. 0 \(closed\)"):
        DatasetIndex(get_spec(ARM_SPEC), arm, use_cache=False)


def test_a_position_jump_no_robot_makes_is_refused(tmp_path):
    root = tmp_path / "gnm"
    shutil.copytree(FIXTURES / "gnm", root)
    traj = sorted(p for p in (root / "go_stanford").iterdir() if p.is_dir())[0]
    position, yaw, _, _ = load_traj_data(traj)
    moved = position.copy()
    moved[4:, 0] += 1.0e6  # 9 degrees of latitude, as one bad GPS fix would put it
    with open(traj / "traj_data.pkl", "wb") as handle:
        pickle.dump({"position": moved, "yaw": yaw}, handle)
    with pytest.raises(DataError, match=r"the position jumps 1e\+06 m between steps 3 and 4"):
        DatasetIndex(get_spec("go_stanford"), root / "go_stanford", use_cache=False)
