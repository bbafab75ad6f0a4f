"""Headless pyrender: the one place that sets up offscreen EGL rendering.

Import ``pyrender`` through :func:`pyrender_module` (or import this module before pyrender):
it sets ``PYOPENGL_PLATFORM=egl`` before OpenGL is first imported and restores ``np.infty``,
which pyrender 0.1.45 still uses and numpy 2 removed.

One ``OffscreenRenderer`` lives for the whole process and is resized per call
(:func:`get_renderer`): creating a GL context costs far more than a render, and tearing one down
early breaks the others (see ``get_renderer``); :func:`release_renderers` frees it at exit.

Conventions: OpenCV camera frame (x right, y down, z forward) versus OpenGL/pyrender camera frame
(x right, y up, z backward). A pose is a 4x4 camera -> parent transform; the two differ by a flip
of the y and z axes on the camera side: ``T_gl = T_cv @ diag(1, -1, -1, 1)``.

Pixel convention: OpenCV's K puts integer pixel coordinates at pixel centres (the top-left pixel's
centre is (0, 0)); OpenGL's window coordinates put pixel centres at half-integers. A pyrender
``IntrinsicsCamera`` must therefore get ``cx + 0.5, cy + 0.5`` for an OpenCV K
(:func:`intrinsics_camera`); the test suite checks this by rendering a square at a known place.

Depth: pyrender returns metres along the camera's optical axis (OpenCV z), and 0 where no surface
was hit (the background).
"""

from __future__ import annotations

import atexit
import contextlib
import os
import threading
from types import ModuleType

import numpy as np

# Before anything imports OpenGL: pyrender picks its platform from this variable at import time.
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
if not hasattr(np, "infty"):
    np.infty = np.inf  # pyrender 0.1.45 uses np.infty, removed in numpy 2

import pyrender  # must follow the environment set-up above

CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])
DEFAULT_ZNEAR_M = 0.05
DEFAULT_ZFAR_M = 1000.0

_renderer: pyrender.OffscreenRenderer | None = None


def pyrender_module() -> ModuleType:
    """The ``pyrender`` module, imported with the headless set-up above."""
    return pyrender


def get_renderer(width: int, height: int) -> pyrender.OffscreenRenderer:
    """The process-wide offscreen renderer, sized to ``width`` x ``height`` pixels.

    One renderer serves every size (its viewport is resized): pyrender's EGL ``delete`` calls
    ``eglTerminate`` on the process-wide display, which breaks every other live context, so
    contexts are never torn down before exit.
    """
    key = (int(width), int(height))
    if key[0] <= 0 or key[1] <= 0:
        raise ValueError(f"render size must be positive, got {key[0]}x{key[1]}")
    global _renderer
    with _RENDER_LOCK:
        if _renderer is None:
            fresh = pyrender.OffscreenRenderer(viewport_width=key[0], viewport_height=key[1])
            _renderer = _thread_safe(fresh)
        _renderer.viewport_width, _renderer.viewport_height = key
        return _renderer


_RENDER_LOCK = threading.RLock()


def _thread_safe(renderer: pyrender.OffscreenRenderer) -> pyrender.OffscreenRenderer:
    """One render at a time, and the EGL context released after each, so any thread may render next.

    pyrender's EGL ``make_uncurrent`` is a no-op: the context would stay bound to the last thread
    that rendered, and a render from another thread (LangGraph runs nodes on pool threads, Gradio
    serves requests on workers) would fail with EGL_BAD_ACCESS.
    """
    platform = renderer._platform  # noqa: SLF001 - pyrender exposes no hook for this
    display = getattr(platform, "_egl_display", None)
    if display is not None:
        from OpenGL import EGL

        def release() -> None:
            EGL.eglMakeCurrent(display, EGL.EGL_NO_SURFACE, EGL.EGL_NO_SURFACE, EGL.EGL_NO_CONTEXT)

        platform.make_uncurrent = release
    render = renderer.render

    def locked_render(*args, **kwargs):
        with _RENDER_LOCK:
            return render(*args, **kwargs)

    renderer.render = locked_render
    return renderer


def release_renderers() -> None:
    """Free the shared renderer's GL context (at exit)."""
    global _renderer
    if _renderer is not None:
        with contextlib.suppress(Exception):  # tearing down at exit must never raise
            _renderer.delete()
        _renderer = None


atexit.register(release_renderers)


def cv_pose_to_gl(pose_cv: np.ndarray) -> np.ndarray:
    """(4, 4) OpenCV camera -> parent pose to the (4, 4) OpenGL camera -> parent pose pyrender expects."""
    return np.asarray(pose_cv, dtype=np.float64) @ CV_TO_GL


def gl_pose_to_cv(pose_gl: np.ndarray) -> np.ndarray:
    """Inverse of :func:`cv_pose_to_gl` (the flip is its own inverse)."""
    return np.asarray(pose_gl, dtype=np.float64) @ CV_TO_GL


def intrinsics_camera(
    K: np.ndarray, znear: float = DEFAULT_ZNEAR_M, zfar: float = DEFAULT_ZFAR_M
) -> pyrender.IntrinsicsCamera:
    """A pyrender camera that draws a point where OpenCV's (3, 3) ``K`` projects it.

    The half-pixel shift converts OpenCV's pixel-centre-at-integer convention to OpenGL's.
    """
    k = np.asarray(K, dtype=np.float64)
    return pyrender.IntrinsicsCamera(
        fx=float(k[0, 0]),
        fy=float(k[1, 1]),
        cx=float(k[0, 2]) + 0.5,
        cy=float(k[1, 2]) + 0.5,
        znear=znear,
        zfar=zfar,
    )
