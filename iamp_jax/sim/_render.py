"""Offscreen frames of a ``Scene`` and GIF writing (docs/design.md §8, offscreen rendering).

MuJoCo picks its OpenGL backend from ``MUJOCO_GL`` when ``mujoco`` is imported, and
PyOpenGL its platform from ``PYOPENGL_PLATFORM`` when it is first imported. Here the
backend is chosen at the first render instead: ``MUJOCO_GL`` if it is set, else EGL, then
OSMesa. Each is tried by rendering a tiny model, and the first that works is kept for the
process. When none works, ``OffscreenUnavailable`` says how to get one (for instance
``apt-get install -y libosmesa6`` and ``MUJOCO_GL=osmesa PYOPENGL_PLATFORM=osmesa``), so
that a caller can skip only the video: ``offscreen_backend()`` returns None then.
"""

from __future__ import annotations

import importlib
import os
import sys
import threading
from pathlib import Path

import mujoco
import numpy as np

__all__ = [
    "OffscreenUnavailable",
    "offscreen_backend",
    "check_offscreen",
    "SceneRenderer",
    "write_gif",
]

_CANDIDATES = ("egl", "osmesa")
_LOCK = threading.Lock()
_CHOICE: dict = {}
"""The probe's outcome: {"backend": name, "cls": GLContext class} or {"error": message}."""

_TINY = (
    "<mujoco><worldbody><light pos='0 0 1'/><geom type='sphere' size='.1'/></worldbody></mujoco>"
)


class OffscreenUnavailable(RuntimeError):
    """No offscreen OpenGL backend works in this process (the message says how to get one)."""


def _gl_module():
    try:
        return importlib.import_module("mujoco.rendering.classic.gl_context")
    except ImportError:  # older mujoco layouts
        return importlib.import_module("mujoco.gl_context")


def _context_class(glc, backend: str):
    """The GLContext class of ``backend`` (imports ``mujoco.<backend>``)."""
    if backend == getattr(glc, "_MUJOCO_GL", None) and getattr(glc, "GLContext", None):
        return glc.GLContext
    if backend not in _CANDIDATES:
        raise RuntimeError(
            f"MUJOCO_GL={backend!r} must be set before mujoco is imported to take effect"
        )
    platform = os.environ.get("PYOPENGL_PLATFORM")
    if platform and platform.lower() != backend:
        raise RuntimeError(f"PYOPENGL_PLATFORM={platform!r} is set, which rules out {backend}")
    bound = "OpenGL.platform" in sys.modules
    if not platform:
        os.environ["PYOPENGL_PLATFORM"] = backend
    try:
        return importlib.import_module(f"mujoco.{backend}").GLContext
    except Exception:
        if not platform and not bound and "OpenGL.platform" not in sys.modules:
            os.environ.pop("PYOPENGL_PLATFORM", None)  # leave the next candidate free
        raise


def _renderer(model, height: int, width: int, cls):
    """``mujoco.Renderer`` on a GLContext of class cls."""
    glc = _gl_module()
    with _LOCK:
        saved = getattr(glc, "GLContext", None)
        glc.GLContext = cls
        try:
            return mujoco.Renderer(model, height, width)
        finally:
            glc.GLContext = saved


def _probe() -> dict:
    if _CHOICE:
        return _CHOICE
    glc = _gl_module()
    wanted = os.environ.get("MUJOCO_GL", "").strip().lower()
    reasons = []
    for backend in (wanted,) if wanted else _CANDIDATES:
        try:
            cls = _context_class(glc, backend)
            r = _renderer(mujoco.MjModel.from_xml_string(_TINY), 8, 8, cls)
            try:
                r.render()
            finally:
                r.close()
        except Exception as e:  # any failure of this backend: try the next
            reasons.append(f"{backend}: {type(e).__name__}: {str(e).strip()[:200]}")
            continue
        _CHOICE.update(backend=backend, cls=cls)
        return _CHOICE
    tried = "; ".join(reasons)
    _CHOICE["error"] = (
        f"no offscreen OpenGL backend works in this process ({tried}). To render, install "
        "OSMesa (apt-get install -y libosmesa6) and start Python with MUJOCO_GL=osmesa "
        "PYOPENGL_PLATFORM=osmesa, or on a machine with a GPU driver use MUJOCO_GL=egl "
        "(libegl1). Everything except the video works without a backend."
    )
    return _CHOICE


def offscreen_backend() -> str | None:
    """Name of the working offscreen backend (``"egl"``, ``"osmesa"``, or the one in
    ``MUJOCO_GL``), or None when there is none (``check_offscreen`` says why)."""
    return _probe().get("backend")


def check_offscreen() -> str:
    """The working offscreen backend's name.

    Raises:
      OffscreenUnavailable: with the reasons and how to install a backend.
    """
    choice = _probe()
    if "error" in choice:
        raise OffscreenUnavailable(choice["error"])
    return choice["backend"]


class SceneRenderer:
    """Offscreen frames of a scene from one of its fixed cameras.

    Use it as a context manager, or call ``close()`` (the GL context must be freed before
    the interpreter exits)::

        with scene.renderer(240, 320) as r:
            frames = [r.render() for _ in range(n)]

    Args:
      scene: an ``iamp_jax.sim.Scene``.
      height: frame height, pixels (at most 960).
      width: frame width, pixels (at most 1280).
      camera: ``"table"`` (from the robot's right, looking at the table) or ``"top"``.

    Raises:
      OffscreenUnavailable: when no offscreen backend works (see ``check_offscreen``).
    """

    def __init__(self, scene, height: int = 240, width: int = 320, camera: str = "table"):
        m = scene.model
        if not (0 < height <= m.vis.global_.offheight and 0 < width <= m.vis.global_.offwidth):
            raise ValueError(
                f"frame size must be within {m.vis.global_.offheight} x "
                f"{m.vis.global_.offwidth} pixels (height x width), got {height} x {width}."
            )
        if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
            names = [m.camera(i).name for i in range(m.ncam)]
            raise ValueError(f"unknown camera {camera!r}; the scene has {names}.")
        check_offscreen()
        self.scene = scene
        self.camera = camera
        self._r = _renderer(m, height, width, _CHOICE["cls"])

    def render(self, markers=()) -> np.ndarray:
        """(H, W, 3) uint8 RGB frame of the scene's current state.

        Args:
          markers: spheres drawn into this frame only (not part of the model, no
            contacts): ``(position (3,) m, radius m, rgba (4,) in [0, 1])`` each, e.g. the
            predicted person or the robot's committed track. Past the scene's free
            visual slots the rest are left out.

        Raises:
          ValueError: a marker of another shape, with a non-finite position, or a radius
            that is not positive.
        """
        if self._r is None:
            raise ValueError("this SceneRenderer is closed; open a new one with scene.renderer().")
        self.scene._fresh()
        self._r.update_scene(self.scene.data, camera=self.camera)
        scn = self._r.scene
        for pos, radius, rgba in markers:
            pos, rgba = np.asarray(pos, np.float64), np.asarray(rgba, np.float64)
            if pos.shape != (3,) or rgba.shape != (4,) or not np.all(np.isfinite(pos)):
                raise ValueError(
                    f"a marker is (position (3,) finite, radius, rgba (4,)); got position "
                    f"{pos.shape} {pos.tolist()} and rgba {rgba.shape}."
                )
            if not radius > 0:
                raise ValueError(f"a marker's radius must be > 0 (m), got {radius}.")
            if scn.ngeom >= scn.maxgeom:
                break
            mujoco.mjv_initGeom(
                scn.geoms[scn.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE,
                np.array([radius, 0.0, 0.0]), pos, np.eye(3).ravel(),
                rgba.astype(np.float32),
            )  # fmt: skip
            scn.ngeom += 1
        return np.array(self._r.render(), dtype=np.uint8)

    def close(self) -> None:
        """Free the GL context (idempotent)."""
        if self._r is not None:
            self._r.close()
            self._r = None

    def __enter__(self) -> SceneRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def write_gif(frames, path, fps: float = 10.0) -> Path:
    """Write frames as a looping GIF with Pillow.

    Args:
      frames: sequence (or (T, H, W, 3) array) of (H, W, 3) uint8 RGB frames.
      path: the .gif file to write (folders are created).
      fps: frames per second (GIF stores delays in 10 ms steps).

    Returns:
      The path written.
    """
    try:
        from PIL import Image
    except ImportError:
        raise ValueError("write_gif needs Pillow: pip install pillow.") from None
    frames = [np.asarray(f) for f in frames]
    if not frames:
        raise ValueError("write_gif needs at least one frame.")
    shape = frames[0].shape
    for f in frames:
        if f.shape != shape or f.ndim != 3 or f.shape[2] != 3 or f.dtype != np.uint8:
            raise ValueError(
                f"frames must all be (H, W, 3) uint8 RGB of one size; got {f.shape} {f.dtype} "
                f"after {shape}."
            )
    if not fps > 0:
        raise ValueError(f"fps must be > 0, got {fps}.")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(f) for f in frames]
    images[0].save(
        path,
        save_all=True,
        append_images=images[1:],
        duration=max(10, int(round(1000.0 / fps))),
        loop=0,
    )
    return path
