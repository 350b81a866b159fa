"""Robot adapters: the deploy runtime drives the simulator exactly as it drives a robot."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from xembody.data.formats.topomap import TopologicalMap
from xembody.deploy.controller import WaypointController, waypoint_dt
from xembody.deploy.manipulation import ManipulationConfig, ManipulationRunner, run_manipulation
from xembody.deploy.mobile_manipulation import MobileManipulator, run_mobile_manipulation
from xembody.deploy.navigator import NavigatorConfig, TopologicalNavigator, run_navigation
from xembody.deploy.robot import ArmCommand, Robot, VelocityCommand, observe
from xembody.eval.mobile import map_env
from xembody.eval.oracles import ArmOraclePolicy, OraclePolicy
from xembody.eval.sim_robots import SimMobileManipulator, SimNavRobot, base_limits, make_robot
from xembody.policy_output import PolicyOutput
from xembody.sim.navigation.record import record_map


def _navigate(robot, topomap, max_steps):
    oracle = OraclePolicy(robot.pose, topomap)
    navigator = TopologicalNavigator(oracle, topomap, NavigatorConfig(dataset="oracle"))
    controller = WaypointController(base_limits(robot.env.robot), dt=waypoint_dt(2, 4.0),
                                    lateral_fraction=0.0)
    return run_navigation(robot, navigator, controller, max_steps=max_steps)


@pytest.mark.parametrize("embodiment,scene", [("locobot", "eval_hallway"),
                                              ("tello", "eval_kitchen"),
                                              ("go1", "eval_hallway")])
def test_run_navigation_with_an_oracle_policy_reaches_the_goal(tmp_path, embodiment, scene):
    summary = record_map(embodiment, scene, 2, tmp_path / "map", image_size=(32, 32))
    topomap = TopologicalMap.load(tmp_path / "map")
    env = map_env(tmp_path / "map")  # start perturbed by 0.15 m / 0.1 rad per episode
    robot = SimNavRobot(env, seed=50)
    assert isinstance(robot, Robot)
    for _ in range(2):
        robot.reset()
        steps = _navigate(robot, topomap, env.max_steps)
        assert steps[-1].reached  # the navigator's own verdict
        result = robot.result()
        assert result["success"] and result["collisions"] == 0
        assert result["distance_to_goal"] < env.robot.goal_radius
        nodes = [s.node for s in steps]
        assert nodes[-1] >= len(topomap) - 5 and np.all(np.diff(nodes) >= 0)
        assert len(steps) < 1.3 * summary["nodes"] + 20


def test_nav_adapter_maps_commands_and_checks_its_cameras():
    robot = make_robot("jackal", "eval_kitchen", image_size=(24, 32), layout_seed=0)
    assert robot.info.camera("forward").key == "image"
    assert robot.info.base.max_lateral == 0.0 and robot.info.arm is None
    with pytest.raises(RuntimeError, match="before reset"):
        robot.observe()
    robot.reset()
    (image,) = observe(robot, "image")  # checked against the declared [24, 32, 3]
    assert image.shape == (24, 32, 3)
    x0, y0, yaw0 = robot.pose()
    for _ in range(4):
        robot.apply(VelocityCommand(linear=0.5))
    x1, y1, _ = robot.pose()
    assert np.hypot(x1 - x0, y1 - y0) == pytest.approx(0.5 * 1.0, rel=0.25)
    with pytest.raises(TypeError, match="cannot execute a ArmCommand"):
        robot.apply(ArmCommand())
    car = make_robot("car", "road", render=False)
    car.reset()
    car.apply(VelocityCommand(linear=2.0, angular=0.3))  # becomes speed + steering
    assert car.env.velocity()[2] > 0.0


@pytest.mark.parametrize("arm", ["widowx", "jaco", "franka"])
def test_arm_adapter_executes_unified_actions_whatever_the_raw_convention(arm):
    robot = make_robot(arm, "two_object_reach", image_size=(32, 32), goal_images=False)
    assert robot.info.camera("wrist").key == "wrist_image"
    robot.reset()
    start, _ = robot.env.tcp_pose()
    for _ in range(3):
        robot.apply(ArmCommand(np.array([0.01, -0.01, 0.0, 0, 0, 0, -1.0])))
    end, _ = robot.env.tcp_pose()
    assert end[0] - start[0] == pytest.approx(0.03, abs=0.008)  # unified +x: forward
    assert end[1] - start[1] == pytest.approx(-0.03, abs=0.008)  # unified -y: right
    robot.apply(VelocityCommand())  # a stop holds the arm
    with pytest.raises(TypeError, match="cannot execute a VelocityCommand"):
        robot.apply(VelocityCommand(linear=0.1))


def test_run_manipulation_drives_an_arm_adapter():
    class Constant:
        config = SimpleNamespace(num_frames=2, chunk=4)

        def predict(self, obs, goal=None, *, dataset, num_samples=1, seed=None, goal_mask=None):
            assert obs.shape == (1, 2, 32, 32, 3)
            raw = np.zeros((1, 1, 4, 7), np.float32)
            raw[..., 1] = 0.01  # left
            raw[..., 6] = -1.0
            return PolicyOutput(raw, raw, np.zeros(1), np.zeros((1, 1)))

    robot = make_robot("widowx", "cluttered_grasp", image_size=(32, 32), goal_images=False)
    robot.reset()
    start, _ = robot.env.tcp_pose()
    runner = ManipulationRunner(Constant(), ManipulationConfig(dataset="sim_widowx"))
    executed = run_manipulation(robot, runner, steps=6)
    assert executed.shape == (6, 7)
    assert robot.env.tcp_pose()[0][1] - start[1] == pytest.approx(0.06, abs=0.01)


def test_mobile_manipulator_adapter_moves_base_and_arm_separately():
    robot = make_robot("mobile_aloha", "egg_kitchen", image_size=(32, 32), layout_seed=1)
    assert isinstance(robot, SimMobileManipulator)
    assert {c.role for c in robot.info.cameras.values()} == {"forward", "wrist"}
    robot.reset()
    env = robot.env
    tcp0 = env.tcp_pose()[0]
    pose0 = robot.pose()
    for _ in range(4):
        robot.apply(VelocityCommand(linear=0.3, angular=0.2))
    assert np.hypot(*(robot.pose()[:2] - pose0[:2])) > 0.2
    # the arm rode along (the weld lets the gripper lag a centimetre or so while the base turns)
    assert np.linalg.norm(env.tcp_pose()[0] - tcp0) < 0.025
    for _ in range(2):  # the base takes a moment to stop (0.2 s servo, 1.5 m/s^2)
        robot.apply(VelocityCommand())
    pose1, tcp1 = robot.pose(), env.tcp_pose()[0]
    for _ in range(3):
        robot.apply(ArmCommand(np.array([0.02, 0.0, 0.0, 0, 0, 0, -1.0])))
    assert np.hypot(*(robot.pose()[:2] - pose1[:2])) < 0.01  # the base held still
    move = env.tcp_pose()[0] - tcp1
    assert move[0] == pytest.approx(0.06, abs=0.012) and abs(move[1]) < 0.01  # arm frame +x


def test_egg_nav_pick_place_through_the_deploy_runtime(tmp_path):
    """The map, the navigator (oracle distances), the base-to-arm handover and the
    manipulation runner (oracle arm) together solve the task on the adapter."""
    summary = record_map("mobile_aloha", "egg_kitchen", 3, tmp_path / "map", image_size=(32, 32))
    assert summary["success"]
    topomap = TopologicalMap.load(tmp_path / "map")
    robot = SimMobileManipulator(map_env(tmp_path / "map", start_noise=(0.05, 0.05)), seed=9)
    robot.reset()
    env = robot.env
    navigator = TopologicalNavigator(OraclePolicy(robot.pose, topomap), topomap,
                                     NavigatorConfig(dataset="oracle"))
    controller = WaypointController(base_limits(env.robot), dt=waypoint_dt(2, 4.0))
    runner = ManipulationRunner(ArmOraclePolicy(env), ManipulationConfig(dataset="arm", n_execute=1))
    switcher = MobileManipulator(navigator, controller, runner,
                                 arm_goal=np.zeros((32, 32, 3), np.uint8))
    trace = run_mobile_manipulation(robot, switcher, steps=len(topomap) + 110)
    modes = [s.mode for s in trace]
    assert modes[0] == "base" and "arm" in modes
    assert modes.index("arm") < len(topomap) + 20
    result = robot.result()
    assert result["phases"] == {"navigate": True, "pick": True, "place": True}, result
    assert result["success"] and result["collisions"] == 0 and result["arm_collisions"] == 0
