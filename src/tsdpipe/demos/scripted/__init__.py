"""Scripted demonstrator whose motion looks like human teleoperation to the saliency detector.

``generate_demos(task, n_demos, seed)`` records successful demos in the Robomimic layout
(:class:`tsdcore.robomimic_io.Demo`); ``replay_check(demos, env_args)`` replays recorded actions
from recorded initial states on a fresh environment.

How a demo is recorded
----------------------
One environment per call, made by :func:`tsdcore.sim.make_env` with a seed derived from
``(task, seed)``.  For each attempt: ``env.reset()``; the scene XML and flattened state are
taken; the expert then starts from ``sim.restore(env, xml, s0)``, exactly the path a replay
takes, so replays are bit-exact.  Each sample stores the state and observation before the
action, the action (clipped to [-1, 1]), the observation after it, the reward and ``done``
(1 on the last sample).  Recording stops 5-15 steps (random) after the task's own success
check first holds, and only while it keeps holding; an attempt fails after the task's
``max_steps``.

Re-recording an interval (dataset expansion)
--------------------------------------------
``record_interval(env, task, demo, start, end, seed)`` rebuilds a recorded demo's expert from its
scene, initial state and ``expert_seed`` (the same path as ``record_demo``), replays it to
``start`` checking every state and action bit for bit (``ReplayMismatch`` otherwise), reseeds the
expert's generator in place and records ``end - start`` new samples from the demo's exact state
at ``start``; it then runs on to check the task still succeeds.  The reseeding changes the step
noise and phase-start choices; what the expert drew when it was built (its plan) stays.

Motion model (tsdpipe.demos.scripted.core / tasks)
--------------------------------------------
A phase tracker in Cartesian space: each phase has a goal re-evaluated every step from the
object poses, a minimum-jerk progress over a random duration with a random time warp, smooth
via-point arcs (``sin(pi s)`` and ``sin(2 pi s)`` offsets: one or two random via points) on
transits, a proportional OSC set-point with velocity feed-forward, the gripper pointing down
with yaw control, brief random pauses and low-pass filtered action noise.  Per demo a "style"
draws the operator's tempo and transit peak speeds.  Final approaches (grasp, placement,
insertion) are slow, closed-loop on the object and noise-free enough to converge tightly
across demos: the precise segments; transits vary widely: the transitional ones.

Tasks
-----
All five (``EXPERTS``): lift, can, square; transport (one tracker per arm, world-frame deltas
rotated into each arm's base frame, a mid-air handover synchronised by phase conditions);
tool_hang (full-orientation goals: the frame turned upright and inserted into the stand's mount,
the tool's ring tilted over the hook's prong; grasped objects steered through their own pose).
"""

from tsdpipe.demos.scripted.recording import (ReplayMismatch, continuation_seed, env_seed, expert_seed,
                                        generate_demos, record_demo, record_interval, replay_check)
from tsdpipe.demos.scripted.tasks import EXPERTS

__all__ = ["generate_demos", "replay_check", "EXPERTS", "record_demo", "record_interval",
           "continuation_seed", "env_seed", "expert_seed", "ReplayMismatch"]
