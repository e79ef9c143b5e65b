"""Benchmarks (not tests): ``python -m src.bench <command> [options]``.

One module per command family, all sharing :mod:`src.bench.common` (the machine line, tables, the
composed training config): :mod:`src.bench.cli` (the entry point, ``metric`` and ``speed``),
:mod:`src.bench.step` (where a training step goes), :mod:`src.bench.head` (the paper's head against its
matmul floor), :mod:`src.bench.families` (the model families side by side); ``latency`` is
:mod:`src.latency`.
"""
