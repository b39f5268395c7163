"""Camera images of robosuite scenes, rendered offscreen on a CPU or a GPU.

One :class:`CameraRenderer` renders the scene an environment holds now, from any of its cameras,
as upright uint8 RGB images (rows top to bottom, as a person sees the picture; robosuite's own
camera observations are upside down unless its macro says otherwise). The same renderer makes a
dataset's images from recorded states (:func:`render_states`) and an image policy's observations
in a rollout, so that training and evaluation see pixels made by the same code.

What a policy needs is the geometry, not the look: the renderer turns off what costs most on a
software renderer (MSAA, the shadow map, reflections) and sizes the offscreen buffer to the
image. On MuJoCo's EGL backend with Mesa's software renderer that cuts an 84 x 84 frame from
about 140 ms to about 20 ms (``benchmarks/camera_rendering.py`` prints it for this machine).
Rendering is deterministic: the same state gives the same bytes.

The backend is MuJoCo's (``MUJOCO_GL``: ``egl`` by default here, ``osmesa`` where EGL is absent).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Iterable

import numpy as np

CAMERAS = ("agentview", "robot0_eye_in_hand")
DEFAULT_IMAGE_SIZE = 84  # pixels, square, as Robomimic's image datasets


def image_key(camera: str) -> str:
    """The observation key of a camera's images (Robomimic's ``obs/<camera>_image``)."""
    return f"{camera}_image"


def camera_of_key(key: str) -> str | None:
    """The camera an observation key holds images of, or None for a low-dim key."""
    return key[: -len("_image")] if key.endswith("_image") else None


@dataclass(frozen=True)
class CameraSettings:
    """Which cameras, at what size.

    cameras : robosuite camera names (``agentview``, ``robot0_eye_in_hand``, ...).
    size : image height and width (pixels).
    """

    cameras: tuple[str, ...] = CAMERAS
    size: int = DEFAULT_IMAGE_SIZE

    def __post_init__(self):
        if not self.cameras:
            raise ValueError("cameras: name at least one camera")
        if len(set(self.cameras)) != len(self.cameras):
            raise ValueError(f"cameras: {list(self.cameras)} names a camera twice")
        if not 8 <= int(self.size) <= 1024:
            raise ValueError(f"image size must be in [8, 1024] pixels, got {self.size}")

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(image_key(c) for c in self.cameras)


class CameraRenderer:
    """Offscreen renderer of one environment's cameras, reused across scenes.

    The GL context is made once; a MuJoCo render context (slow to make on a software renderer: it
    uploads the scene's textures) is made per model (a restored demo's scene, a hard reset, each
    of several environments) and kept while the model is in use.

    Parameters
    ----------
    settings : the cameras and image size.
    max_scenes : render contexts kept at once, one per model, each holding the scene's textures
        and buffers: 1 where one scene is rendered after another, the
        number of environments where rollouts in lockstep render one after another; the least
        recently used goes first (with it the renderer's reference to its model).
    """

    def __init__(self, settings: CameraSettings = CameraSettings(), max_scenes: int = 1):
        os.environ.setdefault("MUJOCO_GL", "egl")
        import mujoco

        self._mujoco = mujoco
        self.settings = settings
        size = int(settings.size)
        self._gl = mujoco.GLContext(size, size)
        self._gl.make_current()
        self._context = self._scene = None
        self._option = mujoco.MjvOption()
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._rect = mujoco.MjrRect(0, 0, size, size)
        self._ids: dict[str, int] = {}
        self._bound: dict[int, tuple] = {}  # id(model) -> (model, context, scene, camera ids)
        self.max_scenes = int(max_scenes)

    def _bind(self, model) -> None:
        """Make the render context of ``model`` (a ``mujoco.MjModel``) current, creating it if new."""
        mujoco = self._mujoco
        self._gl.make_current()
        key = id(model)
        if key in self._bound:
            self._bound[key] = self._bound.pop(key)  # most recently used last
        else:
            while len(self._bound) >= self.max_scenes:
                self._bound.pop(next(iter(self._bound)))[1].free()
            scene, ids = self._make_scene(model)  # first: an unknown camera leaves no context behind
            self._bound[key] = (model, self._make_context(model), scene, ids)
        _, self._context, self._scene, self._ids = self._bound[key]
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._context)

    def _make_context(self, model):
        mujoco = self._mujoco
        quality, buffer = model.vis.quality, model.vis.global_
        saved = (quality.offsamples, quality.shadowsize, buffer.offwidth, buffer.offheight)
        size = int(self.settings.size)
        # the render context reads these when it is made: no MSAA, no shadow map, a buffer the
        # size of the image; the model's own values are put back for any other renderer
        quality.offsamples, quality.shadowsize, buffer.offwidth, buffer.offheight = 0, 0, size, size
        try:
            return mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100.value)
        finally:
            quality.offsamples, quality.shadowsize, buffer.offwidth, buffer.offheight = saved

    def _make_scene(self, model):
        mujoco = self._mujoco
        scene = mujoco.MjvScene(model, maxgeom=10_000)
        scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        ids = {}
        for camera in self.settings.cameras:
            camera_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
            if camera_id < 0:
                names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(model.ncam)]
                raise ValueError(f"the scene has no camera {camera!r} (has: {', '.join(names)})")
            ids[camera] = camera_id
        return scene, ids

    def render(self, env) -> dict[str, np.ndarray]:
        """``{image key: (size, size, 3) uint8}`` of the scene ``env`` holds now.

        The positions of the current ``qpos`` are computed first (kinematics, centres of mass,
        cameras: fields the next physics step recomputes anyway), so an image shows the state
        itself, after a step as after a restored state.
        """
        mujoco = self._mujoco
        model, data = env.sim.model._model, env.sim.data._data
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_camlight(model, data)
        self._bind(model)
        size = int(self.settings.size)
        images = {}
        for camera, camera_id in self._ids.items():
            self._camera.fixedcamid = camera_id
            mujoco.mjv_updateScene(model, data, self._option, None, self._camera,
                                   mujoco.mjtCatBit.mjCAT_ALL.value, self._scene)
            mujoco.mjr_render(self._rect, self._scene, self._context)
            pixels = np.empty((size, size, 3), dtype=np.uint8)
            mujoco.mjr_readPixels(pixels, None, self._rect, self._context)
            images[image_key(camera)] = pixels[::-1].copy()  # OpenGL's rows run bottom to top
        return images

    def close(self) -> None:
        if self._gl is not None:
            self._gl.make_current()
            for _, context, _, _ in self._bound.values():
                context.free()
            self._bound.clear()
            self._gl.free()
            self._gl = None

    def __enter__(self) -> "CameraRenderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def render_states(env, renderer: CameraRenderer, model_file: str, states: np.ndarray,
                  last_action: np.ndarray | None = None) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Every camera's image at every recorded state of one demo, and after every action.

    The demo's scene (``model_file``) is loaded once (:func:`tsdcore.sim.restore`), then each
    flattened MuJoCo state is set and rendered. Returns ``(obs, next_obs)``, each ``{image key:
    (T, size, size, 3) uint8}``: ``obs`` at each state, ``next_obs`` after each action, which is
    the next state's image; after the last one, the simulator steps ``last_action`` from the last
    state (without it, ``next_obs`` is None).
    """
    from tsdcore import sim

    states = np.asarray(states)
    sim.restore(env, model_file, states[0])
    size = int(renderer.settings.size)
    obs = {key: np.empty((len(states), size, size, 3), dtype=np.uint8) for key in renderer.settings.keys}
    for t, state in enumerate(states):
        env.sim.set_state_from_flattened(state)
        for key, image in renderer.render(env).items():
            obs[key][t] = image
    if last_action is None:
        return obs, None
    env.step(np.asarray(last_action, dtype=np.float64))
    final = renderer.render(env)
    return obs, {key: np.concatenate([images[1:], final[key][None]]) for key, images in obs.items()}


def render_demos(demos: Iterable[tuple[str, str, np.ndarray, np.ndarray]], env_args: dict,
                 settings: CameraSettings, progress=None):
    """Yield ``(name, obs images, next_obs images)`` (:func:`render_states`) for each ``(name,
    model_file, states, last action)`` of ``demos``, in one environment and one renderer."""
    from tsdcore import sim

    env = sim.make_env(env_args, seed=0)
    try:
        with CameraRenderer(settings) as renderer:
            for name, model_file, states, last_action in demos:
                yield (name, *render_states(env, renderer, model_file, states, last_action))
                if progress is not None:
                    progress(name, len(states))
    finally:
        env.close()
