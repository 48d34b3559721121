"""The OpenGL backend MuJoCo renders with, and the one-line error when there is none.

MuJoCo picks its backend (``MUJOCO_GL``: egl, osmesa, glfw; :mod:`monitorgen` defaults it to egl) when it is
first imported, and a missing library can fail there already (PyOpenGL raises while mujoco imports its
renderer) or only when a context is created. Both surface as :class:`MonitorgenError` naming the Debian
packages to install: the modules that render import mujoco at their top, and an entry point that renders (the
CLI's capture, testsets, grasp and objects) calls :func:`require_mujoco` before it imports its job. This
module must not import mujoco at import time.
"""

from __future__ import annotations

import importlib.util
import os
import sys

from .errors import MonitorgenError

GL_LIBRARIES = {
    "egl": "libegl1 libopengl0 libgl1-mesa-dri libegl-mesa0",
    "osmesa": "libosmesa6",
    "glfw": "libglfw3 and a display",
}


def gl_error_message(error: BaseException) -> str:
    """One line naming the backend that failed and the Debian packages that provide it."""
    backend = os.environ.get("MUJOCO_GL", "egl")
    libs = GL_LIBRARIES.get(backend, GL_LIBRARIES["egl"])
    other = "egl" if backend == "osmesa" else "osmesa"
    detail = (str(error).splitlines() or [""])[0][:120]
    return (
        f"no OpenGL context with MUJOCO_GL={backend} ({type(error).__name__}: {detail}); "
        f"install {libs} (Debian/Ubuntu: apt-get install {libs}, or `make gl`), "
        f"or try MUJOCO_GL={other} with {GL_LIBRARIES[other]}"
    )


def load_llvm_users_first() -> None:
    """Load Triton's native library, where it is installed, before Mesa's software rasteriser loads its LLVM.

    Called by ``monitorgen/__init__.py`` for the Mesa backends (egl, osmesa), before mujoco is imported.

    Why: the CUDA builds of torch bring Triton, whose ``libtriton`` carries its own LLVM. Mesa's llvmpipe
    (the CPU renderer behind EGL and OSMesa) loads the system ``libLLVM`` (EGL: at the first GL context;
    OSMesa: already at ``import mujoco``);
    importing Triton after that crashes the process with a segmentation fault (seen with torch 2.14.1,
    triton 3.8, Mesa 22.3). torchvision imports Triton indirectly (``torchvision.ops`` -> ``torch._dynamo``),
    so any process that renders first and runs the network second (the benchmarks, a grasp loop) would die.
    Loaded in the other order, both work. Costs about 0.1 s where Triton is installed, nothing elsewhere.
    """
    if "triton" in sys.modules or importlib.util.find_spec("triton") is None:
        return
    try:
        import triton  # noqa: F401  (optional, where torch brought it; loaded for the order above)
    except Exception:  # a broken Triton is torch's business, not the renderer's
        pass


def require_mujoco():
    """Import mujoco, turning a backend failure at import time into a one-line :class:`MonitorgenError`."""
    try:
        import mujoco
    except ImportError as e:
        if "mujoco" in str(e) and "GL" not in str(e):
            raise MonitorgenError(f"mujoco is not installed ({e}); run `make setup`") from None
        raise MonitorgenError(gl_error_message(e)) from None
    except Exception as e:  # PyOpenGL without its platform library raises AttributeError and the like
        raise MonitorgenError(gl_error_message(e)) from None
    return mujoco
