"""Grasp-detector families and their parts; importing this package registers every built-in family."""

from . import module  # noqa: F401  (registers the regressor family)
from .family import GraspModel, family_class, list_families, register_family  # noqa: F401
