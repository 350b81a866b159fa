import numpy as np
import pytest

from tests.deploy.conftest import node_image, numbered_chunks
from xembody.config import ConfigError
from xembody.data.formats.topomap import TopologicalMap
from xembody.deploy.controller import WaypointController
from xembody.deploy.manipulation import ManipulationConfig, ManipulationRunner
from xembody.deploy.mobile_manipulation import (
    HandoverConfig,
    MobileManipulator,
    run_mobile_manipulation,
)
from xembody.deploy.navigator import NavigatorConfig, TopologicalNavigator
from xembody.deploy.robot import (
    ArmCommand,
    ArmLimits,
    BaseLimits,
    CameraInfo,
    RobotInfo,
    VelocityCommand,
)


def make_switcher(scripted, state):
    def distance(obs, goal):  # only the final node (4) matters here
        return np.where(goal[:, 0, 0, 0] == 4, state["d"], 10.0)

    def forward(i, obs, goal):  # waypoint 2 (3 steps) ends `motion` metres ahead
        chunk = np.zeros((len(obs), 8, 7))
        chunk[..., 2] = -state["motion"] / 3
        return chunk

    nav_policy = scripted(distance_fn=distance, chunk_fn=forward, spacing=1.0)
    topo = TopologicalMap(images=[node_image(i) for i in range(5)])
    # goal_patience out of the way: this test is about the switch's own thresholds
    navigator = TopologicalNavigator(nav_policy, topo,
                                     NavigatorConfig(dataset="nav", goal_patience=1000))
    arm_policy = scripted(num_frames=2, chunk=8, chunk_fn=numbered_chunks)
    runner = ManipulationRunner(arm_policy, ManipulationConfig(dataset="arm", n_execute=8))
    controller = WaypointController(BaseLimits(1.0, 1.0), dt=0.75)
    switcher = MobileManipulator(navigator, controller, runner, arm_goal=np.full((8, 8, 3), 99,
                                                                                 np.uint8))
    switcher.reset(start_node=4)
    return switcher, nav_policy, arm_policy


SCRIPT = (
    [(6.0, 0.3)] * 2              # far away, driving: base
    + [(2.0, 0.05), (2.0, 0.3)]   # near but still moving: no hand-over
    + [(2.0, 0.05), (20.0, 0.05)]  # one noisy far step resets the count
    + [(2.0, 0.05)] * 3           # third near-and-still step in a row: the arm takes over
    + [(20.0, 0.3)]               # one noisy step does not switch back
    + [(2.0, 0.3)] * 3
    + [(20.0, 0.3)] * 8           # far on 8 steps in a row: the base takes control back
    + [(6.0, 0.3)]
)


def test_handover_with_hysteresis(scripted):
    state = {}
    switcher, nav_policy, arm_policy = make_switcher(scripted, state)
    steps = []
    for t, (d, motion) in enumerate(SCRIPT):
        state.update(d=d, motion=motion)
        steps.append(switcher.step(np.zeros((8, 8, 3), np.uint8), np.full((8, 8, 3), t, np.uint8)))
    modes = "".join("a" if s.mode == "arm" else "b" for s in steps)
    assert modes == "b" * 8 + "a" * 12 + "bb"
    assert [t for t, s in enumerate(steps) if s.switched] == [8, 20]
    base = [s.command for s in steps if s.mode == "base" and not s.switched]
    assert all(isinstance(c, VelocityCommand) and c.linear > 0 for c in base)
    assert steps[20].command == VelocityCommand()  # the step the base takes over: stand still
    arm = [s.command for s in steps if s.mode == "arm"]
    assert all(isinstance(c, ArmCommand) for c in arm)
    assert [c.action[0] for c in arm] == [0, 1, 2, 3, 4, 5, 6, 7, 100, 101, 102, 103]
    first = arm_policy.calls[0]
    assert (first["goal"] == 99).all()  # the arm works towards the wrist goal image
    assert first["obs"][0, :, 0, 0, 0].tolist() == [8, 8]  # its history starts at the hand-over
    # the navigator localizes every step but samples waypoints only when the base was in
    # control at the start of the step (steps 0-8 and 21)
    assert sum(c["num_samples"] == 0 for c in nav_policy.calls) == len(SCRIPT)
    assert sum(c["num_samples"] == 8 for c in nav_policy.calls) == 10


class MobileRobot:
    def __init__(self):
        cams = {"nav": CameraInfo("nav", "forward", 8, 8), "wrist": CameraInfo("wrist", "wrist", 8, 8)}
        self.info = RobotInfo("aloha", cams, 4.0, base=BaseLimits(1.0, 1.0),
                              arm=ArmLimits(max_translation=2.5, max_rotation=0.1))
        self.commands = []

    def reset(self):
        pass

    def observe(self):
        return {"nav": np.zeros((8, 8, 3), np.uint8), "wrist": np.zeros((8, 8, 3), np.uint8)}

    def apply(self, command):
        self.commands.append(command)


def test_run_loop_applies_clipped_commands(scripted):
    state = {"d": 1.0, "motion": 0.0}
    switcher, _, _ = make_switcher(scripted, state)
    robot = MobileRobot()
    trace = run_mobile_manipulation(robot, switcher, steps=6)
    assert [s.mode for s in trace] == ["base"] * 2 + ["arm"] * 4
    assert robot.commands[0] == VelocityCommand()  # zero waypoint -> stop
    # the runner's actions 0, 1, 2, 3 (m), clipped to the arm's 2.5 m limit
    np.testing.assert_allclose([c.action[0] for c in robot.commands[2:]], [0, 1, 2, 2.5])


def test_handover_config_validation():
    with pytest.raises(ConfigError, match="release_distance"):
        HandoverConfig(handover_distance=3.0, release_distance=2.0)
    with pytest.raises(ConfigError, match="patience"):
        HandoverConfig(handover_patience=0)
