"""Recording, re-recording and replaying scripted demos (see :mod:`tsdpipe.demos.scripted`)."""


from __future__ import annotations

import numpy as np

from tsdcore import phases, sim
from tsdcore.robomimic_io import Demo
from tsdpipe.demos.scripted.tasks import EXPERTS

_TASK_SALT = {name: i for i, name in enumerate(sim.TASKS)}


def env_seed(task: str, seed: int) -> int:
    """Seed of the environment's initial-state randomisation for a (task, seed) pair."""
    return int(np.random.SeedSequence([int(seed), _TASK_SALT[task], 1]).generate_state(1)[0])


def expert_seed(task: str, seed: int, attempt: int) -> int:
    """Seed of the expert's motion randomness for one attempt."""
    return int(np.random.SeedSequence([int(seed), _TASK_SALT[task], 2, int(attempt)]).generate_state(1)[0])


def continuation_seed(task: str, seed: int, demo: int, start: int) -> int:
    """Seed of the fresh expert randomness of a re-recorded interval (dataset expansion)."""
    return int(np.random.SeedSequence([int(seed), _TASK_SALT[task], 3, int(demo), int(start)]).generate_state(1)[0])


def _stack(dicts: list[dict]) -> dict[str, np.ndarray]:
    return {k: np.stack([d[k] for d in dicts]) for k in dicts[0]}


def _start_expert(env, task: str, model_file: str, s0: np.ndarray, expert_seed_value: int):
    """Restore a scene and state and build the task's expert there, as every recording starts.

    Returns ``(expert, rng, extra, obs)``: the expert, the generator it draws from, the number of
    steps a recording runs on after first success, and the observation at ``s0``. The order of
    the draws is part of what makes a demo reproducible from its ``expert_seed``.
    """
    obs = sim.restore(env, model_file, s0)
    rng = np.random.default_rng(expert_seed_value)
    expert = EXPERTS[task](env, rng)
    extra = int(rng.integers(5, 16))
    return expert, rng, extra, obs


def record_demo(env, task: str, expert_seed_value: int) -> tuple[Demo | None, dict]:
    """Run one attempt on ``env`` (reset here); the Demo if it succeeded, and attempt info."""
    spec = sim.task_spec(task)
    env.reset()
    xml = sim.model_xml(env)
    s0 = sim.sim_state(env)
    expert, rng, extra, obs = _start_expert(env, task, xml, s0, expert_seed_value)
    states, obs_l, next_l, actions, rewards = [], [], [], [], []
    first_success = None
    for t in range(spec.max_steps):
        state = sim.sim_state(env)
        action = np.clip(np.asarray(expert.act(), dtype=np.float64), -1.0, 1.0)
        raw, reward, _, _ = env.step(action)
        next_obs = sim.low_dim_obs(raw)
        success = sim.is_success(env)
        if first_success is not None and not success:
            break  # success stopped holding: end at the last sample where it held
        states.append(state)
        obs_l.append(obs)
        next_l.append(next_obs)
        actions.append(action)
        rewards.append(float(reward))
        obs = next_obs
        if success and first_success is None:
            first_success = t
        if first_success is not None and t - first_success >= extra:
            break
    info = {"expert_seed": expert_seed_value, "steps": len(actions), "first_success": first_success,
            "phase": getattr(expert.trackers[0].phase, "name", "done")}
    if first_success is None:
        return None, info
    demo = _recorded_demo(states, obs_l, next_l, actions, rewards, xml,
                          {"expert_seed": int(expert_seed_value), "source": "scripted",
                           "first_success_step": int(first_success)})
    return demo, info


def _recorded_demo(states, obs_l, next_l, actions, rewards, model_file: str, attrs: dict) -> Demo:
    """A Demo from per-step lists; ``done`` is 1 on the last sample only."""
    dones = np.zeros(len(actions), dtype=np.int64)
    dones[-1] = 1
    return Demo(actions=np.stack(actions), states=np.stack(states), obs=_stack(obs_l), next_obs=_stack(next_l),
                rewards=np.asarray(rewards, dtype=np.float64), dones=dones, model_file=model_file, attrs=attrs)


class ReplayMismatch(RuntimeError):
    """The expert rebuilt from a demo's ``expert_seed`` does not reproduce the recorded demo."""


def _eef_deviation(obs: dict[str, np.ndarray], reference: dict[str, np.ndarray]) -> float:
    keys = [k for k in obs if k.endswith("_eef_pos") and k in reference]
    return max((float(np.max(np.linalg.norm(obs[k] - reference[k], axis=-1))) for k in keys), default=0.0)


def record_interval(env, task: str, demo: Demo, start: int, end: int,
                    continuation_seed_value: int) -> tuple[Demo | None, dict]:
    """A new recording of frames ``[start, end)`` of a scripted demo (dataset expansion).

    The demo's expert is rebuilt from its scene, initial state and ``expert_seed`` attribute and
    replayed on ``env`` up to ``start``; every state and action must equal the recorded ones bit
    for bit, else :class:`ReplayMismatch` (the expert or the simulator changed since the demo was
    recorded). At ``start`` the generator the expert draws from (step noise, phase-start choices)
    is reseeded in place with ``continuation_seed_value``, and ``end - start`` samples are
    recorded from there: the first state is the demo's state at ``start`` exactly, what follows
    is a new realisation. What the expert drew when it was built (durations, via points, targets,
    its style) stays that of the source demo. The expert then runs on until the task's success
    check holds (at any step from ``start``) or ``max_steps``.

    Returns ``(Demo or None, info)``: None if the continuation never succeeds. ``info``: success,
    success_step, steps (env steps taken in all), max_eef_deviation_m (largest end-effector
    distance from the source demo over the interval).
    """
    spec = sim.task_spec(task)
    if "expert_seed" not in demo.attrs:
        raise ValueError(
            "re-recording an interval needs a scripted demo (attribute 'expert_seed'): the scripted "
            "expert must be rebuilt to reach the interval's start state; demos from another source "
            "(e.g. downloaded Robomimic human data) cannot be expanded this way")
    if not 0 <= start < end <= demo.num_samples:
        raise ValueError(f"interval [{start}, {end}) is not inside the demo's {demo.num_samples} samples")
    expert, rng, _, obs = _start_expert(env, task, demo.model_file, demo.states[0], int(demo.attrs["expert_seed"]))
    for t in range(start + 1):
        state = sim.sim_state(env)
        if not np.array_equal(state, demo.states[t]):
            same_shape = state.shape == demo.states[t].shape
            diff = float(np.max(np.abs(state - demo.states[t]))) if same_shape else float("nan")
            raise ReplayMismatch(
                f"rebuilt expert (expert_seed={int(demo.attrs['expert_seed'])}) leaves the recorded demo at step {t}: "
                f"state differs by up to {diff:.3g}; the expert or the simulator changed since it was recorded")
        if t == start:
            break
        action = np.clip(np.asarray(expert.act(), dtype=np.float64), -1.0, 1.0)
        if not np.array_equal(action, demo.actions[t]):
            raise ReplayMismatch(
                f"rebuilt expert (expert_seed={int(demo.attrs['expert_seed'])}) acts differently at step {t} "
                f"(up to {float(np.max(np.abs(action - demo.actions[t]))):.3g}); the expert or the simulator "
                "changed since the demo was recorded")
        raw, _, _, _ = env.step(action)
        obs = sim.low_dim_obs(raw)
    rng.bit_generator.state = np.random.default_rng(continuation_seed_value).bit_generator.state
    states, obs_l, next_l, actions, rewards = [], [], [], [], []
    success_step = None
    steps = start
    for t in range(start, spec.max_steps):
        action = np.clip(np.asarray(expert.act(), dtype=np.float64), -1.0, 1.0)
        if t < end:
            states.append(sim.sim_state(env))
            obs_l.append(obs)
            actions.append(action)
        raw, reward, _, _ = env.step(action)
        steps += 1
        obs = sim.low_dim_obs(raw)
        if t < end:
            next_l.append(obs)
            rewards.append(float(reward))
        if success_step is None and sim.is_success(env):
            success_step = t
        if success_step is not None and t >= end - 1:
            break
    new = _recorded_demo(states, obs_l, next_l, actions, rewards, demo.model_file,
                         {"source": "scripted", "source_expert_seed": int(demo.attrs["expert_seed"]),
                          "continuation_seed": int(continuation_seed_value)})
    deviation = _eef_deviation(new.obs, {k: v[start:end] for k, v in demo.obs.items()})
    info = {"success": success_step is not None, "success_step": success_step, "steps": steps,
            "max_eef_deviation_m": deviation}
    if success_step is None:
        return None, info
    new.attrs["continuation_success_step"] = int(success_step)
    return new, info


def generate_demos(task: str, n_demos: int, seed: int, *, max_attempts: int | None = None,
                   progress: bool = True) -> tuple[list[Demo], dict]:
    """Successful scripted demos of a task, deterministic for (task, seed).

    Returns the demos and stats ``{task, seed, attempts, successes, success_rate, mean_length,
    lengths}``.  RuntimeError if ``n_demos`` successes are not reached within ``max_attempts``
    (default ``3 * n_demos + 10``).
    """
    sim.task_spec(task)
    if n_demos < 0:
        raise ValueError("n_demos must be >= 0")
    if max_attempts is None:
        max_attempts = 3 * n_demos + 10
    from tqdm import tqdm

    env = sim.make_env(sim.env_args_for(task), seed=env_seed(task, seed))
    demos: list[Demo] = []
    attempts = 0
    bar = tqdm(total=n_demos, desc=f"scripted {task}", unit="demo", disable=not progress)
    try:
        while len(demos) < n_demos and attempts < max_attempts:
            demo, _ = record_demo(env, task, expert_seed(task, seed, attempts))
            attempts += 1
            if demo is not None:
                demo.attrs["attempt"] = attempts - 1
                demos.append(demo)
            bar.set_postfix(attempts=attempts, rate=f"{len(demos) / attempts:.0%}", refresh=False)
            bar.update(1 if demo is not None else 0)
    finally:
        bar.close()
        env.close()
    if len(demos) < n_demos:
        raise RuntimeError(
            f"scripted {task}: only {len(demos)} of {n_demos} successful demos in {attempts} attempts "
            f"(max_attempts={max_attempts}, seed={seed})")
    lengths = [d.num_samples for d in demos]
    stats = {
        "task": task,
        "seed": int(seed),
        "attempts": attempts,
        "successes": len(demos),
        "success_rate": (len(demos) / attempts) if attempts else 0.0,
        "mean_length": float(np.mean(lengths)) if lengths else 0.0,
        "lengths": lengths,
    }
    return demos, stats


def replay_check(demos: list[Demo], env_args: dict) -> dict:
    """Replay each demo's actions from its recorded initial state on one fresh environment.

    Every action is replayed (not only up to the first success), and at every step the replay is
    compared with the recording: the simulator state before each action with ``demo.states``,
    and the observation after it with each key of ``demo.next_obs`` the demo carries (none when
    it was read with ``obs_keys=()``). The failure taxonomy's phases (:mod:`tsdcore.phases`) are
    tracked along the way.

    Returns ``{"replayed", "succeeded", "replay_success_share", "failures", "reproduced",
    "per_demo"}``: ``failures`` lists the indices (in ``demos``) whose replay never reached
    success, ``reproduced`` counts the replays equal to their recording at every step, and
    ``per_demo`` holds one record per demo: ``success_step`` (first step at which the task
    succeeded, None if never), ``success_at_end``, ``first_mismatch`` (first step whose state
    or observation differs from the recording, None if none did) and the episode record of
    :meth:`tsdcore.phases.EpisodeTracker.outcome` (``phase``, ``phase_steps``, ...).
    """
    task = sim.task_of_env_args(env_args).name
    env = sim.make_env(env_args, seed=0)
    records = []
    try:
        for demo in demos:
            records.append(_replay_one(env, task, demo))
    finally:
        env.close()
    n = len(demos)
    failures = [i for i, record in enumerate(records) if record["success_step"] is None]
    return {
        "replayed": n,
        "succeeded": n - len(failures),
        "replay_success_share": (n - len(failures)) / n if n else 0.0,
        "failures": failures,
        "reproduced": sum(record["first_mismatch"] is None for record in records),
        "per_demo": records,
    }


def _replay_one(env, task: str, demo: Demo) -> dict:
    """One demo's replay record (see :func:`replay_check`)."""
    sim.restore(env, demo.model_file, demo.states[0])
    tracker = phases.EpisodeTracker(task, env)
    success_step = first_mismatch = None
    for t, action in enumerate(demo.actions):
        same = np.array_equal(sim.sim_state(env), demo.states[t])
        raw, _, _, _ = env.step(np.asarray(action))
        tracker.update(env)
        if demo.next_obs:
            obs = sim.low_dim_obs(raw)
            same = same and all(key in obs and np.array_equal(obs[key], demo.next_obs[key][t]) for key in demo.next_obs)
        if not same and first_mismatch is None:
            first_mismatch = t
        if success_step is None and sim.is_success(env):
            success_step = t + 1
    success_at_end = sim.is_success(env)
    return {"success_step": success_step, "success_at_end": success_at_end, "first_mismatch": first_mismatch,
            **tracker.outcome(success_at_end)}
