"""Scene files: schema (``schema``), loading and validation (``loader``)."""

from .loader import load_scene, scene_from_dict, scene_to_dict
from .schema import Scene

__all__ = ["Scene", "load_scene", "scene_from_dict", "scene_to_dict"]
