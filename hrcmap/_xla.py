"""XLA compile options shared by hrcmap's batched kernels."""

from __future__ import annotations

import functools

__all__ = ["cpu_compiler_options"]

#: XLA's classic CPU loop emitter runs hrcmap's elementwise batch kernels 2-3x faster than
#: the newer fusion emitters (measured on AVX-512, benchmarks/bench_core.py --only kernels).
_CPU_OPTIONS = {"xla_cpu_use_fusion_emitters": False}


@functools.cache
def cpu_compiler_options() -> dict | None:
    """``compiler_options`` for a kernel's :func:`jax.jit`: the classic CPU loop emitter
    where this XLA knows the option, else None (XLA's defaults).

    **Returns:** a dict to pass as ``jax.jit(..., compiler_options=...)``, or None.
    """
    import jax
    import numpy as np

    try:
        jax.jit(lambda x: x + 1.0, compiler_options=_CPU_OPTIONS)(np.zeros(1))
    except Exception:  # noqa: BLE001 - an XLA without the option: its default emitters
        return None
    return _CPU_OPTIONS
