"""XLA:CPU settings for planning-heavy processes (``iamp demo``, ``iamp reproduce``, the
planner benchmarks' subprocess rows).

Two settings of XLA:CPU's backend, which make the planner's programs compile and run
faster (the figures: docs/benchmarks.md, "XLA settings and the compilation cache"):

- **multi-output fusion off.** It merges sibling fusions into one kernel; on the
  planner's program it costs more than it saves. The global alignment kernel's row
  engine needs it: ``gak_matrix`` runs about 4x slower without it.
- **LLVM loop unrolling off** (``xla_cpu_disable_loop_unrolling``): LLVM's code
  generation is most of a planner compile, and unrolling multiplies the code it
  generates. Results differ in the last float bits (the order of vectorised sums), not
  in any decision.

XLA reads them once per process, when its CPU backend starts, and only from the
``XLA_FLAGS`` environment variable (a per-program ``compiler_options`` cannot set them),
so they are a per-process choice:

- ``iamp demo`` and ``iamp reproduce`` apply them before anything runs (set
  ``IAMP_XLA_TUNING=0`` to keep XLA's defaults); ``iamp train`` and ``iamp bench`` do not;
- a library user opts in with ``iamp_jax.tune_xla_for_planning()`` before the first
  computation, or with ``PLANNING_XLA_FLAGS`` in ``XLA_FLAGS``.
"""

from __future__ import annotations

import os
import warnings

__all__ = ["PLANNING_XLA_FLAGS", "tune_xla_for_planning"]

PLANNING_XLA_FLAGS = (
    "--xla_backend_extra_options="
    "xla_cpu_use_multi_output_fusion=false,xla_cpu_disable_loop_unrolling=true"
)
"""The ``XLA_FLAGS`` entry that ``tune_xla_for_planning`` adds."""


def _backend_started() -> bool:
    try:
        from jax._src import xla_bridge
    except ImportError:  # pragma: no cover - jax internals moved: assume the worst
        return True
    return bool(getattr(xla_bridge, "_backends", {1: None}))


def tune_xla_for_planning(warn: bool = True) -> bool:
    """Turn XLA:CPU's multi-output fusion and LLVM loop unrolling off for this process
    (module docstring).

    Call it before the first JAX computation. It changes nothing when ``XLA_FLAGS``
    already sets ``xla_backend_extra_options`` (yours win) and when
    ``IAMP_XLA_TUNING=0``.

    Args:
      warn: warn when it comes too late (the backend has started). The CLI passes False:
        called in a process that has already computed, it runs with that process's
        settings.

    Returns:
      True if the setting is (now) in effect for this process's backend.
    """
    flags = os.environ.get("XLA_FLAGS", "")
    if PLANNING_XLA_FLAGS in flags:
        return True
    if os.environ.get("IAMP_XLA_TUNING", "1") == "0" or "xla_backend_extra_options" in flags:
        return False
    if _backend_started():
        if not warn:
            return False
        warnings.warn(
            "tune_xla_for_planning() came after the first JAX computation, so XLA's CPU "
            "backend keeps its settings; call it first, or set XLA_FLAGS="
            f"{PLANNING_XLA_FLAGS!r} before starting Python.",
            stacklevel=2,
        )
        return False
    os.environ["XLA_FLAGS"] = f"{flags} {PLANNING_XLA_FLAGS}".strip()
    return True
