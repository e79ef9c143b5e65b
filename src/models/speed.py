"""Where bf16 pays off: CPU feature detection for autocast."""

from __future__ import annotations

import functools
import platform


@functools.lru_cache(maxsize=1)
def cpu_flags() -> frozenset[str]:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("flags"):
                    return frozenset(line.split(":", 1)[1].split())
    except OSError:
        pass
    return frozenset()


def cpu_bf16_supported() -> bool:
    """True on CPUs with native bf16 matrix units (AVX-512 BF16 or AMX-BF16).

    Elsewhere bf16 autocast is emulated and slower than fp32, so it stays off.
    """
    return bool({"avx512_bf16", "amx_bf16"} & cpu_flags())


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def resolve_autocast(setting: str | bool) -> bool:
    """``backbone_autocast``: ``auto`` (on where the CPU has bf16 units), ``on``/true, ``off``/false."""
    if isinstance(setting, bool):
        return setting
    s = str(setting).lower()
    if s == "auto":
        return cpu_bf16_supported()
    if s in ("on", "true", "bf16"):
        return True
    if s in ("off", "false", "fp32"):
        return False
    raise ValueError(f"model.backbone_autocast must be auto, on or off, got {setting!r}")
