"""Grasp-detector families and their parts; importing this package registers every built-in family."""

from . import dense, module  # noqa: F401  (register the dense and regressor families)
from .family import GraspModel, family_class, list_families, register_family  # noqa: F401
