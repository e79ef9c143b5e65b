"""The CPU a run has, and the defaults it sets: its name and flags, where bf16 autocast pays off, and
whether the training batches are made ahead in a thread (``data.prefetch: auto``)."""

from __future__ import annotations

import functools
import os
import platform

#: oneDNN's ISA caps (``ONEDNN_MAX_CPU_ISA``) below native bf16: a CPU capped there runs bf16 emulated.
#: Setting ``ONEDNN_MAX_CPU_ISA=AVX2 ATEN_CPU_CAPABILITY=avx2`` makes an AVX-512 / AMX machine behave like
#: an AVX2-only one, for measuring what such a CPU gets (docs/results.md, "Where a training step goes").
ISA_CAPS_WITHOUT_BF16 = frozenset({"SSE41", "AVX", "AVX2", "AVX2_VNNI", "AVX2_VNNI_2", "AVX512_CORE",
                                   "AVX512_CORE_VNNI"})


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

    Elsewhere bf16 autocast is emulated and slower than fp32, so it stays off; so it does where
    ``ONEDNN_MAX_CPU_ISA`` caps oneDNN below native bf16.
    """
    if os.environ.get("ONEDNN_MAX_CPU_ISA", "").strip().upper() in ISA_CAPS_WITHOUT_BF16:
        return False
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


#: ``data.prefetch: auto``: how many training batches a thread makes ahead of the step. Measured with the
#: quickstart's training (docs/results.md, "Where a training step goes"): on a 2-core AMD EPYC Zen 2 (AVX2 only)
#: the thread took its epochs from 58-62 to 52-53 s; on a 2-core Zen 5 (AVX-512) it made them slower,
#: 49 against 44 s in fp32 and 39 against 35 s in bf16, so where the CPU reports AVX-512 each batch is made when
#: the step asks for it.
PREFETCH_AHEAD = 2


def resolve_prefetch(setting: str | int) -> int:
    """``data.prefetch``: ``auto`` (2 ahead, or 0 on a CPU that reports AVX-512: :data:`PREFETCH_AHEAD`), or a
    count (0: off)."""
    if isinstance(setting, str):
        text = setting.strip().lower()
        if text == "auto":
            return 0 if "avx512f" in cpu_flags() else PREFETCH_AHEAD
        n = int(text) if text.isdigit() else -1
    else:
        n = setting if isinstance(setting, int) and not isinstance(setting, bool) else -1
    if n < 0:
        raise ValueError(f"data.prefetch must be auto or a count >= 0 (training batches made ahead in a thread; "
                         f"0: off), got {setting!r}")
    return n
