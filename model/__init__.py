"""EfficientPPS, the part-aware panoptic segmentation network (see :mod:`model.efficientpps`).

The package must not import monitorgen's capture, render or mask modules; it uses only the label format
(:mod:`monitorgen.labels`), file I/O (:mod:`monitorgen.io`), contact sheets (:mod:`monitorgen.sheet`, for
prediction overlays) and the error type (:mod:`monitorgen.errors`).
"""

from .config import EfficientPPSConfig

__all__ = ["EfficientPPS", "EfficientPPSConfig"]


def __getattr__(name: str):
    # Lazy so that `import model.config` stays light (no torch import).
    if name == "EfficientPPS":
        from .efficientpps import EfficientPPS

        return EfficientPPS
    raise AttributeError(name)
