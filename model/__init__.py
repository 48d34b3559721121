"""EfficientPPS, the part-aware panoptic segmentation network (see :mod:`model.efficientpps`).

Rooms by role, as detectron2's: the network (config, backbone, fpn, heads/, fusion, losses, targets,
efficientpps), its data (data, augment, synthetic), the training config (train_config), :mod:`model.engine`
(the training: loop, run folder, resume state, distributed, optimiser, weight average, log),
:mod:`model.evaluation` (the scores of label maps behind one evaluator protocol) and :mod:`model.export`
(checkpoint, ONNX, predictions). The package must not import monitorgen's capture, render or mask modules; it
uses only monitorgen's ground floor (:mod:`monitorgen.labels`, :mod:`monitorgen.taxonomy`, :mod:`monitorgen.io`,
:mod:`monitorgen.errors`, :mod:`monitorgen.sheet` for prediction overlays) and :mod:`monitorgen.formats`.
"""

from .config import EfficientPPSConfig

__all__ = ["EfficientPPS", "EfficientPPSConfig"]


def __getattr__(name: str):
    # Lazy so that `import model.config` stays light (no torch import).
    if name == "EfficientPPS":
        from .efficientpps import EfficientPPS

        return EfficientPPS
    raise AttributeError(name)
