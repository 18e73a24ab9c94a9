"""XLA compile options shared by hrcmap's batched kernels."""

from __future__ import annotations

import functools

__all__ = ["cpu_compiler_options", "keep"]

#: XLA's classic CPU loop emitter runs hrcmap's elementwise batch kernels 2-3x faster than
#: the newer fusion emitters (measured on AVX-512, benchmarks/bench_core.py --only kernels).
_CPU_OPTIONS = {"xla_cpu_use_fusion_emitters": False}


def _probe(x):  # the smallest program to compile with the options (~20 ms)
    return x + 1.0


@functools.cache
def cpu_compiler_options() -> dict | None:
    """``compiler_options`` for a kernel's :func:`jax.jit`: the classic CPU loop emitter
    where this XLA knows the option, else None (XLA's defaults).

    **Returns:** a dict to pass as ``jax.jit(..., compiler_options=...)``, or None.
    """
    import jax
    import numpy as np

    try:
        jax.jit(_probe, compiler_options=_CPU_OPTIONS)(np.zeros(1))
    except Exception:  # noqa: BLE001 - an XLA without the option: its default emitters
        return None
    return _CPU_OPTIONS


def keep(x):
    """x (a pytree of arrays) materialised in memory, computed once.

    **Arguments:**

    - `x`: a pytree of arrays (inside a traced function).

    **Returns:** the same values, in the same structure, each computed once into memory.

    XLA's CPU fusion has no multi-output fusions: a cheap elementwise value with several
    consumers is recomputed inside each consumer's loop, with everything it depends on
    back to the last value in memory. Unrolled code whose values feed many others (the
    linear kind's outputs all depend on the Hessenberg form, the solve's rows on each
    rotation; the switched RK4 step's four per-component loops on the gains) then ran
    several times its arithmetic. A value that leaves a loop is in memory, so x goes
    through a loop of one trip whose count XLA cannot see (``optimization_barrier`` is
    no fusion barrier: it is removed before fusion). The cost: one pass over x.

    Floating-point x is instead divided by a 1.0 that XLA cannot see (exact): a division
    is a costly operation that XLA's fusion does not duplicate into several consumers, so
    it too is computed once, in memory, and traces and lowers several times faster than
    a loop (the n = 6 kernel: tracing 0.39 -> 0.31 s, lowering 0.24 -> 0.18 s, its
    cached executable read 0.33 -> 0.22 s; the kernel as fast). Fusion boundaries
    move with it, so values move in their last bits (admittance-filter: the equilibrium
    velocities, exactly 0 in theory, by ~1e-19)."""
    import jax
    import jax.numpy as jnp

    leaves, tree = jax.tree.flatten(x)
    leaves = [jnp.asarray(a) for a in leaves]
    if all(jnp.issubdtype(a.dtype, jnp.floating) for a in leaves):
        one = jax.lax.optimization_barrier(jnp.asarray(1.0, leaves[0].dtype))
        return jax.tree.unflatten(tree, [a / one.astype(a.dtype) for a in leaves])
    one = jax.lax.optimization_barrier(jnp.asarray(1, jnp.int32))

    def body(i, s):
        z = i.astype(jnp.float64 if jax.config.jax_enable_x64 else jnp.float32)  # 0
        return jax.tree.map(lambda a: a + z.astype(a.dtype) if a.dtype != jnp.bool_
                            else a | (z != 0), s)

    return jax.lax.fori_loop(jnp.asarray(0, jnp.int32), one, body, x)
