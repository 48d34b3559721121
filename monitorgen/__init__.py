"""monitorgen: monitor-background training data for transparent objects, rendered in MuJoCo.

MuJoCo picks its OpenGL backend when it is first imported, so the default headless backend is set here,
before any submodule imports mujoco. ``MUJOCO_GL`` (egl, osmesa, glfw) set by the user wins.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
if os.environ["MUJOCO_GL"] in ("egl", "osmesa"):
    # PyOpenGL (used by mujoco's python renderer) must agree with MuJoCo's backend.
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

__version__ = "0.1.0"
