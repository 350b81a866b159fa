"""Scripted navigation experts: follow the planned path with pure pursuit at the robot's speed.

The path comes from the environment (A*-style search on the occupancy grid, shortcut and
smoothed, keeping the robot's radius plus a margin from obstacles; for the car, the
lane-following drive with random turns at intersections). The expert drives it like a
careful operator: a per-episode cruising speed around the robot's own, slower where the path
bends (the yaw rate stays within a share of the robot's limit, and the car's lateral
acceleration under 2.5 m/s^2, with braking ahead of bends and of the goal), smooth
operator noise on speed and heading (an Ornstein-Uhlenbeck process, so it wanders rather than
jitters), and turning on the spot where the path doubles back (robots that can).

The steering rule is pure pursuit: aim at the point ``lookahead`` metres further along the
path and drive the circular arc through it, curvature ``2 sin(alpha) / lookahead``.

Optional excursions (``excursion_rate``) make recovery data, the idea of DART (Laskey et al.,
2017): now and then the operator holds a turn for a second, drifting off the path, and pure
pursuit then steers back. A policy trained only on a driver who never leaves the path has never
seen the view from beside it, and that is where its own small errors take it. The drift is in
the data as driven (GNM labels are the poses that followed), like the swerves of real
teleoperation. A held turn leaves the robot both turned and beside the path, always together,
so a share of the excursions (``sidestep_share``) are sidesteps instead: the turn is held and
then undone by as long a turn the other way, which leaves the robot beside the path but
facing along it, and the steering back from there is recovery from an offset alone.
Another share (``look_share``) are looks: the robot stops and turns on the spot by 0.2-0.6
rad, then turns back as far. A look shows one place from several headings within a few steps,
so the temporal distance from a turned view to the view along the path is the few steps of
turning back: the pairs a distance head needs to read its place from a turned view, which a
goal later on the same run never gives it otherwise (docs/eval.md, "Does the map guide the
runs?"). Both turns are drift: a look is not driving, so it teaches the distance and no
action (what it measured in closed loop: docs/sim.md, "Looks").
"""

from __future__ import annotations

import math

import numpy as np

from xembody.sim.engine.geometry import wrap_angle

LATERAL_ACCEL_CAR = 2.5  # m/s^2
CORNER_AHEAD_S = 1.0  # corner_weight's bend: the heading change over this much driving


def check_excursion_shares(sidestep_share: float, look_share: float) -> None:
    """ValueError unless both shares are in [0, 1] and sum to at most 1 (one draw picks the
    kind of an excursion)."""
    for name, share in (("sidestep_share", sidestep_share), ("look_share", look_share)):
        if not 0.0 <= share <= 1.0:
            raise ValueError(f"{name}: must be in [0, 1], got {share}")
    if sidestep_share + look_share > 1.0:
        raise ValueError(f"sidestep_share + look_share: must sum to at most 1 (shares of one "
                         f"draw), got {sidestep_share} + {look_share}")


class PathFollower:
    """Pure-pursuit path follower (module docstring).

    Args:
        env: a :class:`~xembody.sim.navigation.env.NavigationEnv` (or any env with ``robot``,
            ``pose()`` and ``control_rate_hz``), just reset.
        path: ``[N, 2]`` points, metres, roughly evenly spaced.
        rng: the expert's random stream.
        speed: cruising speed (default: ``nominal_speed``, times a per-episode factor in
            0.85-1.1).
        nominal_speed: m/s the per-episode factor multiplies (default: the robot's own
            ``speed``); the same random draws either way.
        noise: scale of the operator noise (0: a perfect driver).
        stop_distance: the expert is ``done`` this close to the path's end (default: a third of
            the robot's goal radius).
        excursion_rate: excursions per second of driving (Poisson; 0: none). Each holds a yaw
            rate of 30-60% of the robot's limit, either way, for 0.5-1.5 s (module docstring).
        sidestep_share: the share of excursions that are sidesteps: a turn at half an
            excursion's yaw rate held for 1-2 s, then the opposite turn as long, so the robot
            ends beside the path facing along it
            (0, the default, draws nothing extra: recordings without it stay as they were).
        look_share: the share of excursions that are looks: stopped, a turn on the spot at
            25-50% of the yaw-rate limit to 0.2-0.6 rad, then as long a turn back, all of it
            ``drifting`` (0, the default, draws nothing extra). With
            ``sidestep_share``, the two shares are of one draw and sum to at most 1.
        corner_weight: w >= 0; an excursion starts at a path point with probability
            proportional to ``1 + w * bend / mean bend`` (normalized so that a run holds as
            many as without it), ``bend`` being how far the path turns over the next second
            of driving: recovery data where the route turns, which uniform excursions leave
            to the straights the route mostly is (0, the default: uniform; the same draws).

    ``act()`` returns the next raw action; ``command()`` the body velocity it asks for.
    """

    def __init__(self, env, path: np.ndarray, rng: np.random.Generator, *,
                 speed: float | None = None, noise: float = 1.0,
                 stop_distance: float | None = None, excursion_rate: float = 0.0,
                 sidestep_share: float = 0.0, nominal_speed: float | None = None,
                 look_share: float = 0.0, corner_weight: float = 0.0):
        if excursion_rate < 0:
            raise ValueError(f"excursion_rate: must be >= 0 per second, got {excursion_rate}")
        if not corner_weight >= 0:
            raise ValueError(f"corner_weight: must be >= 0, got {corner_weight}")
        check_excursion_shares(sidestep_share, look_share)
        robot = env.robot
        self.env = env
        self.robot = robot
        self.rng = rng
        self.dt = 1.0 / env.control_rate_hz
        self.path = np.asarray(path, dtype=np.float64)
        if nominal_speed is not None and not nominal_speed > 0:
            raise ValueError(f"nominal_speed: must be > 0 m/s, got {nominal_speed}")
        nominal = robot.speed if nominal_speed is None else nominal_speed
        self.speed = speed if speed is not None else nominal * rng.uniform(0.85, 1.1)
        self.noise = noise
        self.lookahead = max(0.45, 3.5 * self.speed * self.dt)
        self.stop_distance = stop_distance if stop_distance is not None else robot.goal_radius / 3
        seg = np.linalg.norm(np.diff(self.path, axis=0), axis=1)
        self.s = np.concatenate([[0.0], np.cumsum(seg)])
        self.profile = self._speed_profile()
        self.index = 0
        self.done = len(self.path) < 2
        self._ou = np.zeros(3)
        self.excursion_rate = excursion_rate
        self.sidestep_share = sidestep_share
        self.look_share = look_share
        # per path point, the excursion rate's factor (None: 1 everywhere)
        self._start_weight = self._corner_weights(corner_weight) if corner_weight else None
        # (control steps left, yaw rate rad/s, steps left when the yaw rate flips: -1 = never,
        # a look: on the spot)
        self._excursion = (0, 0.0, -1, False)
        self.drifting = False  # the last command was an excursion's held turn

    def _speed_profile(self) -> np.ndarray:
        """Speed limit (m/s) at each path point: curvature, braking for bends and the goal."""
        robot, path = self.robot, self.path
        n = len(path)
        v = np.full(n, self.speed)
        if n >= 3:
            k = max(1, int(round(0.5 / max(np.mean(np.diff(self.s)), 1e-6))))
            curvature = np.zeros(n)
            for i in range(k, n - k):
                a, b, c = path[i - k], path[i], path[i + k]
                cross = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
                sides = np.linalg.norm(b - a) * np.linalg.norm(c - b) * np.linalg.norm(c - a)
                curvature[i] = 2 * abs(cross) / max(sides, 1e-9)
            turning = 0.6 * robot.max_angular / np.maximum(curvature, 1e-6)
            v = np.minimum(v, turning)
            if robot.kind == "ackermann":
                v = np.minimum(v, np.sqrt(LATERAL_ACCEL_CAR / np.maximum(curvature, 1e-6)))
        floor = 0.25 * self.speed
        v = np.maximum(v, floor)
        v[-1] = 0.0
        brake = 0.4 * robot.max_accel
        for i in range(n - 2, -1, -1):  # brake in time for what comes
            ds = self.s[i + 1] - self.s[i]
            v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2 * brake * ds))
        return np.maximum(v, 0.05 * self.speed)

    def _corner_weights(self, weight: float) -> np.ndarray:
        """Per path point, ``(1 + weight * bend / mean bend) / (1 + weight)`` (mean 1 over the
        points); ``bend``: the absolute change of the path's heading from the point to the one
        :data:`CORNER_AHEAD_S` of driving on. A straight path gives 1 everywhere."""
        n = len(self.path)
        if n < 2:
            return np.ones(n)
        step = np.diff(self.path, axis=0)
        heading = np.unwrap(np.arctan2(step[:, 1], step[:, 0]))
        heading = np.append(heading, heading[-1])  # the last point keeps its segment's
        ahead = np.minimum(np.searchsorted(self.s, self.s + self.speed * CORNER_AHEAD_S), n - 1)
        bend = np.abs(heading[ahead] - heading)
        mean = float(bend.mean())
        if mean <= 1e-9:
            return np.ones(n)
        return (1.0 + weight * bend / mean) / (1.0 + weight)

    def _closest(self, xy: np.ndarray) -> int:
        """Index of the path point nearest to ``xy`` in a window ahead of the last one (the
        path may pass the same place twice; the window keeps the expert on its leg)."""
        hi = min(len(self.path), self.index + 60)
        window = self.path[self.index:hi]
        return self.index + int(np.argmin(np.linalg.norm(window - xy, axis=1)))

    def command(self) -> tuple[float, float, float]:
        """Body velocity ``(forward m/s, left m/s, yaw rate rad/s)`` for this step."""
        robot = self.robot
        self.drifting = False
        x, y, yaw = self.env.pose()
        xy = np.array([x, y])
        self.index = self._closest(xy)
        remaining = float(np.linalg.norm(self.path[-1] - xy))
        if remaining < self.stop_distance or (self.index >= len(self.path) - 1
                                              and remaining < 2 * self.stop_distance):
            self.done = True
        if self.done:
            return 0.0, 0.0, 0.0
        target_s = self.s[self.index] + self.lookahead
        j = min(int(np.searchsorted(self.s, target_s)), len(self.path) - 1)
        aim = self.path[j] - xy
        distance = max(float(np.linalg.norm(aim)), 1e-6)
        alpha = float(wrap_angle(math.atan2(aim[1], aim[0]) - yaw))
        speed = float(self.profile[self.index])
        # the profile brakes for the path's end; this keeps the last metre gentle when the
        # robot is off the path's end point (e.g. after avoiding it by a turn)
        speed = min(speed, max(0.15 * self.speed, 1.2 * remaining))
        self._ou += -0.3 * self._ou + self.rng.normal(0.0, 0.35, 3)
        noise = self.noise * self._ou
        excursion = self._excursion_step(self.s[-1] - self.s[self.index])
        self.drifting = excursion is not None
        if excursion is not None:
            yaw_rate, on_the_spot = excursion
            return (0.0 if on_the_spot else speed * max(0.3, math.cos(alpha))), 0.0, yaw_rate
        if robot.kind != "ackermann" and abs(alpha) > 0.9:
            # doubling back: turn on the spot (a car never has to on its lanes)
            yaw_rate = float(np.clip(2.0 * alpha, -0.7 * robot.max_angular, 0.7 * robot.max_angular))
            return 0.0, 0.0, yaw_rate
        curvature = 2.0 * math.sin(alpha) / max(distance, 0.5 * self.lookahead)
        forward = speed * (1.0 + 0.05 * noise[0]) * max(0.3, math.cos(alpha))
        yaw_rate = forward * curvature + 0.04 * robot.max_angular * noise[1]
        lateral = 0.08 * robot.max_lateral * noise[2]
        return forward, lateral, float(np.clip(yaw_rate, -robot.max_angular, robot.max_angular))

    def _excursion_step(self, path_left_m: float) -> tuple[float, bool] | None:
        """``(yaw rate rad/s, on the spot)`` of the excursion under way (None when
        there is none); may start one, except in the last 3 s of the path, so that every run
        ends on it. Draws from the expert's stream only when excursions are on, and the kind
        only when a share is set, so that recordings without them stay as they were."""
        if self.excursion_rate <= 0:
            return None
        steps, yaw_rate, flip, look = self._excursion
        # none starts within 3 s of the path's end, plus a sidestep's or a look's longest (4 s)
        reserve_s = 7.0 if self.sidestep_share or self.look_share else 3.0
        if (steps == 0 and path_left_m > reserve_s * self.speed
                and self.rng.random() < self.excursion_rate * self.dt * (
                    1.0 if self._start_weight is None else self._start_weight[self.index])):
            steps = max(1, int(round(self.rng.uniform(0.5, 1.5) / self.dt)))
            yaw_rate = float(self.rng.choice([-1.0, 1.0]) * self.rng.uniform(0.3, 0.6)
                             * self.robot.max_angular)
            flip, look = -1, False
            kind = self.rng.random() if self.sidestep_share or self.look_share else 1.0
            if kind < self.look_share:
                # 0.2-0.6 rad away at 25-50% of the limit (the held turn's rate, scaled), back
                yaw_rate *= 5.0 / 6.0
                half = max(1, int(round(self.rng.uniform(0.2, 0.6) / abs(yaw_rate) / self.dt)))
                steps, flip, look = 2 * half, half, True
            elif kind < self.look_share + self.sidestep_share:
                # gentler and longer than a turn: ~0.1-0.6 m aside, heading 0.2-0.9 rad at most
                half = max(1, int(round(self.rng.uniform(1.0, 2.0) / self.dt)))
                steps, flip, yaw_rate = 2 * half, half, 0.5 * yaw_rate
        if steps == 0:
            return None
        if steps == flip:  # the second half of a sidestep or a look: undo the turn
            yaw_rate = -yaw_rate
        self._excursion = (steps - 1, yaw_rate, flip, look)
        return yaw_rate, look

    def act(self) -> np.ndarray:
        """The next raw action (the robot's own convention), float32."""
        forward, lateral, yaw_rate = self.command()
        return self.robot.raw_action(forward, yaw_rate, lateral)
