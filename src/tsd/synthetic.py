"""Planted-segment demonstration sets with known labels, and a frame-level scorer.

Each demo is a chain of phases.  A phase is a geometric path (metres) plus a
duration and boundary speeds; within a phase the speed is

    v(tau) = v_in (1 - tau) + v_out tau + B sin^2(pi tau),   tau in [0, 1],

with ``B`` chosen so the phase covers its path length exactly, so speed is
continuous across phases.  Fast phases join tangentially (straight lead-ins
and lead-outs around the agile arc) so that no corner is taken at speed by
accident; corners only occur at low speed.

Scenarios
---------
``"pick_avoid_place"`` (default): start rest (spread 3 cm) -> transitional
reach (bulged path, up to +-8 cm) braking into a pre-grasp point 5 cm above
the object -> PRECISE slow descent (2-3 cm/s) onto the object followed by a
PRECISE pause of 0.3-0.7 s (the gripper closing: a mid-task rest that must
stay precise).  The object lies at a random spot (+-2 cm in x and y, z within
~1.5 mm: the table), so the precise phase spreads over 1-2 cm in world
coordinates, as with real object placement, while transit spreads over
5-15 cm -> quick lift-off and transitional lift -> fast straight lead-in ->
AGILE arc around an obstacle (passed at r 7-11 cm, centre and height +-2 cm,
0.55-0.65 m/s, v^2 kappa 3-5 m/s^2) -> fast straight lead-out -> transitional
move -> slow tight curve (distractor: tortuous, r 3-4 cm at 5-7 cm/s, v^2
kappa ~0.1 m/s^2) -> fast straight return (distractor, peak 0.5-0.6 m/s) ->
end rest at a home position shared within ~1.5 mm (a low-entropy rest that
must not be called precise).

``"all_transitional"`` (control): rests, bulged transitional moves with a
brief pause at a via point spread over 3 cm (demos stop where they have NOT
converged: stillness alone must not read as precision), the slow
curve and the fast straight return, but no precise or agile phase.

Labels: 0 transitional, 1 precise, 2 agile, 3 rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .precise import leading_run

TRANSITIONAL, PRECISE, AGILE, REST = 0, 1, 2, 3
LABEL_NAMES = {TRANSITIONAL: "transitional", PRECISE: "precise", AGILE: "agile", REST: "rest"}


@dataclass
class PlantedDemos:
    """A synthetic demonstration set.

    Attributes
    ----------
    positions : list of ndarray, shape (T_i, 3)   (m)
    orientations : list of ndarray, shape (T_i, 4)   quaternions (x, y, z, w), random signs
    labels : list of ndarray of int, shape (T_i,)   see module constants
    hz : float   sampling rate (Hz)
    scenario : str
    """

    positions: list
    orientations: list
    labels: list
    hz: float
    scenario: str

    def mask(self, label: int) -> list:
        return [lab == label for lab in self.labels]

    @property
    def precise_masks(self):
        return self.mask(PRECISE)

    @property
    def agile_masks(self):
        return self.mask(AGILE)

    @property
    def rest_masks(self):
        return self.mask(REST)

    @property
    def start_rest_masks(self):
        """Rest frames connected to the first frame."""
        return [leading_run(lab == REST) for lab in self.labels]

    @property
    def end_rest_masks(self):
        """Rest frames connected to the last frame."""
        return [leading_run(lab[::-1] == REST)[::-1] for lab in self.labels]


# ---------------------------------------------------------------- geometry
def _line(a, b, n=200):
    u = np.linspace(0, 1, n)[:, None]
    return a + u * (b - a)


def _bulged_line(a, b, amplitude, direction, n=200):
    """Line a->b displaced by ``amplitude * sin(pi u)`` along ``direction`` (made perpendicular)."""
    chord = b - a
    d = direction - chord * (direction @ chord) / (chord @ chord)
    d /= np.linalg.norm(d)
    u = np.linspace(0, 1, n)[:, None]
    return a + u * chord + amplitude * np.sin(np.pi * u) * d


def _hermite(a, ta, b, tb, n=200):
    u = np.linspace(0, 1, n)[:, None]
    h00, h10 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u
    h01, h11 = -2 * u**3 + 3 * u**2, u**3 - u**2
    return h00 * a + h10 * ta + h01 * b + h11 * tb


def _arc(centre, radius, start_angle, sweep, z, n=200):
    ang = start_angle + np.linspace(0, sweep, n)
    return np.stack([centre[0] + radius * np.cos(ang), centre[1] + radius * np.sin(ang),
                     np.full(n, z)], axis=1)


def _arc_length(path):
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])


# ---------------------------------------------------------------- timing
def _render(phases, hz):
    """Sample a chain of phases at ``hz``.  phase = (path, duration_s, v_in, v_out, label)."""
    starts = np.cumsum([0.0] + [p[1] for p in phases])
    n_frames = int(np.floor(starts[-1] * hz)) + 1
    t = np.arange(n_frames) / hz
    pos = np.empty((n_frames, 3))
    lab = np.empty(n_frames, int)
    for k, (path, dur, v_in, v_out, label) in enumerate(phases):
        sel = (t >= starts[k]) & ((t < starts[k + 1]) | (k == len(phases) - 1))
        tau = np.clip((t[sel] - starts[k]) / dur, 0, 1)
        s_path = _arc_length(path)
        length = s_path[-1]
        bump = 2 * length / dur - (v_in + v_out)
        s = dur * (v_in * (tau - tau**2 / 2) + v_out * tau**2 / 2
                   + bump * (tau / 2 - np.sin(2 * np.pi * tau) / (4 * np.pi)))
        s = np.clip(s, 0, length)
        for c in range(3):
            pos[sel, c] = np.interp(s, s_path, path[:, c]) if length > 0 else path[0, c]
        lab[sel] = label
    return pos, lab


def _duration_for(path, v_in, v_out, factor):
    """Duration (s) making the phase's speed bump non-negative; factor <= 1 adds a bump."""
    return factor * 2 * _arc_length(path)[-1] / (v_in + v_out)


def _unit(v):
    return v / np.linalg.norm(v)


def _perp(rng):
    d = rng.normal(size=3)
    return d / np.linalg.norm(d)


# ---------------------------------------------------------------- scenarios
HOME = np.array([0.40, 0.00, 0.30])
GRASP = np.array([0.55, 0.15, 0.05])
OBSTACLE = np.array([0.45, -0.10, 0.25])
PLACE = np.array([0.35, 0.22, 0.15])


def _rest(p, rng):
    return (np.array([p, p]), rng.uniform(0.6, 1.2), 0.0, 0.0, REST)


def _fast_duration(path, v_in, v_out, v_peak):
    """Duration (s) of a phase whose speed bump peaks at about ``v_peak`` (m/s)."""
    bump = max(v_peak - 0.5 * (v_in + v_out), 1e-3)
    return 2 * _arc_length(path)[-1] / (bump + v_in + v_out)


def _tail(start, v_start, rng, home_end, distractors=True):
    """Slow tight curve (distractor) followed by a fast straight return to home and an end rest."""
    phases = []
    r = rng.uniform(0.03, 0.04)
    v_slow = rng.uniform(0.05, 0.07)
    centre = start[:2] + np.array([0.0, r])
    curve = _arc(centre, r, -np.pi / 2, np.pi, start[2])
    phases.append((curve, _arc_length(curve)[-1] / v_slow, v_slow, v_slow, TRANSITIONAL))
    ret = _line(curve[-1], home_end)
    phases.append((ret, _fast_duration(ret, v_slow, 0.0, rng.uniform(0.5, 0.6)), v_slow, 0.0, TRANSITIONAL))
    phases.append(_rest(home_end, rng))
    return phases


def _object_spot(nominal, rng):
    """Where the object lies this time: +-2 cm on the table (x, y), z within ~1.5 mm (table contact)."""
    return nominal + np.array([rng.uniform(-0.02, 0.02), rng.uniform(-0.02, 0.02), rng.normal(0, 1.5e-3)])


def _grasp(pre_grasp, grasp, v_p, rng):
    """PRECISE descent at ``v_p`` (m/s) and gripper-closing pause, then a transitional lift-off.

    Returns the phases and where the lift-off ends.
    """
    descent = _line(pre_grasp, grasp)
    phases = [(descent, _arc_length(descent)[-1] / v_p, v_p, 0.0, PRECISE)]
    # the gripper closes: a pause INSIDE the precise phase (not a start/end rest)
    phases.append((np.array([grasp, grasp]), rng.uniform(0.3, 0.7), 0.0, 0.0, PRECISE))
    # lift-off: a short straight vertical acceleration, as when clearing a grasp
    tilt = rng.normal(0, 0.35, 3)  # operators do not lift off identically
    lift_off = _line(grasp, grasp + 0.03 * _unit(np.array([tilt[0], tilt[1], 1.0])))
    phases.append((lift_off, _duration_for(lift_off, 0.0, 0.25, 1.0), 0.0, 0.25, TRANSITIONAL))
    return phases, lift_off[-1]


def _obstacle_pass(start, v_fast, rng):
    """Transitional lift from ``start``, fast straight lead-in, AGILE arc at ``v_fast`` (m/s), lead-out.

    Returns the phases, the end of the lead-out and its heading (unit vector).
    """
    # agile arc: counter-clockwise from angle pi, entered moving in -y
    # operators pass the obstacle at different distances and heights (transit-like spread)
    centre = OBSTACLE[:2] + rng.normal(0, 0.02, 2)
    radius = rng.uniform(0.07, 0.11)
    sweep = np.deg2rad(rng.uniform(180, 240))
    z = OBSTACLE[2] + rng.normal(0, 0.02)
    arc = _arc(centre, radius, np.pi, sweep, z)
    heading_in = np.array([0.0, -1.0, 0.0])
    lead_start = arc[0] - 0.12 * heading_in
    lift = _hermite(start, np.array([0, 0, 0.3]), lead_start, 0.3 * heading_in)
    phases = [(lift, rng.uniform(1.4, 1.8), 0.25, 0.1, TRANSITIONAL)]
    lead_in = _line(lead_start, arc[0])
    phases.append((lead_in, _duration_for(lead_in, 0.1, v_fast, 1.0), 0.1, v_fast, TRANSITIONAL))
    phases.append((arc, _arc_length(arc)[-1] / v_fast, v_fast, v_fast, AGILE))
    end_angle = np.pi + sweep
    heading_out = np.array([-np.sin(end_angle), np.cos(end_angle), 0.0])
    lead_out = _line(arc[-1], arc[-1] + 0.12 * heading_out)
    phases.append((lead_out, _duration_for(lead_out, v_fast, 0.1, 1.0), v_fast, 0.1, TRANSITIONAL))
    return phases, lead_out[-1], heading_out


def _pick_avoid_place(rng):
    start = HOME + rng.normal(0, [0.03, 0.03, 0.02])
    grasp = _object_spot(GRASP, rng)
    pre_grasp = grasp + np.array([0, 0, 0.05]) + rng.normal(0, 7e-4, 3)
    v_p = rng.uniform(0.02, 0.03)
    v_fast = rng.uniform(0.55, 0.65)
    home_end = HOME + rng.normal(0, 1.5e-3, 3)
    phases = [_rest(start, rng)]
    # reach, then a short straight braking run into the pre-grasp point (a
    # teleoperator slows down *at* the approach, not half a second before it)
    brake_from = pre_grasp + 0.03 * _unit(start - pre_grasp)
    reach = _bulged_line(start, brake_from, rng.uniform(-0.08, 0.08), _perp(rng))
    phases.append((reach, rng.uniform(1.6, 2.2), 0.0, 0.25, TRANSITIONAL))
    brake = _line(brake_from, pre_grasp)
    phases.append((brake, _duration_for(brake, 0.25, v_p, 1.0), 0.25, v_p, TRANSITIONAL))
    grasp_phases, lift_off_end = _grasp(pre_grasp, grasp, v_p, rng)
    phases.extend(grasp_phases)
    obstacle_phases, lead_out_end, heading_out = _obstacle_pass(lift_off_end, v_fast, rng)
    phases.extend(obstacle_phases)
    place = PLACE + rng.normal(0, 0.02, 3)
    move = _hermite(lead_out_end, 0.2 * heading_out, place, np.array([0.2, 0, 0]))
    v_slow = 0.05
    phases.append((move, rng.uniform(1.3, 1.7), 0.1, v_slow, TRANSITIONAL))
    phases.extend(_tail(place, v_slow, rng, home_end))
    return phases


def _all_transitional(rng):
    start = HOME + rng.normal(0, [0.03, 0.03, 0.02])
    home_end = HOME + rng.normal(0, 1.5e-3, 3)
    way_1 = GRASP + np.array([0, 0, 0.08]) + rng.normal(0, 0.03, 3)
    way_2 = OBSTACLE + rng.normal(0, 0.03, 3)
    place = PLACE + rng.normal(0, 0.02, 3)
    phases = [_rest(start, rng)]
    phases.append((_bulged_line(start, way_1, rng.uniform(-0.06, 0.06), _perp(rng)),
                   rng.uniform(1.8, 2.4), 0.0, 0.0, TRANSITIONAL))
    # a brief hesitation at a via point (spread 3 cm): a mid-task pause that is NOT precise
    phases.append((np.array([way_1, way_1]), rng.uniform(0.3, 0.6), 0.0, 0.0, TRANSITIONAL))
    phases.append((_bulged_line(way_1, way_2, rng.uniform(-0.06, 0.06), _perp(rng)),
                   rng.uniform(1.8, 2.4), 0.0, 0.05, TRANSITIONAL))
    phases.append((_bulged_line(way_2, place, rng.uniform(-0.06, 0.06), _perp(rng)),
                   rng.uniform(1.8, 2.4), 0.05, 0.05, TRANSITIONAL))
    phases.extend(_tail(place, 0.05, rng, home_end))
    return phases


# ------------------------------------------------- pick-carry-place-return family
PLACE_FIXTURE = np.array([0.30, 0.25, 0.12])
# a loop around the workspace, about 13 cm in radius, started and ended at HOME (no sharp turn)
VIA_POINTS = (np.array([0.52, 0.13, 0.22]), np.array([0.65, 0.0, 0.18]), np.array([0.52, -0.13, 0.24]))
GAP_WAYPOINT = np.array([0.36, 0.02, 0.22])  # between the obstacle and the placement fixture
COMMON_WAYPOINT = np.array([0.612, 0.092, 0.20])  # on the loop between the first two via points


def _rest_for(p, seconds):
    return (np.array([p, p]), float(seconds), 0.0, 0.0, REST)


def _homes(rng, shared_home):
    """Start and end home of one demo: one pose shared within ~2 mm, or spread 3 cm and different."""
    if shared_home:
        home = HOME + rng.normal(0, 1e-3, 3)
        return home, home + rng.normal(0, 5e-4, 3)
    return HOME + rng.normal(0, 0.03, 3), HOME + np.array([0.0, -0.06, 0.0]) + rng.normal(0, 0.03, 3)


def _slow_departure(home, towards, rng):
    """Leave the home pose slowly (2-4 cm at 3-5 cm/s), then speed up: the mirror of the final approach."""
    v = rng.uniform(0.03, 0.05)
    end = home + rng.uniform(0.02, 0.04) * _unit(towards - home)
    path = _line(home, end)
    return (path, _duration_for(path, 0.0, v, 1.0), 0.0, v, TRANSITIONAL), end, v


def _return_home(start, v_start, home, rng, final_approach_m=(0.03, 0.06)):
    """Fast return braking short of home (``final_approach_m`` range, m), then a slow final approach
    (2-4 cm/s) into the end rest."""
    approach_from = home + rng.uniform(*final_approach_m) * _unit(start - home + rng.normal(0, 0.05, 3))
    v_slow = rng.uniform(0.02, 0.04)
    ret = _bulged_line(start, approach_from, rng.uniform(-0.03, 0.03), _perp(rng))
    phases = [(ret, _fast_duration(ret, v_start, v_slow, rng.uniform(0.3, 0.5)), v_start, v_slow, TRANSITIONAL)]
    last = _line(approach_from, home)
    phases.append((last, _duration_for(last, v_slow, 0.0, 1.0), v_slow, 0.0, TRANSITIONAL))
    return phases


def _pick_carry_place_return(rng, start_rest_s=(0.6, 1.2), end_rest_s=(0.6, 1.2), shared_home=True,
                             final_approach_m=(0.03, 0.06), common_waypoint=False):
    """Pick (precise, object spread +-2 cm), carry past an obstacle (agile), place at a fixture
    (precise, spread +-4 mm: a shallower spread, so a deeper valley), return home."""
    start, home_end = _homes(rng, shared_home)
    grasp = _object_spot(GRASP, rng)
    pre_grasp = grasp + np.array([0, 0, 0.05]) + rng.normal(0, 7e-4, 3)
    phases = [_rest_for(start, rng.uniform(*start_rest_s))]
    dep, p0, v0 = _slow_departure(start, pre_grasp, rng)
    phases.append(dep)
    brake_from = pre_grasp + 0.03 * _unit(p0 - pre_grasp)
    reach = _bulged_line(p0, brake_from, rng.uniform(-0.08, 0.08), _perp(rng))
    reach_s = min(rng.uniform(1.6, 2.2), _duration_for(reach, v0, 0.25, 1.0))
    phases.append((reach, reach_s, v0, 0.25, TRANSITIONAL))
    v_p = rng.uniform(0.02, 0.03)
    brake = _line(brake_from, pre_grasp)
    phases.append((brake, _duration_for(brake, 0.25, v_p, 1.0), 0.25, v_p, TRANSITIONAL))
    grasp_phases, lift_off_end = _grasp(pre_grasp, grasp, v_p, rng)
    phases.extend(grasp_phases)
    obstacle_phases, lead_out_end, heading_out = _obstacle_pass(lift_off_end, rng.uniform(0.55, 0.65), rng)
    phases.extend(obstacle_phases)
    place = PLACE_FIXTURE + np.array([rng.uniform(-0.004, 0.004), rng.uniform(-0.004, 0.004), rng.normal(0, 1e-3)])
    above_place = place + np.array([0, 0, rng.uniform(0.03, 0.05)]) + rng.normal(0, 1e-3, 3)
    v_l = rng.uniform(0.02, 0.035)
    if common_waypoint:
        # every demo threads the same gap (within 1 mm) at 0.12-0.2 m/s: consistent, not slow
        gap, v_gap = GAP_WAYPOINT + rng.normal(0, 5e-4, 3), rng.uniform(0.12, 0.2)
        heading_gap = _unit(above_place - lead_out_end)
        chord = np.linalg.norm(gap - lead_out_end)
        to_gap = _hermite(lead_out_end, chord * heading_out, gap, chord * heading_gap)
        phases.append((to_gap, _duration_for(to_gap, 0.1, v_gap, 1.0), 0.1, v_gap, TRANSITIONAL))
        lead_out_end, heading_out, v_move = gap, heading_gap, v_gap
    else:
        v_move = 0.1
    move = _hermite(lead_out_end, 0.2 * heading_out, above_place, np.array([0, 0, -v_l]))
    phases.append((move, rng.uniform(1.3, 1.7), v_move, v_l, TRANSITIONAL))
    lower = _line(above_place, place)
    phases.append((lower, _arc_length(lower)[-1] / v_l, v_l, 0.0, PRECISE))
    phases.append((np.array([place, place]), rng.uniform(0.3, 0.6), 0.0, 0.0, PRECISE))
    # lift clear of the fixture; the return turns away from it at low speed (no corner at speed)
    leave = _line(place, place + np.array([0, 0, 0.04]) + rng.normal(0, 0.01, 3))
    phases.append((leave, rng.uniform(0.5, 0.8), 0.0, 0.05, TRANSITIONAL))
    phases.extend(_return_home(leave[-1], 0.05, home_end, rng, final_approach_m))
    phases.append(_rest_for(home_end, rng.uniform(*end_rest_s)))
    return phases


def _via_transit(rng, via_spread_m=(0.01, 0.02, 0.05), common_waypoint=False,
                 start_rest_s=(0.6, 1.2), end_rest_s=(0.6, 1.2), shared_home=True,
                 final_approach_m=(0.03, 0.06)):
    """All-transit control: home -> via points -> home, every via point passed at 0.1-0.2 m/s.

    ``via_spread_m``: per-axis standard deviation (m) across demos of each via point.
    ``common_waypoint``: one extra via point shared within 1 mm, passed at 0.15-0.3 m/s
    (every demo goes through the same spot, fast: consistent but not slow).
    """
    start, home_end = _homes(rng, shared_home)
    vias = [VIA_POINTS[k % len(VIA_POINTS)] + rng.normal(0, s, 3) for k, s in enumerate(via_spread_m)]
    if common_waypoint:
        vias.insert(1, COMMON_WAYPOINT + rng.normal(0, 5e-4, 3))
    phases = [_rest_for(start, rng.uniform(*start_rest_s))]
    dep, p, v = _slow_departure(start, vias[0], rng)
    phases.append(dep)
    approach_from = home_end + rng.uniform(*final_approach_m) * _unit(vias[-1] - home_end)
    knots = [p, *vias, approach_from]
    # unit tangents of a Catmull-Rom spline, scaled per leg to its chord: smooth turns, no cusps
    directions = [_unit(knots[1] - knots[0])] + [_unit(knots[k + 1] - knots[k - 1])
                                                 for k in range(1, len(knots) - 1)]
    directions.append(_unit(knots[-1] - knots[-2]))
    speeds = [v] + [rng.uniform(0.15, 0.3) if (common_waypoint and k == 1) else rng.uniform(0.1, 0.2)
                    for k in range(len(vias))] + [rng.uniform(0.02, 0.04)]
    for k in range(len(knots) - 1):
        chord = np.linalg.norm(knots[k + 1] - knots[k])
        leg = _hermite(knots[k], chord * directions[k], knots[k + 1], chord * directions[k + 1])
        phases.append((leg, _fast_duration(leg, speeds[k], speeds[k + 1], rng.uniform(0.25, 0.35)),
                       speeds[k], speeds[k + 1], TRANSITIONAL))
    last = _line(approach_from, home_end)
    phases.append((last, _duration_for(last, speeds[-1], 0.0, 1.0), speeds[-1], 0.0, TRANSITIONAL))
    phases.append(_rest_for(home_end, rng.uniform(*end_rest_s)))
    return phases


def _crossing(rng, crossing_speed_mps=(0.1, 0.2)):
    """Control: straight fast moves (peak 0.5-0.6 m/s) that all pass one point (within 1 mm) at 0.1-0.2 m/s.

    Each demo comes from its own direction (start and end spread over +-12 cm)
    and goes straight on through the shared point: the spread across demos
    shrinks from centimetres to a millimetre there, but nobody slows down to
    precision speed.  No rest is shared, nothing is precise or agile.
    """
    centre = COMMON_WAYPOINT + rng.normal(0, 5e-4, 3)
    direction = _unit(np.array([1.0, 0.0, 0.0]) + rng.normal(0, 0.5, 3))
    start = centre - rng.uniform(0.2, 0.3) * direction
    end = centre + rng.uniform(0.2, 0.3) * direction
    v_c = rng.uniform(*crossing_speed_mps)
    into, out = _line(start, centre), _line(centre, end)
    return [_rest_for(start, rng.uniform(0.5, 1.0)),
            (into, _fast_duration(into, 0.0, v_c, rng.uniform(0.5, 0.6)), 0.0, v_c, TRANSITIONAL),
            (out, _fast_duration(out, v_c, 0.0, rng.uniform(0.5, 0.6)), v_c, 0.0, TRANSITIONAL),
            _rest_for(end, rng.uniform(0.5, 1.0))]


SCENARIOS = {"pick_avoid_place": _pick_avoid_place, "all_transitional": _all_transitional,
             "pick_carry_place_return": _pick_carry_place_return, "via_transit": _via_transit,
             "crossing": _crossing}


def _orientations(n_frames, rng):
    """Slow yaw rotation with random quaternion signs (exercises sign-invariant DTW)."""
    yaw = np.linspace(0, rng.uniform(0.5, 1.5), n_frames)
    q = np.stack([np.zeros(n_frames), np.zeros(n_frames), np.sin(yaw / 2), np.cos(yaw / 2)], axis=1)
    return q * rng.choice([-1.0, 1.0], size=(n_frames, 1))


def make_demos(scenario: str = "pick_avoid_place", n_demos: int = 50, hz: float = 20.0, seed: int = 0,
               noise_m: float = 2e-4, **options) -> PlantedDemos:
    """Generate a planted demonstration set.

    Parameters
    ----------
    scenario : {"pick_avoid_place", "all_transitional", "pick_carry_place_return", "via_transit"}
    n_demos : int
    hz : float
        Sampling rate (Hz).
    seed : int
        Seed of the numpy Generator (deterministic output).
    noise_m : float
        Standard deviation (m) of white position noise per axis and frame.
    **options
        Keyword arguments of the scenario: ``start_rest_s`` / ``end_rest_s``
        ((low, high) rest duration range, s), ``final_approach_m`` ((low, high)
        length of the slow final approach into the end rest, m) and
        ``shared_home`` (bool) for
        "pick_carry_place_return" and "via_transit"; ``via_spread_m`` (per-axis
        spread of each via point, m) and ``common_waypoint`` (bool) for
        "via_transit".
    """
    if scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario {scenario!r}; choose from {sorted(SCENARIOS)}")
    rng = np.random.default_rng(seed)
    positions, orientations, labels = [], [], []
    for _ in range(n_demos):
        pos, lab = _render(SCENARIOS[scenario](rng, **options), hz)
        pos = pos + rng.normal(0, noise_m, pos.shape)
        positions.append(pos)
        labels.append(lab)
        orientations.append(_orientations(len(pos), rng))
    return PlantedDemos(positions, orientations, labels, hz, scenario)


# ---------------------------------------------------------------- scoring
def _boundary_zone(mask: np.ndarray, tolerance: int) -> np.ndarray:
    """Frames within ``tolerance`` frames of a change in ``mask``."""
    zone = np.zeros(len(mask), bool)
    if tolerance <= 0:
        return zone
    for e in np.flatnonzero(np.diff(mask.astype(np.int8))) + 1:  # first frame after a change
        zone[max(0, e - tolerance):e + tolerance] = True
    return zone


def score_masks(predicted, truth, tolerance_frames: int = 2) -> dict:
    """Frame-level precision, recall and F1 over all demos, ignoring frames near true boundaries.

    A frame within ``tolerance_frames`` of a true segment boundary is not
    scored (labelling a boundary a frame or two early or late is not an error
    at 20 Hz).  Precision is 1 when nothing is predicted; recall is 1 when
    nothing is true.
    """
    tp = fp = fn = 0
    for p, t in zip(predicted, truth):
        p, t = np.asarray(p, bool), np.asarray(t, bool)
        scored = ~_boundary_zone(t, tolerance_frames)
        tp += int(np.sum(p & t & scored))
        fp += int(np.sum(p & ~t & scored))
        fn += int(np.sum(~p & t & scored))
    precision = tp / (tp + fp) if tp + fp else 1.0
    recall = tp / (tp + fn) if tp + fn else 1.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    return {"precision": precision, "recall": recall, "f1": f1, "tp": tp, "fp": fp, "fn": fn}


def flagged_fraction(predicted, region=None) -> float:
    """Fraction of frames (inside ``region`` masks, or all frames) that ``predicted`` flags."""
    num = den = 0
    for i, p in enumerate(predicted):
        r = np.ones(len(p), bool) if region is None else np.asarray(region[i], bool)
        num += int(np.sum(np.asarray(p, bool) & r))
        den += int(np.sum(r))
    return num / den if den else 0.0
