"""Frames of ganglion's robots through MuJoCo's own renderer (``pip install './python[mujoco]'``).

MuJoCo is only the painter here: the state comes from ganglion's rapier simulation, is set
into an ``MjData`` as qpos and qvel, ``mj_forward`` places the bodies, and
``mujoco.Renderer`` draws them offscreen. Training never touches MuJoCo.

``mujoco.Renderer`` defaults to GLFW, which needs a display. When ``MUJOCO_GL`` is unset,
ganglion sets it to ``egl`` (Debian: ``libegl1 libegl-mesa0 libgl1-mesa-dri``) or, without
libEGL, ``osmesa`` (``libosmesa6``), before MuJoCo is imported; if MuJoCo was imported first
and picked GLFW without a display, the renderer is given the EGL or OSMesa context instead.
"""

from __future__ import annotations

import ctypes.util
import os
from typing import Any

import numpy as np

_INSTALL = "pip install './python[mujoco]' (MuJoCo 4.0.1 and PyOpenGL; imageio-ffmpeg for videos)"


def _headless_backend() -> str:
    return "egl" if ctypes.util.find_library("EGL") else "osmesa"


def mujoco():
    """The ``mujoco`` module, with an offscreen GL backend chosen when ``MUJOCO_GL`` is unset."""
    chosen = "MUJOCO_GL" not in os.environ
    if chosen:
        os.environ["MUJOCO_GL"] = _headless_backend()
    try:
        import mujoco as mj
    except ImportError as e:
        raise ImportError(f"rendering needs MuJoCo: {_INSTALL} ({e})") from e
    from mujoco.rendering.classic import gl_context

    picked = getattr(gl_context, "_MUJOCO_GL", "")
    if picked in ("", "glfw") and not os.environ.get("DISPLAY"):
        # MuJoCo was imported before MUJOCO_GL was set: hand the renderer an offscreen context.
        backend = os.environ["MUJOCO_GL"] if os.environ["MUJOCO_GL"] in ("egl", "osmesa") else _headless_backend()
        try:
            if backend == "egl":
                from mujoco.egl import GLContext
            else:
                from mujoco.osmesa import GLContext
        except ImportError as e:
            raise ImportError(f"MUJOCO_GL={backend} needs its system library ({e}); on Debian: "
                              "apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri, or libosmesa6") from e
        gl_context.GLContext = GLContext
    return mj


class MujocoView:
    """Draws one ganglion env's current state with MuJoCo: ``frame()`` is an RGB uint8 array
    of shape (height, width, 3). A camera follows the robot's root; pr2's target site is moved
    to the episode's target."""

    def __init__(self, native: Any, width: int = 480, height: int = 360):
        mj = mujoco()
        self._mj = mj
        self._native = native
        self.model = mj.MjModel.from_xml_string(native.mjcf)
        self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, width)
        self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, height)
        self.data = mj.MjData(self.model)
        try:
            self._renderer = mj.Renderer(self.model, height, width)
        except Exception as e:  # the GL backend's own error names the missing library
            raise ImportError(f"MuJoCo's renderer cannot start (MUJOCO_GL={os.environ.get('MUJOCO_GL')}): {e}. "
                              "On Debian: apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri, or libosmesa6") from e
        self.camera = mj.MjvCamera()
        mj.mjv_defaultFreeCamera(self.model, self.camera)
        free = self.model.njnt > 0 and self.model.jnt_type[0] == mj.mjtJoint.mjJNT_FREE
        planar = self.model.njnt > 0 and self.model.jnt_bodyid[0] != 0 and not free
        # Follow the first body with joints (the root of a walking robot); arms keep the
        # default camera on the whole model.
        self._follow = int(self.model.jnt_bodyid[0]) if (free or planar) else None
        if self._follow is not None:
            # The floor plane makes the model's extent huge: frame the robot's own bodies.
            mj.mj_forward(self.model, self.data)
            spread = float(np.ptp(self.data.xpos[1:], axis=0).max()) if self.model.nbody > 1 else 1.0
            self.camera.distance = max(2.5, 2.5 * spread)
            self.camera.elevation = -20.0
            self.camera.azimuth = 90.0
        self._target_site = None
        sid = mj.mj_name2id(self.model, mj.mjtObj.mjOBJ_SITE, "target")
        if sid >= 0 and self.model.site_bodyid[sid] == 0:
            self._target_site = sid

    def sync(self) -> None:
        """Copies ganglion's state into MuJoCo's and runs ``mj_forward``."""
        qpos, qvel = self._native.mujoco_state()
        self.data.qpos[:] = qpos
        self.data.qvel[:] = qvel
        target = self._native.target
        if self._target_site is not None and target is not None:
            self.model.site_pos[self._target_site] = target
        self._mj.mj_forward(self.model, self.data)

    def frame(self) -> np.ndarray:
        self.sync()
        if self._follow is not None:
            self.camera.lookat[:] = self.data.xpos[self._follow]
        self._renderer.update_scene(self.data, camera=self.camera)
        return self._renderer.render().copy()

    def close(self) -> None:
        self._renderer.close()


def render_episode(checkpoint: str | os.PathLike, path: str | os.PathLike, seed: int = 0,
                   max_steps: int | None = None, width: int = 480, height: int = 360,
                   fps: int | None = None) -> dict:
    """Runs one episode of a trained checkpoint (deterministic actions, the episode of
    ``seed``) and writes its frames to ``path`` (an .mp4 through imageio-ffmpeg, or .png for the
    last frame alone). Returns ``{"return", "steps", "frames", "path"}``."""
    from ganglion.envs import make
    from ganglion.policy import Policy

    policy = Policy.load(checkpoint)
    env = make(policy.env, obs=policy.obs_set, robot=policy.robot, render_mode="rgb_array",
               width=width, height=height)
    obs, _ = env.reset(seed=seed)
    frames = [env.render()]
    total, steps, done = 0.0, 0, False
    limit = max_steps if max_steps is not None else env.unwrapped.native.max_steps
    while not done and steps < limit:
        obs, r, term, trunc, _ = env.step(policy.act(obs))
        total += r
        steps += 1
        done = term or trunc
        frames.append(env.render())
    env.close()
    path = os.fspath(path)
    if path.endswith(".png"):
        _write_png(path, frames[-1])
    else:
        try:
            import imageio.v2 as imageio
        except ImportError as e:
            raise ImportError(f"writing {path} needs imageio and imageio-ffmpeg: {_INSTALL}") from e
        rate = fps if fps is not None else max(1, round(1.0 / env.unwrapped.native.dt))
        imageio.mimwrite(path, frames, fps=rate, macro_block_size=1)
    return {"return": total, "steps": steps, "frames": len(frames), "path": path}


def _write_png(path: str, frame: np.ndarray) -> None:
    """One RGB frame as a PNG, with the standard library alone."""
    import struct
    import zlib

    h, w, _ = frame.shape
    raw = b"".join(b"\x00" + frame[y].tobytes() for y in range(h))

    def chunk(tag: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + tag + body + struct.pack(">I", zlib.crc32(tag + body) & 0xFFFFFFFF)

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b"")
    with open(path, "wb") as f:
        f.write(png)
