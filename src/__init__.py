"""rectgrasp: grasp-rectangle detection on the Cornell Grasp Dataset (Lightning + Hydra)."""

from .utils import register_resolvers as _register_resolvers

_register_resolvers()
