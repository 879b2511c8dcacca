"""A compilation cache kept on disk between processes (JAX's persistent compilation cache).

The closed loop compiles its planner, braking and check programs once per obstacle shape
and the predictor compiles its fit and online paths: in ``iamp demo --quick`` about half
the wall time. With a cache folder, a second run of the same job on the same machine
loads those programs instead (about half the time of the first run: docs/benchmarks.md,
"XLA settings and the compilation cache"). The cache key holds the program, the jax and
jaxlib versions, the backend and the ``XLA_FLAGS``, so a change of any of them compiles
afresh.

It is opt-in (``iamp demo --cache DIR``, ``iamp reproduce --cache DIR``, or
``IAMP_CACHE_DIR``), not a default: with jax 0.10.2 on XLA:CPU, writing an entry
(``executable.serialize()``) crashed a test worker with a segfault twice in parallel
clean-clone runs (``tests/conftest.py``). The folder grows without bound (a few MB per
job); delete it to start over.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

__all__ = ["enable_compilation_cache", "memory_maps"]


def memory_maps() -> int:
    """How many memory mappings this process holds (0 without procfs). Every compiled
    XLA:CPU program holds some (a planner program about 1,800), and a process past the
    kernel's limit (``vm.max_map_count``, 65530 by default) crashes in LLVM; long-lived
    processes (test workers, sweep workers) drop JAX's compiled programs above a
    threshold."""
    try:
        with open("/proc/self/maps") as f:
            return sum(1 for _ in f)
    except OSError:  # no procfs
        return 0


MIN_COMPILE_S = 0.5
"""Programs that compile faster than this are not written (eager code's small ops)."""


def _initialized() -> bool:
    try:
        from jax._src import compilation_cache
    except ImportError:  # pragma: no cover - jax internals moved: assume not yet
        return False
    return bool(getattr(compilation_cache, "_cache_checked", False))


def enable_compilation_cache(path: str | os.PathLike) -> Path:
    """Keep this process's compiled programs in the folder ``path`` and load them from it.

    Call it before the first JAX computation: JAX decides once per process, at its first
    compile, whether a cache is in use.

    Args:
      path: the cache folder (created if missing; ``~`` is expanded).

    Returns:
      The folder, absolute.

    Raises:
      ValueError: ``path`` is a file, or the folder cannot be created or written.

    Example::

        import iamp_jax as iamp
        iamp.enable_compilation_cache("~/.cache/iamp-jax")  # first, then plan as usual
    """
    import jax

    folder = Path(path).expanduser().absolute()
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"compilation cache {folder} is a file; give a folder.")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".write-test-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise ValueError(
            f"cannot write the compilation cache folder {folder} ({e.strerror}); give a "
            "writable folder, or run without a cache."
        ) from e
    if _initialized():
        warnings.warn(
            "enable_compilation_cache() came after this process's first compile, so JAX "
            "keeps its earlier choice (no cache); call it before any computation.",
            stacklevel=2,
        )
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_S)
    return folder
