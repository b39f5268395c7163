"""Task experts: phase lists for Lift, Can (PickPlaceCan) and Square (NutAssemblySquare).

Every expert draws a per-demo "style" (tempo, transit peak speeds, via-point arcs, pauses,
noise) from its own generator, so transit motion varies widely across demos while the final
approaches (grasp, placement, insertion) are slow and converge tightly on the object.
"""

from __future__ import annotations

import math

import numpy as np

from tsdpipe.scripted.core import (
    Arm,
    Phase,
    PhaseTracker,
    hover_bump,
    nearest_equivalent,
    transit_duration,
    wrap,
    yaw_of_mat,
)

OPEN, CLOSE = -1.0, 1.0


class Style:
    """Per-demo randomness of the human-like motion."""

    def __init__(self, rng: np.random.Generator):
        self.rng = rng
        self.tempo = rng.uniform(0.8, 1.25)  # >1: a faster operator
        self.noise = rng.uniform(0.02, 0.06)

    def speed(self, lo: float, hi: float) -> float:
        """A transit peak speed in m/s."""
        return min(self.tempo * self.rng.uniform(lo, hi), 0.28)

    def steps(self, lo: int, hi: int) -> int:
        """A duration of a slow/precise phase, scaled by the tempo."""
        return max(1, int(round(self.rng.integers(lo, hi + 1) / self.tempo)))

    def pause(self, p: float = 0.5, lo: int = 2, hi: int = 6) -> int:
        """A brief random pause (0 most of the time)."""
        return int(self.rng.integers(lo, hi + 1)) if self.rng.random() < p else 0

    def warp(self) -> float:
        return float(self.rng.uniform(0.75, 1.3))


def _body_pos(env, body_id: int) -> np.ndarray:
    return np.array(env.sim.data.body_xpos[body_id])


def _body_mat(env, body_id: int) -> np.ndarray:
    return np.array(env.sim.data.body_xmat[body_id]).reshape(3, 3)


class Expert:
    """Base class: one PhaseTracker per arm; ``act()`` returns the full action."""

    trackers: list[PhaseTracker]

    def act(self) -> np.ndarray:
        return np.concatenate([t.step() for t in self.trackers])


class LiftExpert(Expert):
    def __init__(self, env, rng: np.random.Generator):
        self.env, self.rng = env, rng
        st = Style(rng)
        arm = Arm(env)
        cube = env.cube_body_id
        cube_pos = lambda: _body_pos(env, cube)  # noqa: E731
        # grasp yaw: a cube face normal along the closing axis, the nearest one to yaw 0
        cube_yaw = lambda: nearest_equivalent(yaw_of_mat(_body_mat(env, cube)), 0.0, math.pi / 2)  # noqa: E731
        hover = rng.uniform(0.06, 0.10)
        pre = rng.uniform(0.02, 0.03)
        grasp_dz = rng.uniform(-0.004, 0.002)
        start = arm.pos()
        above = cube_pos() + np.array([0, 0, hover])
        bump, bump2 = hover_bump(rng, start, above, lateral=0.06, up=0.06)
        lift_to = cube_pos() + np.array([*rng.uniform(-0.04, 0.04, size=2), rng.uniform(0.10, 0.16)])
        phases = [
            Phase("reach", lambda: cube_pos() + np.array([0, 0, hover]), grip=OPEN, yaw=cube_yaw,
                  duration=transit_duration(rng, np.linalg.norm(above - start), st.speed(0.16, 0.26), lo=15, hi=45),
                  bump=bump, bump2=bump2, warp=st.warp(), hold=st.pause(), noise=st.noise),
            Phase("descend", lambda: cube_pos() + np.array([0, 0, grasp_dz + pre]), grip=OPEN, yaw=cube_yaw,
                  duration=st.steps(10, 16), noise=0.3 * st.noise, gain=1.5),
            Phase("approach", lambda: cube_pos() + np.array([0, 0, grasp_dz]), grip=OPEN, yaw=cube_yaw,
                  duration=st.steps(12, 20), hold=rng.integers(1, 4), noise=0.1 * st.noise, gain=1.6),
            Phase("close", lambda: cube_pos() + np.array([0, 0, grasp_dz]), grip=CLOSE, duration=0,
                  hold=rng.integers(7, 11), noise=0.1 * st.noise),
            Phase("lift", lambda: lift_to, grip=CLOSE, warp=st.warp(), noise=st.noise,
                  duration=transit_duration(rng, np.linalg.norm(lift_to - above), st.speed(0.08, 0.16), lo=15, hi=50)),
            Phase("hold", lambda: lift_to, grip=CLOSE, duration=0, hold=10_000, noise=0.5 * st.noise),
        ]
        self.trackers = [PhaseTracker(arm, phases, rng)]


class CanExpert(Expert):
    """PickPlaceCan: grasp the can from above, carry it over the walls to its quadrant of the
    target bin (``env.target_bin_placements[object_id]``), lower it, release, back off."""

    def __init__(self, env, rng: np.random.Generator):
        self.env, self.rng = env, rng
        st = Style(rng)
        arm = Arm(env)
        can = env.obj_body_id["Can"]
        can_pos = lambda: _body_pos(env, can)  # noqa: E731
        # the quadrant's corner nearest to the robot, well inside (the far corner is out of reach)
        low = env.target_bin_placements[env.object_id][:2] - env.bin_size[:2] / 4.0
        goal_xy = low + np.array([rng.uniform(0.03, 0.07), rng.uniform(0.035, 0.08)])
        hover = rng.uniform(0.07, 0.12)
        pre = rng.uniform(0.02, 0.035)
        grasp_dz = rng.uniform(-0.008, 0.004)
        carry_z = rng.uniform(1.02, 1.08)
        place_z = rng.uniform(0.90, 0.925)
        start = arm.pos()
        can0 = can_pos()
        above = can0 + np.array([0, 0, hover])
        bump, bump2 = hover_bump(rng, start, above, lateral=0.06, up=0.05)
        lift_to = np.array([*(can0[:2] + rng.uniform(-0.02, 0.02, size=2)), carry_z])
        over = np.array([*goal_xy, carry_z + rng.uniform(-0.02, 0.03)])
        tbump, tbump2 = hover_bump(rng, lift_to, over, lateral=0.08, up=0.06)
        grasp = lambda: can_pos() + np.array([0, 0, grasp_dz])  # noqa: E731
        up_to = np.array([*(goal_xy + rng.uniform(-0.02, 0.02, size=2)), place_z + rng.uniform(0.08, 0.12)])
        phases = [
            Phase("reach", lambda: can_pos() + np.array([0, 0, hover]), grip=OPEN,
                  duration=transit_duration(rng, np.linalg.norm(above - start), st.speed(0.16, 0.26), lo=15, hi=45),
                  bump=bump, bump2=bump2, warp=st.warp(), hold=st.pause(), noise=st.noise),
            Phase("descend", lambda: grasp() + np.array([0, 0, pre]), grip=OPEN,
                  duration=st.steps(12, 20), noise=0.3 * st.noise, gain=1.5),
            Phase("approach", grasp, grip=OPEN, duration=st.steps(12, 20), hold=rng.integers(1, 4),
                  noise=0.1 * st.noise, gain=1.6),
            Phase("close", grasp, grip=CLOSE, duration=0, hold=rng.integers(7, 11), noise=0.1 * st.noise),
            Phase("lift", lambda: lift_to, grip=CLOSE, warp=st.warp(), noise=0.5 * st.noise,
                  duration=transit_duration(rng, np.linalg.norm(lift_to - above), st.speed(0.10, 0.18), lo=12, hi=40),
                  hold=st.pause(0.3)),
            Phase("carry", lambda: over, grip=CLOSE, warp=st.warp(), noise=st.noise, bump=tbump, bump2=tbump2,
                  duration=transit_duration(rng, np.linalg.norm(over - lift_to), st.speed(0.18, 0.28), lo=20, hi=55),
                  hold=st.pause(), until=lambda: np.linalg.norm(arm.pos()[:2] - goal_xy) < 0.015, max_wait=30),
            Phase("lower", lambda: np.array([*goal_xy, place_z]), grip=CLOSE, noise=0.15 * st.noise, gain=1.5,
                  duration=st.steps(18, 30), hold=rng.integers(1, 4)),
            Phase("release", lambda: np.array([*goal_xy, place_z]), grip=OPEN, duration=0,
                  hold=rng.integers(5, 9), noise=0.1 * st.noise),
            Phase("retreat", lambda: up_to, grip=OPEN, duration=st.steps(12, 20), noise=st.noise),
            Phase("hold", lambda: up_to, grip=OPEN, duration=0, hold=10_000, noise=0.5 * st.noise),
        ]
        self.trackers = [PhaseTracker(arm, phases, rng)]


class SquareExpert(Expert):
    """NutAssemblySquare: grasp the square nut's handle across its width (closing axis along
    the nut's local y), lift it above the peg top, turn it to the peg's yaw (mod 90 deg),
    centre it over the peg (closed loop on the nut pose), lower it down the peg, release."""

    HANDLE_LOCAL_X = 0.054  # handle site in the nut frame
    PEG_TOP = 0.95

    def __init__(self, env, rng: np.random.Generator):
        self.env, self.rng = env, rng
        st = Style(rng)
        arm = Arm(env)
        nut = env.obj_body_id[env.nuts[env.nut_id].name]
        peg = env.peg1_body_id if env.nut_id == 0 else env.peg2_body_id
        nut_pos = lambda: _body_pos(env, nut)  # noqa: E731
        nut_yaw = lambda: yaw_of_mat(_body_mat(env, nut))  # noqa: E731
        peg_xy = np.array(env.sim.data.body_xpos[peg][:2])
        grip_x = self.HANDLE_LOCAL_X + rng.uniform(0.0, 0.01)

        def handle() -> np.ndarray:
            R = _body_mat(env, nut)
            return nut_pos() + R @ np.array([grip_x, 0.0, 0.0])

        # closing axis along the nut's local y: gripper yaw = nut yaw (mod pi), nearest to 0
        grasp_yaw = lambda: nearest_equivalent(nut_yaw(), 0.0, math.pi)  # noqa: E731
        hover = rng.uniform(0.06, 0.10)
        pre = rng.uniform(0.02, 0.03)
        grasp_dz = rng.uniform(0.0, 0.006)
        carry_z = rng.uniform(1.03, 1.08)
        align_h = rng.uniform(0.025, 0.04)  # nut bottom above the peg top while centring
        start = arm.pos()
        h0 = handle()
        above = h0 + np.array([0, 0, hover])
        bump, bump2 = hover_bump(rng, start, above, lateral=0.06, up=0.05)
        grasp = lambda: handle() + np.array([0, 0, grasp_dz])  # noqa: E731
        lift_to = np.array([*(h0[:2] + rng.uniform(-0.03, 0.03, size=2)), carry_z])
        self.nut_goal = math.pi

        def choose_nut_goal() -> None:
            # nut yaw to carry it in (peg yaw 0, mod 90 deg), keeping the wrist in range
            # (|gripper yaw| <= 1.9 rad) and the handle off the far side of the peg (x beyond
            # the peg is at the edge of the Panda's reach)
            psi, theta = nut_yaw(), arm.yaw()
            best = None
            for k in range(4):
                goal = k * math.pi / 2
                d = wrap(goal - psi)
                if abs(theta + d) > 1.9:
                    continue
                # prefer the handle pointing back at the robot (a consistent operator habit), then
                # sideways; never towards the far side
                habit = 0.0 if math.cos(goal) < -0.5 else (0.9 if abs(math.sin(goal)) > 0.5 else 3.0)
                cost = 0.5 * abs(d) + habit + rng.uniform(0.0, 0.2)
                if best is None or cost < best[0]:
                    best = (cost, goal)
            self.nut_goal = best[1] if best is not None else nearest_equivalent(0.0, psi, math.pi / 2)

        def turn_yaw() -> float:
            # gripper yaw that brings the nut to its goal yaw (closed loop on the nut)
            return arm.yaw() + wrap(self.nut_goal - nut_yaw())

        def over_peg(nut_z: float):
            def f() -> np.ndarray:
                eef, n = arm.pos(), nut_pos()
                return np.array([eef[0] + peg_xy[0] - n[0], eef[1] + peg_xy[1] - n[1], eef[2] + nut_z - n[2]])
            return f

        def centred() -> bool:
            n = nut_pos()
            psi = nut_yaw()
            yaw_err = abs(psi - nearest_equivalent(0.0, psi, math.pi / 2))
            return bool(np.linalg.norm(n[:2] - peg_xy) < 0.003 and yaw_err < math.radians(3))

        up = rng.uniform(0.08, 0.12)
        self.up_to = np.zeros(3)

        def retreat_start() -> None:
            self.up_to = arm.pos() + np.array([0.0, 0.0, up])

        over0 = np.array([*peg_xy, carry_z])
        tbump, tbump2 = hover_bump(rng, lift_to, over0, lateral=0.07, up=0.05)
        hover_nut_z = self.PEG_TOP + 0.01 + align_h
        phases = [
            Phase("reach", lambda: handle() + np.array([0, 0, hover]), grip=OPEN, yaw=grasp_yaw,
                  duration=transit_duration(rng, np.linalg.norm(above - start), st.speed(0.16, 0.26), lo=15, hi=45),
                  bump=bump, bump2=bump2, warp=st.warp(), hold=st.pause(), noise=st.noise),
            Phase("descend", lambda: grasp() + np.array([0, 0, pre]), grip=OPEN, yaw=grasp_yaw,
                  duration=st.steps(12, 20), noise=0.3 * st.noise, gain=1.5),
            Phase("approach", grasp, grip=OPEN, yaw=grasp_yaw, duration=st.steps(14, 22), hold=rng.integers(2, 5),
                  noise=0.1 * st.noise, gain=1.6),
            Phase("close", grasp, grip=CLOSE, duration=0, hold=rng.integers(8, 12), noise=0.05 * st.noise),
            Phase("lift", lambda: lift_to, grip=CLOSE, warp=st.warp(), noise=0.5 * st.noise,
                  duration=transit_duration(rng, np.linalg.norm(lift_to - above), st.speed(0.10, 0.18), lo=12, hi=40),
                  hold=st.pause(0.3)),
            Phase("carry", over_peg(hover_nut_z + rng.uniform(0.02, 0.05)), grip=CLOSE, yaw=turn_yaw, warp=st.warp(),
                  noise=st.noise, bump=tbump, bump2=tbump2, on_start=choose_nut_goal,
                  duration=transit_duration(rng, np.linalg.norm(over0 - lift_to), st.speed(0.16, 0.26), lo=20, hi=55),
                  hold=st.pause()),
            Phase("align", over_peg(hover_nut_z), grip=CLOSE, yaw=turn_yaw, duration=st.steps(12, 20),
                  until=centred, max_wait=40, noise=0.05 * st.noise, gain=1.2),
            Phase("insert", over_peg(0.86), grip=CLOSE, yaw=turn_yaw, duration=st.steps(22, 34),
                  noise=0.05 * st.noise, gain=1.2),
            Phase("release", over_peg(0.86), grip=OPEN, duration=0, hold=rng.integers(5, 9), noise=0.05 * st.noise),
            Phase("retreat", lambda: self.up_to, grip=OPEN, duration=st.steps(12, 20), noise=st.noise,
                  on_start=retreat_start),
            Phase("hold", lambda: self.up_to, grip=OPEN, duration=0, hold=10_000, noise=0.5 * st.noise),
        ]
        self.trackers = [PhaseTracker(arm, phases, rng)]


# The tasks with a scripted expert.
EXPERTS = {"lift": LiftExpert, "can": CanExpert, "square": SquareExpert}
