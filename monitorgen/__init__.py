"""monitorgen: monitor-background training data for transparent objects, rendered in MuJoCo.

MuJoCo picks its OpenGL backend when it is first imported, so the default headless backend is set here,
before any submodule imports mujoco. ``MUJOCO_GL`` (egl, osmesa, glfw) set by the user wins.

With a Mesa backend, Triton (which CUDA builds of torch bring) is loaded here too, before Mesa's LLVM can be:
the other order crashes the process (see :func:`monitorgen.gl.load_llvm_users_first`). OSMesa loads LLVM
as early as ``import mujoco``, so this cannot wait for the first renderer.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
if os.environ["MUJOCO_GL"] in ("egl", "osmesa"):
    # PyOpenGL (used by mujoco's python renderer) must agree with MuJoCo's backend.
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

    from .gl import load_llvm_users_first

    load_llvm_users_first()

__version__ = "0.1.0"
