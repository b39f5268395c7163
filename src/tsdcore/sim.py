"""The one place that makes robosuite environments from Robomimic ``env_args``.

Used by the scripted expert, replay checks, dataset expansion and policy rollouts, so that a
demonstration file fully describes the simulator it came from.
"""

from __future__ import annotations

import copy
import logging
import os
import re
from dataclasses import dataclass

import numpy as np

CONTROL_HZ = 20
# robosuite's OSC_POSE delta actions map [-1, 1] to these set-point offsets per control step.
OSC_POSITION_SCALE_M = 0.05
OSC_ROTATION_SCALE_RAD = 0.5


@dataclass(frozen=True)
class TaskSpec:
    """A Robomimic task and the robosuite environment that implements it.

    Attributes
    ----------
    name : pipeline task id (also the Robomimic dataset folder name).
    env_name : robosuite environment class name.
    robots : robot models, one per arm.
    max_steps : rollout horizon in control steps (20 Hz).
    env_configuration : robosuite arm configuration for two-arm tasks.
    model_from_seed : the scene's MJCF itself is drawn from the seed (Lift samples its cube's
        size when the model is built), not only object placements and joint noise; an
        environment reused for another episode must then rebuild its model (a hard reset, about
        0.6 s) instead of a soft reset (a few ms). Can and Square are checked not to
        (tests/tsdcore/test_sim.py); the two unchecked tasks are assumed to.
    """

    name: str
    env_name: str
    robots: tuple[str, ...]
    max_steps: int
    env_configuration: str | None = None
    model_from_seed: bool = True

    @property
    def action_dim(self) -> int:
        """7 per arm: 3 position, 3 rotation (axis-angle) deltas and 1 gripper command."""
        return 7 * len(self.robots)

    @property
    def arm_prefixes(self) -> tuple[str, ...]:
        """Observation key prefixes of each arm: ``robot0_``, ``robot1_``..."""
        return tuple(f"robot{i}_" for i in range(len(self.robots)))


TASKS: dict[str, TaskSpec] = {
    "lift": TaskSpec("lift", "Lift", ("Panda",), 400),
    "can": TaskSpec("can", "PickPlaceCan", ("Panda",), 400, model_from_seed=False),
    "square": TaskSpec("square", "NutAssemblySquare", ("Panda",), 400, model_from_seed=False),
    "tool_hang": TaskSpec("tool_hang", "ToolHang", ("Panda",), 700),
    "transport": TaskSpec("transport", "TwoArmTransport", ("Panda", "Panda"), 700, "opposed"),
}
ENV_TO_TASK = {spec.env_name: spec for spec in TASKS.values()}


def task_spec(task: str) -> TaskSpec:
    """The TaskSpec of a task id; ValueError naming the allowed ids otherwise."""
    try:
        return TASKS[task]
    except KeyError:
        raise ValueError(f"unknown task {task!r}; known tasks: {sorted(TASKS)}") from None


def task_of_env_args(env_args: dict) -> TaskSpec:
    """The TaskSpec whose robosuite environment ``env_args['env_name']`` names."""
    name = env_args.get("env_name")
    if name not in ENV_TO_TASK:
        raise ValueError(f"env_args names environment {name!r}; supported: {sorted(ENV_TO_TASK)}")
    return ENV_TO_TASK[name]


def _quiet_robosuite() -> None:
    # robosuite logs a macro-file warning and one line per pruned controller part at import.
    logging.getLogger("robosuite_logs").setLevel(logging.ERROR)
    os.environ.setdefault("MUJOCO_GL", "egl")


def basic_controller_config() -> dict:
    """robosuite 1.5's BASIC composite controller, OSC_POSE delta arm, reduced to the arm part."""
    _quiet_robosuite()
    from robosuite.controllers import load_composite_controller_config

    full = load_composite_controller_config(controller="BASIC")
    return {"type": full["type"], "body_parts": {"right": full["body_parts"]["right"]}}


def convert_legacy_controller(controller: dict) -> dict:
    """Convert a robosuite 1.4 part controller config (v1.4.1 datasets) to a 1.5 composite one.

    robosuite 1.4 stored one arm controller (``{"type": "OSC_POSE", "kp": ...}``); 1.5 expects
    ``{"type": "BASIC", "body_parts": {"right": {..., "gripper": {...}}}}``. 1.4 controllers took
    deltas in the world frame, which is the robot base frame of robosuite 1.5's Panda scenes.
    """
    if "body_parts" in controller:
        return copy.deepcopy(controller)
    part = copy.deepcopy(controller)
    part.setdefault("gripper", {"type": "GRIP"})
    part.setdefault("input_ref_frame", "world")
    if "control_delta" in part:
        part["input_type"] = "delta" if part.pop("control_delta") else "absolute"
    part.pop("interpolation", None)
    return {"type": "BASIC", "body_parts": {"right": part}}


def env_args_for(task: str) -> dict:
    """Robomimic-style ``env_args`` for a task on robosuite 1.5 (low-dim observations, 20 Hz)."""
    import robosuite

    spec = task_spec(task)
    kwargs = {
        "robots": list(spec.robots),
        "controller_configs": basic_controller_config(),
        "has_renderer": False,
        "has_offscreen_renderer": False,
        "use_camera_obs": False,
        "use_object_obs": True,
        "ignore_done": True,
        "reward_shaping": False,
        "control_freq": CONTROL_HZ,
        "lite_physics": True,
    }
    if spec.env_configuration:
        kwargs["env_configuration"] = spec.env_configuration
    return {"env_name": spec.env_name, "env_version": robosuite.__version__, "type": 1, "env_kwargs": kwargs}


def make_env(env_args: dict, *, seed: int | None = None, render: bool = False):
    """A robosuite environment as ``env_args`` describes it.

    Parameters
    ----------
    env_args : robomimic env_args (``env_name``, ``env_kwargs``); 1.4-style controller configs
        are converted.
    seed : seed of the environment's initial-state randomisation (object placement, joint noise).
    render : enable the offscreen renderer (for videos).
    """
    _quiet_robosuite()
    import robosuite

    task_of_env_args(env_args)
    kwargs = copy.deepcopy(env_args.get("env_kwargs", {}))
    controller = kwargs.pop("controller_configs", None) or basic_controller_config()
    kwargs["controller_configs"] = convert_legacy_controller(controller)
    if render:
        kwargs.update(has_offscreen_renderer=True, use_camera_obs=False)
    return robosuite.make(env_args["env_name"], seed=seed, **kwargs)


def reset_to_seed(env, seed: int) -> dict:
    """Reset ``env`` to the initial state that ``seed`` defines; return robosuite's observation.

    The environment's random generator (shared with its placement samplers) is set to
    ``numpy.random.default_rng(seed)``'s state, then the environment resets: softly (the
    simulator only) when the task's model does not depend on the seed, else with a rebuilt
    model. The state depends on ``seed`` alone, not on the environment's past episodes, so one
    environment serves many episodes without the cost of ``make_env``. The observation is complete:
    robosuite's own reset returns the object-to-hand observables of Can, Square and Tool Hang as
    zeros.
    """
    env.rng.bit_generator.state = np.random.default_rng(int(seed)).bit_generator.state
    env.hard_reset = ENV_TO_TASK[type(env).__name__].model_from_seed
    env.reset()
    # reset's own pass leaves the relational observables (object-to-eef pose) at zero; a forced
    # update, their cache filled, returns what a demo's first frame records (see restore)
    return env._get_observations(force_update=True)


def object_layout(env) -> list[tuple[str, int]]:
    """``(observable, size)`` of each part of the ``object`` observation (robosuite's
    ``object-state``), in the order robosuite concatenates them: its active and enabled
    observables of modality ``object`` (sizes read from a reset of ``env``)."""
    raw = env.reset()
    parts = [(name, int(np.asarray(raw[name]).size)) for name, observable in env._observables.items()
             if observable.modality == "object" and observable.is_enabled() and observable.is_active()]
    if sum(size for _, size in parts) != np.asarray(raw["object-state"]).size:
        raise RuntimeError(f"{type(env).__name__}: object-state is not the concatenation of {[n for n, _ in parts]}")
    return parts


def object_layout_for(env_args: dict) -> list[tuple[str, int]]:
    """:func:`object_layout` of the environment ``env_args`` describes (built once, then closed)."""
    env = make_env(env_args, seed=0)
    try:
        return object_layout(env)
    finally:
        env.close()


def low_dim_obs(raw: dict) -> dict[str, np.ndarray]:
    """Robomimic's low-dim observation dict from a robosuite one.

    ``object-state`` becomes ``object``; every per-arm key (``robot0_eef_pos``, ...) is kept,
    except the concatenated ``robotN_proprio-state``.
    """
    obs = {"object": np.asarray(raw["object-state"], dtype=np.float64)}
    for key, value in raw.items():
        if key.startswith("robot") and not key.endswith("proprio-state"):
            obs[key] = np.asarray(value, dtype=np.float64)
    return obs


def sim_state(env) -> np.ndarray:
    """The flattened MuJoCo state (time, qpos, qvel, ...) of the environment."""
    return np.asarray(env.sim.get_state().flatten(), dtype=np.float64)


def model_xml(env) -> str:
    """The MJCF XML of the environment's current scene, as recorded in a demo's ``model_file``.

    Paths to robosuite's meshes and textures are written relative to the robosuite package
    (:func:`portable_asset_paths`), so a demo file has the same bytes wherever the clone and its
    venv live; :func:`restore` resolves them against the robosuite that runs.
    """
    return portable_asset_paths(env.sim.model.get_xml())


# Everything up to the last ``/robosuite/`` of an absolute asset path: the install location.
_ROBOSUITE_INSTALL = re.compile(r'file="/[^"]*/robosuite/')


def portable_asset_paths(xml: str) -> str:
    """``file="/any/venv/.../robosuite/models/assets/x.stl"`` -> ``file="robosuite/models/assets/x.stl"``.

    The form robosuite's ``edit_model_xml`` (called by :func:`restore`) re-resolves: it replaces
    everything up to the last ``robosuite`` path component by the running package's folder.
    """
    return _ROBOSUITE_INSTALL.sub('file="robosuite/', xml)


def restore(env, model_file: str, state: np.ndarray) -> dict[str, np.ndarray]:
    """Load a recorded scene and state; return the low-dim observation there.

    The scripted expert starts every demo through this same path, so a replay of its actions
    from the recorded initial state reproduces the demo step for step.
    """
    env.reset()
    # edit_model_xml points the relative (or foreign) asset paths at this robosuite install
    xml = env.edit_model_xml(model_file)
    check_scene_files(xml)
    env.reset_from_xml_string(xml)
    env.sim.reset()
    env.sim.set_state_from_flattened(np.asarray(state))
    env.sim.forward()
    # robosuite computes relational observables (object-to-eef) from a cache that the first
    # forced update fills; the second pass returns what env.step would have returned.
    env._get_observations(force_update=True)
    return low_dim_obs(env._get_observations(force_update=True))


def check_scene_files(xml: str, assets_root: str | None = None) -> None:
    """Refuse a scene XML (a demo's ``model_file``) that names files outside robosuite's package.

    MuJoCo reads every file an MJCF names (``<include>``, meshes, textures, height fields): a
    crafted ``model_file`` could make it read any file. Recorded scenes only use robosuite's
    own assets, which ``edit_model_xml`` maps into the installed package. Every ``file*``
    attribute, resolved as MuJoCo does for a model given as a string (``<compiler>``'s
    ``meshdir``/``texturedir``/``assetdir``, then the working directory), must lie inside
    ``assets_root`` (default: that package). ValueError naming the element and path otherwise.
    """
    import xml.etree.ElementTree as ET

    if assets_root is None:
        import robosuite

        assets_root = os.path.dirname(robosuite.__file__)
    root = os.path.realpath(assets_root)
    try:
        tree = ET.fromstring(xml)
    except ET.ParseError as err:
        raise ValueError(f"model_file: not valid XML ({err})") from None
    dirs: dict[str, str] = {}
    for compiler in tree.iter("compiler"):
        dirs.update({k: v for k, v in compiler.attrib.items() if k in ("meshdir", "texturedir", "assetdir")})
    for element in tree.iter():
        for name, value in element.attrib.items():
            if not name.startswith("file"):
                continue
            kind = "texturedir" if element.tag == "texture" else "meshdir" if element.tag in ("mesh", "hfield", "skin") else None
            base = dirs.get(kind, dirs.get("assetdir", "")) if kind else ""
            real = os.path.realpath(os.path.join(os.getcwd(), base, value))
            if os.path.commonpath([real, root]) != root:
                raise ValueError(f"model_file: <{element.tag} {name}={value!r}> names a file outside robosuite's "
                                 f"package {root}; a recorded scene may only use robosuite's own assets")


def is_success(env) -> bool:
    """The environment's own success check."""
    return bool(env._check_success())
