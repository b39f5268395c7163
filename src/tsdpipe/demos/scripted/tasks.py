"""Task experts: phase lists for Lift, Can (PickPlaceCan), Square (NutAssemblySquare), Transport
(TwoArmTransport, two arms) and Tool Hang (ToolHang), one class each, named in :data:`EXPERTS`.

Every expert draws a per-demo "style" (tempo, transit peak speeds, via-point arcs, pauses,
noise) from its own generator, so transit motion varies widely across demos while the final
approaches (grasp, placement, insertion) are slow and converge tightly on the object.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
from scipy.spatial.transform import Rotation

from tsdpipe.demos.scripted.core import (
    Arm,
    closing_axis,
    Phase,
    PhaseTracker,
    hover_bump,
    nearest_equivalent,
    rot_z,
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
        # Set down near the quadrant's corner nearest to the robot (the far corner is out of reach,
        # the centre at its edge), clear of the bin's dividers: ``low`` is where they cross, and a
        # can lowered onto one (10 cm high, 2 cm thick) is wrenched out of the hand and rolls into
        # the next compartment, the commonest failure of Can policies (docs/studies.md, "Can's plateau").
        low = env.target_bin_placements[env.object_id][:2] - env.bin_size[:2] / 4.0
        goal_xy = low + np.array([rng.uniform(0.055, 0.085), rng.uniform(0.06, 0.095)])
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


# Transport: the bins' inner half-width and the Panda hand's footprint (half-extents along and
# across the finger closing axis), in metres, to keep a descending hand clear of the walls.
BIN_HALF_M = 0.145
HAND_HALF_WIDTH_M, HAND_HALF_DEPTH_M = 0.105, 0.035
# Handle grip offsets from the handle's centre (m): the end away from the head, or beside the head.
HANDLE_END_M, HANDLE_NEAR_HEAD_M = 0.085, 0.045


def bin_clearance(point: np.ndarray, closing: np.ndarray, bin_center: np.ndarray) -> float:
    """Smallest distance (m) from the hand's footprint at ``point`` to a bin's walls (< 0: over one)."""
    across = np.array([-closing[1], closing[0], 0.0])
    lo, hi = bin_center[:2] - BIN_HALF_M, bin_center[:2] + BIN_HALF_M
    corners = [point[:2] + (a * HAND_HALF_WIDTH_M * closing + b * HAND_HALF_DEPTH_M * across)[:2]
               for a in (-1, 1) for b in (-1, 1)]
    return float(min(min(*(c - lo), *(hi - c)) for c in corners))


class TransportExpert(Expert):
    """TwoArmTransport, "opposed" Pandas. robot0 lifts the start bin's lid off and sets it on the
    table, grasps the hammer's handle (the part nearer itself, clear of the bin walls), lifts it
    and turns it so the handle points at robot1; meanwhile robot1 drops the trash cube into the
    trash bin. The handover is mid-air above the table's centre line, where each arm reaches
    equally far: robot1 grasps the handle's other part, robot0 lets go and backs off, robot1
    carries the hammer over the target bin and lets it down."""

    def __init__(self, env, rng: np.random.Generator):
        self.env, self.rng = env, rng
        st = Style(rng)
        a0, a1 = Arm(env, robot=0), Arm(env, robot=1)
        group, data, model = env.transport, env.sim.data, env.sim.model
        handle, head = model.geom_name2id("payload_handle"), model.geom_name2id("payload_head")
        start_bin = np.array(data.body_xpos[model.body_name2id("transport_start_bin_root")])
        target_bin, trash_bin = np.array(group.target_bin_pos), np.array(group.trash_bin_pos)
        trash = lambda: np.array(data.body_xpos[group.trash_body_id])  # noqa: E731
        lid = lambda: np.array(group.lid_handle_pos)  # noqa: E731
        memo: dict = {}  # values fixed when a phase starts, and the handover's hand-shake

        def hammer() -> tuple[np.ndarray, np.ndarray]:
            """Handle centre and its direction toward robot1's side (+y)."""
            centre = np.array(data.geom_xpos[handle])
            axis = np.array(data.geom_xmat[handle]).reshape(3, 3)[:, 2]
            return centre, (axis if axis[1] > 0 else -axis)

        def head_toward_robot1() -> bool:
            centre, d = hammer()
            return float(np.dot(np.array(data.geom_xpos[head]) - centre, d)) > 0

        def across_handle() -> float:  # a gripper yaw closing across the handle
            d = hammer()[1]
            return math.atan2(d[1], d[0])

        def robot0_offset() -> float:  # along the handle: robot0's part, the hand clear of the walls
            centre, d = hammer()
            lo, hi = (-HANDLE_END_M, 0.0) if head_toward_robot1() else (-HANDLE_NEAR_HEAD_M, 0.04)
            offsets = np.linspace(lo, hi, 18)
            room = [bin_clearance(centre + o * d, closing_axis(across_handle()), start_bin) for o in offsets]
            clear = [o for o, r in zip(offsets, room) if r > 0.012]
            return float(clear[0] if clear else offsets[int(np.argmax(room))])

        robot1_offset = lambda: HANDLE_NEAR_HEAD_M if head_toward_robot1() else HANDLE_END_M  # noqa: E731
        grip0 = lambda: hammer()[0] + memo["offset0"] * hammer()[1]  # noqa: E731
        grip1 = lambda: hammer()[0] + robot1_offset() * hammer()[1]  # noqa: E731

        def start_handover() -> None:
            # turn the handle to point at robot1 (at most 90 deg); centre it on the table's middle
            d = hammer()[1]
            turn = wrap(math.pi / 2 - math.atan2(d[1], d[0]))
            memo["yaw0"] = a0.yaw() + turn
            memo["hand0"] = np.array([memo["handover_x"], (memo["offset0"] - robot1_offset()) / 2, memo["handover_z"]])

        hover = rng.uniform(0.08, 0.11)
        memo["handover_x"], memo["handover_z"] = rng.uniform(-0.03, 0.03), rng.uniform(0.98, 1.02)
        lid0 = lid()
        lid_drop = np.array([lid0[0] - rng.uniform(0.38, 0.45), lid0[1] + rng.uniform(-0.03, 0.03), lid0[2] + 0.10])
        over_trash_bin = trash_bin + np.array([*rng.uniform(-0.03, 0.03, size=2), rng.uniform(0.21, 0.25)])  # cube over the walls
        # robot1 holds the handle ~0.06 m toward itself from the hammer's centre: centre it on the bin
        place = target_bin + np.array([rng.uniform(-0.02, 0.02), 0.06 + rng.uniform(-0.01, 0.01), 0.0])
        robot0 = [
            Phase("reach_lid", lambda: lid() + [0, 0, hover], grip=OPEN, warp=st.warp(), noise=st.noise,
                  yaw=lambda: nearest_equivalent(math.pi / 2, a0.yaw(), math.pi),  # across the handle bar
                  duration=transit_duration(rng, np.linalg.norm(lid0 - a0.pos()), st.speed(0.14, 0.22), lo=25, hi=45),
                  hold=st.pause()),
            Phase("descend_lid", lid, grip=OPEN, duration=st.steps(16, 24), noise=0.2 * st.noise, gain=1.5),
            Phase("close_lid", lid, grip=CLOSE, duration=0, hold=rng.integers(7, 10)),
            Phase("lift_lid", lambda: lid0 + [0, 0, 0.12], grip=CLOSE, duration=st.steps(16, 24), noise=0.5 * st.noise),
            Phase("move_lid", lambda: lid_drop, grip=CLOSE, warp=st.warp(), noise=st.noise,
                  duration=transit_duration(rng, 0.42, st.speed(0.14, 0.22), lo=28, hi=45), hold=st.pause(0.3)),
            Phase("drop_lid", lambda: lid_drop, grip=OPEN, duration=0, hold=rng.integers(14, 18)),
            Phase("reach_hammer", lambda: grip0() + [0, 0, 0.20], grip=OPEN, yaw=across_handle, warp=st.warp(),
                  bump=np.array([0, 0, rng.uniform(0.04, 0.08)]), noise=st.noise,
                  duration=transit_duration(rng, 0.45, st.speed(0.14, 0.22), lo=32, hi=48), hold=st.pause(),
                  on_start=lambda: memo.__setitem__("offset0", robot0_offset())),
            Phase("descend_hammer", lambda: grip0() + [0, 0, 0.02], grip=OPEN, yaw=across_handle,
                  duration=st.steps(24, 32), noise=0.2 * st.noise, gain=1.5),
            Phase("approach_hammer", lambda: grip0() + [0, 0, -0.003], grip=OPEN, yaw=across_handle,
                  duration=st.steps(10, 14), hold=rng.integers(1, 4), noise=0.05 * st.noise, gain=1.6),
            Phase("close_hammer", lambda: grip0() + [0, 0, -0.003], grip=CLOSE, duration=0, hold=rng.integers(9, 12)),
            Phase("lift_hammer", lambda: memo["up0"], grip=CLOSE, duration=st.steps(20, 28), noise=0.5 * st.noise,
                  on_start=lambda: memo.__setitem__("up0", a0.pos() + [0, 0, 0.22])),
            Phase("to_handover", lambda: memo["hand0"], grip=CLOSE, yaw=lambda: memo["yaw0"], warp=st.warp(),
                  noise=0.5 * st.noise, duration=transit_duration(rng, 0.45, st.speed(0.12, 0.18), lo=38, hi=55),
                  on_start=start_handover),
            Phase("offer", lambda: memo["hand0"], grip=CLOSE, duration=0, hold=5,
                  until=lambda: memo.get("robot1_holds", False), max_wait=400),
            Phase("let_go", lambda: memo["hand0"], grip=OPEN, duration=0, hold=rng.integers(7, 10)),
            Phase("back_off", lambda: memo["hand0"] + [0, -0.15, 0.08], grip=OPEN, duration=st.steps(20, 28),
                  noise=st.noise),
            Phase("hold", lambda: memo["hand0"] + [0, -0.15, 0.08], grip=OPEN, duration=0, hold=10_000,
                  noise=0.5 * st.noise),
        ]
        robot1 = [
            Phase("reach_trash", lambda: trash() + [0, 0, hover], grip=OPEN, warp=st.warp(), noise=st.noise,
                  yaw=lambda: nearest_equivalent(0.0, a1.yaw(), math.pi / 2),
                  bump=np.array([0, 0, rng.uniform(0.06, 0.10)]),
                  duration=transit_duration(rng, 0.3, st.speed(0.10, 0.16), lo=35, hi=48), hold=st.pause()),
            Phase("descend_trash", trash, grip=OPEN, duration=st.steps(16, 24), noise=0.2 * st.noise, gain=1.5),
            Phase("close_trash", trash, grip=CLOSE, duration=0, hold=rng.integers(7, 10)),
            Phase("lift_trash", lambda: memo["up1"], grip=CLOSE, duration=st.steps(16, 24), noise=0.5 * st.noise,
                  on_start=lambda: memo.__setitem__("up1", trash() + [0, 0, 0.20])),
            Phase("move_trash", lambda: over_trash_bin, grip=CLOSE, warp=st.warp(), noise=st.noise,
                  duration=transit_duration(rng, 0.4, st.speed(0.14, 0.22), lo=38, hi=52),
                  until=lambda: np.linalg.norm(a1.pos()[:2] - over_trash_bin[:2]) < 0.03, max_wait=40),
            Phase("drop_trash", lambda: over_trash_bin, grip=OPEN, duration=0, hold=rng.integers(7, 10)),
            Phase("to_handover", lambda: np.array([memo["handover_x"], 0.1, memo["handover_z"] + hover]), grip=OPEN,
                  yaw=lambda: memo.setdefault("yaw1", nearest_equivalent(math.pi / 2, a1.yaw(), math.pi)),
                  warp=st.warp(), noise=st.noise,
                  duration=transit_duration(rng, 0.45, st.speed(0.12, 0.18), lo=35, hi=48),
                  until=lambda: "hand0" in memo and np.linalg.norm(a0.pos() - memo["hand0"]) < 0.02, max_wait=400),
            Phase("descend_handle", lambda: grip1() + [0, 0, 0.02], grip=OPEN, duration=st.steps(18, 24),
                  yaw=lambda: nearest_equivalent(across_handle(), a1.yaw(), math.pi), noise=0.2 * st.noise, gain=1.5),
            Phase("approach_handle", lambda: grip1() + [0, 0, -0.003], grip=OPEN, duration=st.steps(10, 14),
                  yaw=lambda: nearest_equivalent(across_handle(), a1.yaw(), math.pi), noise=0.05 * st.noise, gain=1.6),
            Phase("close_handle", lambda: grip1() + [0, 0, -0.003], grip=CLOSE, duration=0, hold=rng.integers(9, 12)),
            Phase("take", lambda: grip1() + [0, 0, -0.003], grip=CLOSE, duration=0, hold=rng.integers(10, 14),
                  on_start=lambda: memo.__setitem__("robot1_holds", True)),
            Phase("carry", lambda: place + [0, 0, 0.20], grip=CLOSE, warp=st.warp(), noise=0.5 * st.noise,
                  duration=transit_duration(rng, 0.5, st.speed(0.12, 0.18), lo=45, hi=58), hold=st.pause(0.3)),
            Phase("lower", lambda: place + [0, 0, 0.08], grip=CLOSE, duration=st.steps(18, 24), noise=0.2 * st.noise),
            Phase("release", lambda: place + [0, 0, 0.08], grip=OPEN, duration=0, hold=rng.integers(9, 12)),
            Phase("retreat", lambda: place + [0, 0, 0.20], grip=OPEN, duration=st.steps(16, 24), noise=st.noise),
            Phase("hold", lambda: place + [0, 0, 0.20], grip=OPEN, duration=0, hold=10_000, noise=0.5 * st.noise),
        ]
        self.trackers = [PhaseTracker(a0, robot0, rng), PhaseTracker(a1, robot1, rng)]


def held_goal(hand_pos: np.ndarray, hand_mat: np.ndarray, obj_point: np.ndarray, obj_mat: np.ndarray,
              point_goal: np.ndarray, obj_mat_goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hand pose that puts a grasped object's point at ``point_goal`` with orientation ``obj_mat_goal``.

    The grasp is taken as rigid at its current relative pose (re-measured every step, so a slip
    is followed): returns (hand position, hand rotation matrix), both world frame.
    """
    hand_mat_goal = obj_mat_goal @ obj_mat.T @ hand_mat
    offset_in_hand = hand_mat.T @ (hand_pos - obj_point)
    return point_goal + hand_mat_goal @ offset_in_hand, hand_mat_goal


# Tool Hang. The frame stands with its hook arm along +y: the hand holding it then points forward
# (+x), and the hand threading the tool points back along the arm (-y), the two poses whose joint
# paths stay inside the Panda's limits (the arm toward the robot leaves no room to thread between
# the robot's base and the hook). The frame is grasped leaning toward its tip (about joint 5's
# limit while inserting), lowered a few centimetres into the mount and let go, and drops the rest.
FRAME_UPRIGHT_YAW = -math.pi / 2
FRAME_GRASP_LEAN = math.radians(50.0)
FRAME_INSERT_M = 0.05
# The ring's opening (1.94 cm across its flats) is 0.1 mm short of the arm with its prong (1.95 cm):
# tilted by this angle, top toward the rod, the ring passes over the prong while its bottom is still
# beyond the arm's end, then dips under the arm (windows of about +-1 mm, measured in MuJoCo).
THREAD_TILT = math.radians(40.0)


class ToolHangExpert(Expert):
    """ToolHang: pick the frame up by its grip (closing across the rod, leaning toward the tip), turn
    it flat about the vertical, stand it upright with its hook arm along +y, centre its tip over the
    stand's mount (closed loop on the tip), lower it in and let it drop; then pick the tool up by its
    grip from above, turn it in front of the hook (ring below the hand, its axis along the arm,
    tilted), bring the ring beyond the arm's end, over the prong, under the arm and along it, untilt,
    lower it onto the arm and let go. Held objects are steered through their own pose
    (:func:`held_goal`), so a grasp that settles or slips is followed."""

    def __init__(self, env, rng: np.random.Generator):
        self.env, self.rng = env, rng
        st = Style(rng)
        arm = Arm(env)
        data, model, sites = env.sim.data, env.sim.model, env.obj_site_id
        frame, tool = env.obj_body_id["frame"], env.obj_body_id["tool"]
        frame_grip_geom, tool_grip_geom = model.geom_name2id("frame_grip_frame"), model.geom_name2id("tool_grip_g0")
        walls = [model.geom_name2id(f"stand_wall{i}") for i in range(4)]
        hole_xy = np.mean([data.geom_xpos[g][:2] for g in walls], axis=0)
        mount_top = float(data.site_xpos[sites["stand_mount_site"]][2])
        up = np.array([0.0, 0.0, 1.0])
        frame_mat = lambda: _body_mat(env, frame)  # noqa: E731
        tool_mat = lambda: _body_mat(env, tool)  # noqa: E731
        tip = lambda: np.array(data.site_xpos[sites["frame_tip_site"]])  # noqa: E731
        frame_grip = lambda: np.array(data.geom_xpos[frame_grip_geom])  # noqa: E731
        tool_grip = lambda: np.array(data.geom_xpos[tool_grip_geom])  # noqa: E731
        ring = lambda: np.array(data.site_xpos[sites["tool_hole1_center"]])  # noqa: E731
        hang = lambda: np.array(data.site_xpos[sites["frame_hang_site"]])  # noqa: E731
        corner = lambda: np.array(data.site_xpos[sites["frame_intersection_site"]])  # noqa: E731
        hole = lambda height: np.array([*hole_xy, mount_top + height])  # noqa: E731
        upright = rot_z(FRAME_UPRIGHT_YAW)  # frame local z up, hook arm (local -x) along +y
        memo: dict = {}

        def frame_grasp_mat() -> np.ndarray:
            Rf = frame_mat()
            approach = -math.cos(FRAME_GRASP_LEAN) * up - math.sin(FRAME_GRASP_LEAN) * Rf[:, 2]
            return np.column_stack([Rf[:, 0], np.cross(approach, Rf[:, 0]), approach])

        def frame_flat_hand() -> np.ndarray:  # the flat frame turned so its local x points as upright
            lx = frame_mat()[:, 0]
            turn = math.atan2(upright[1, 0], upright[0, 0]) - math.atan2(lx[1], lx[0])
            return rot_z(wrap(turn)) @ arm.mat()

        def frame_hand(tip_goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return held_goal(arm.pos(), arm.mat(), tip(), frame_mat(), tip_goal, upright)

        def frame_phase(name: str, height: float, duration: int, **kw) -> Phase:
            return Phase(name, lambda: frame_hand(hole(height))[0], orientation=lambda: frame_hand(hole(height))[1],
                         grip=CLOSE, duration=duration, **kw)

        def tip_centred() -> bool:
            tilt = math.degrees(math.acos(min(1.0, frame_mat()[2, 2])))
            return bool(np.linalg.norm(tip()[:2] - hole_xy) < 0.0015 and tilt < 1.5)

        def tool_grasp_mat() -> np.ndarray:  # from above, closing across the handle
            Rt = tool_mat()
            return np.column_stack([-Rt[:, 1], np.cross(-Rt[:, 2], -Rt[:, 1]), -Rt[:, 2]])

        def hook_dir() -> np.ndarray:  # along the hook arm, toward its free end
            d = hang() - corner()
            return d / np.linalg.norm(d)

        def ring_mat(tilt: float) -> np.ndarray:
            # ring axis (tool local z) along the arm, handle (local -x, grip to ring) down; ``tilt``
            # leans the ring's top toward the rod
            h = hook_dir()
            x = up - h[2] * h
            x /= np.linalg.norm(x)
            lateral = np.cross(up, h)
            return Rotation.from_rotvec(-tilt * lateral).as_matrix() @ np.column_stack([x, np.cross(h, x), h])

        def ring_goal(along: float, height: float, front: float = 0.0) -> np.ndarray:
            # from the arm's end: along it (beyond the end > 0), up, and away from the robot
            h = hook_dir()
            return hang() + along * h + height * up - front * np.cross(up, h)

        def ring_phase(name: str, along: float, height: float, tilt: float, duration: int, front: float = 0.0,
                       **kw) -> Phase:
            def goal() -> tuple[np.ndarray, np.ndarray]:
                return held_goal(arm.pos(), arm.mat(), ring(), tool_mat(), ring_goal(along, height, front), ring_mat(tilt))
            return Phase(name, lambda: goal()[0], orientation=lambda: goal()[1], grip=CLOSE, duration=duration, **kw)

        def ring_at(along: float, height: float, tol: float) -> Callable[[], bool]:
            def ok() -> bool:
                axis = abs(float(np.dot(tool_mat()[:, 2], ring_mat(THREAD_TILT)[:, 2])))
                return bool(np.linalg.norm(ring() - ring_goal(along, height)) < tol
                            and math.degrees(math.acos(min(1.0, axis))) < 1.5)
            return ok

        def released_at(key: str) -> np.ndarray:
            return memo.setdefault(key, arm.pos())

        hover = rng.uniform(0.07, 0.10)
        start = arm.pos()
        g0 = frame_grip()
        bump, bump2 = hover_bump(rng, start, g0 + hover * up, lateral=0.05, up=0.04)
        grasp_dz = rng.uniform(-0.002, 0.002)
        grasp = lambda: frame_grip() + np.array([0, 0, grasp_dz])  # noqa: E731
        lift_to = np.array([*(g0[:2] + rng.uniform(-0.02, 0.02, size=2)), rng.uniform(1.04, 1.08)])
        stage_out, stage_up = rng.uniform(0.03, 0.045), rng.uniform(0.04, 0.06)  # ring beyond the arm's end
        # the tool is turned in front of the hook's end (away from the robot), clear of the frame
        turn_out, turn_up, turn_front = rng.uniform(0.02, 0.05), rng.uniform(0.02, 0.05), rng.uniform(0.14, 0.18)
        retreat = rng.uniform(0.07, 0.10)
        phases = [
            Phase("reach_frame", lambda: frame_grip() - hover * frame_grasp_mat()[:, 2], grip=OPEN,
                  orientation=frame_grasp_mat,
                  duration=transit_duration(rng, np.linalg.norm(g0 + hover * up - start), st.speed(0.14, 0.22),
                                            lo=18, hi=45),
                  bump=bump, bump2=bump2, warp=st.warp(), hold=st.pause(), noise=st.noise),
            Phase("descend_frame", lambda: grasp() - 0.02 * frame_grasp_mat()[:, 2], grip=OPEN,
                  orientation=frame_grasp_mat, duration=st.steps(12, 18), noise=0.3 * st.noise, gain=1.5),
            Phase("approach_frame", grasp, grip=OPEN, orientation=frame_grasp_mat, duration=st.steps(12, 18),
                  hold=rng.integers(1, 4), noise=0.1 * st.noise, gain=1.6),
            Phase("close_frame", grasp, grip=CLOSE, duration=0, hold=rng.integers(8, 11), noise=0.05 * st.noise),
            Phase("lift_frame", lambda: lift_to, grip=CLOSE, duration=st.steps(16, 24), noise=0.5 * st.noise),
            Phase("turn_frame", lambda: lift_to, orientation=frame_flat_hand, grip=CLOSE,
                  duration=st.steps(25, 35), noise=0.5 * st.noise),
            frame_phase("stand_frame", 0.05, st.steps(40, 55), warp=st.warp(), noise=0.5 * st.noise, hold=st.pause()),
            frame_phase("align_frame", 0.012, st.steps(16, 24), until=tip_centred, max_wait=40, noise=0.05 * st.noise,
                        gain=1.2),
            frame_phase("insert_frame", -FRAME_INSERT_M, st.steps(25, 35), noise=0.05 * st.noise, gain=1.2),
            Phase("release_frame", lambda: released_at("frame"), grip=OPEN, duration=0, hold=rng.integers(6, 9),
                  noise=0.05 * st.noise),
            Phase("back_off", lambda: memo["frame"] - 0.08 * memo["frame_approach"] + 0.02 * up, grip=OPEN,
                  duration=st.steps(16, 24), on_start=lambda: memo.__setitem__("frame_approach", arm.mat()[:, 2]),
                  noise=st.noise),
            Phase("reach_tool", lambda: tool_grip() - hover * tool_grasp_mat()[:, 2], grip=OPEN,
                  orientation=tool_grasp_mat, warp=st.warp(), noise=st.noise,
                  duration=transit_duration(rng, 0.3, st.speed(0.14, 0.22), lo=25, hi=45), hold=st.pause()),
            Phase("descend_tool", lambda: tool_grip() - 0.02 * tool_grasp_mat()[:, 2], grip=OPEN,
                  orientation=tool_grasp_mat, duration=st.steps(12, 18), noise=0.3 * st.noise, gain=1.5),
            Phase("approach_tool", tool_grip, grip=OPEN, orientation=tool_grasp_mat, duration=st.steps(12, 18),
                  hold=rng.integers(1, 4), noise=0.1 * st.noise, gain=1.6),
            Phase("close_tool", tool_grip, grip=CLOSE, duration=0, hold=rng.integers(8, 11), noise=0.05 * st.noise),
            Phase("lift_tool", lambda: memo["tool_up"], grip=CLOSE, orientation=tool_grasp_mat,
                  duration=st.steps(16, 24), noise=0.5 * st.noise,
                  on_start=lambda: memo.__setitem__("tool_up", arm.pos() + 0.15 * up)),
            ring_phase("turn_tool", stage_out + turn_out, stage_up + turn_up, THREAD_TILT, st.steps(45, 60),
                       front=turn_front, warp=st.warp(), noise=0.5 * st.noise),
            ring_phase("to_hook", stage_out, stage_up, THREAD_TILT, st.steps(30, 40), warp=st.warp(),
                       noise=0.5 * st.noise, hold=st.pause()),
            ring_phase("approach_hook", 0.010, 0.0125, THREAD_TILT, st.steps(20, 28), noise=0.1 * st.noise, gain=1.3),
            ring_phase("align_ring", 0.006, 0.012, THREAD_TILT, st.steps(12, 18), until=ring_at(0.006, 0.012, 0.0008),
                       max_wait=40, noise=0.02 * st.noise, gain=1.2),
            ring_phase("over_prong", 0.0, 0.011, THREAD_TILT, st.steps(10, 14), noise=0.02 * st.noise, gain=1.2),
            ring_phase("dip", -0.006, 0.002, THREAD_TILT, st.steps(10, 14), noise=0.02 * st.noise, gain=1.2),
            ring_phase("on_arm", -0.012, 0.0, THREAD_TILT, st.steps(8, 12), noise=0.02 * st.noise, gain=1.2),
            ring_phase("slide", -0.03, 0.0, 0.0, st.steps(18, 26), noise=0.05 * st.noise, gain=1.2),
            ring_phase("lower_ring", -0.03, -0.004, 0.0, st.steps(8, 12), noise=0.05 * st.noise, gain=1.2),
            Phase("release_tool", lambda: released_at("tool"), grip=OPEN, duration=0, hold=rng.integers(8, 11),
                  noise=0.05 * st.noise),
            Phase("retreat", lambda: memo["tool"] + retreat * hook_dir(), grip=OPEN, duration=st.steps(16, 24),
                  noise=0.3 * st.noise),
            Phase("hold", lambda: memo["tool"] + retreat * hook_dir(), grip=OPEN, duration=0, hold=10_000),
        ]
        self.trackers = [PhaseTracker(arm, phases, rng)]


# The tasks with a scripted expert.
EXPERTS = {"lift": LiftExpert, "can": CanExpert, "square": SquareExpert, "transport": TransportExpert,
           "tool_hang": ToolHangExpert}
