"""Finding a data source by name: the registered ones (:data:`src.data.sources.SOURCES`, filled by
:mod:`src.data.sources` and :mod:`src.data.synthetic.source`, both imported here) or the dotted import path of
a :class:`~src.data.sources.GraspSource` subclass; then building it with ``data.source_options``. It sits
above every module that registers a source, so none of them imports it back (no import cycle)."""

from __future__ import annotations

import importlib
import inspect

from .sources import SOURCES, GraspSource, SourceError
from .synthetic import source as _synthetic_sources  # noqa: F401  (registers synthetic, synthetic_jacquard)


def list_sources() -> list[str]:
    return SOURCES.names()


def resolve_source(name: str) -> type["GraspSource"]:
    """The class behind ``data.source``: a registered name or a dotted ``package.module.ClassName``."""
    name = str(name)
    if name in SOURCES:
        return SOURCES[name]
    if "." not in name.strip("."):
        raise SourceError(
            f"unknown data.source {name!r}; registered sources: {', '.join(list_sources())}, "
            f"or give the import path of a GraspSource subclass, e.g. data.source=mypackage.mymodule.MySource")
    module_name, _, attr = name.rpartition(".")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        missing = getattr(exc, "name", None)
        if missing and (module_name == missing or module_name.startswith(missing + ".")):
            raise SourceError(
                f"data.source={name}: cannot import module {module_name!r} ({exc}). Its folder must be on "
                f"the Python path: run from the folder that holds it, or add it to $PYTHONPATH. "
                f"Registered sources: {', '.join(list_sources())}") from exc
        raise SourceError(f"data.source={name}: importing module {module_name!r} failed: {exc}") from exc
    if not hasattr(module, attr):
        found = sorted(k for k, v in vars(module).items()
                       if inspect.isclass(v) and issubclass(v, GraspSource) and v is not GraspSource)
        raise SourceError(
            f"data.source={name}: module {module_name!r} ({getattr(module, '__file__', '?')}) has no "
            f"{attr!r}" + (f"; its GraspSource classes: {', '.join(found)}" if found else ""))
    cls = getattr(module, attr)
    if not (inspect.isclass(cls) and issubclass(cls, GraspSource)):
        raise SourceError(
            f"data.source={name}: {attr!r} is not a subclass of src.data.sources.GraspSource "
            f"(got {cls!r}); a data set class must subclass it (see examples/my_lab_dataset.py)")
    return cls


def build_source(name: str, root, **options) -> "GraspSource":
    """``resolve_source(name)(root, **options)``; options a class does not take are refused by name."""
    cls = resolve_source(name)
    try:
        inspect.signature(cls).bind(root, **options)
    except TypeError as exc:
        raise SourceError(
            f"data.source={name}: {cls.__name__} does not accept data.source_options "
            f"{sorted(options)}: {exc}") from None
    except ValueError:      # no signature to check (a builtin): let the call itself decide
        pass
    return cls(root, **options)
