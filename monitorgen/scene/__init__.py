"""The scene: plain-data description (:mod:`.description`, :mod:`.objects`), object placement
(:mod:`.placement`) and the MjSpec builder (:mod:`.builder`). Knows nothing about rendering."""

from .description import GeomPart, Look, ObjectAsset, Placement, SceneDescription
from .objects import default_pool

__all__ = ["GeomPart", "Look", "ObjectAsset", "Placement", "SceneDescription", "default_pool"]
