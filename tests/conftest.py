"""Shared fixtures (float64 switch, seeded generators) and session settings: XLA flags,
an opt-in compilation cache per test session (IAMP_TEST_CACHE=1). Shared helpers that
tests import live in helpers.py."""

from __future__ import annotations

import os
import shutil
import tempfile

# One persistent compilation cache per session, shared by the xdist workers and by the
# subprocesses and notebook kernels they start (they inherit the environment): a program
# that tests in several processes compile (the README's planner, the notebooks', the
# doctests, the op-by-op programs of eager code) is compiled once. Results are the same,
# the in-process jit caches that the no-recompile tests count are untouched, and the
# folder is new each session and removed afterwards, so a run's timings never depend on
# an earlier run. Set JAX_COMPILATION_CACHE_DIR yourself to use (and keep) your own cache.
# Off unless IAMP_TEST_CACHE=1: in two clean-clone runs, writing an entry
# (``executable.serialize()``, jax 0.10.2, XLA:CPU) crashed an xdist worker with a
# segfault, once in an SPGP fit through GAK and once in the IK.
_CACHE = os.environ.get("IAMP_TEST_CACHE") == "1"
if _CACHE and "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    os.environ["JAX_COMPILATION_CACHE_DIR"] = tempfile.mkdtemp(prefix="iamp-jax-tests-")
    os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
    os.environ["IAMP_TEST_CACHE_OWNER"] = str(os.getpid())

# The tests run XLA:CPU as `iamp demo` and `iamp reproduce` do: multi-output fusion off
# (iamp_jax/_xla.py), which compiles the planner's programs about a quarter faster. The
# xdist workers, subprocesses and notebook kernels inherit it. IAMP_TEST_XLA_DEFAULTS=1
# keeps XLA's defaults (the library's own default, for a user who does not opt in).
if os.environ.get("IAMP_TEST_XLA_DEFAULTS") != "1":
    from iamp_jax._xla import tune_xla_for_planning  # noqa: E402  (starts no XLA backend)

    tune_xla_for_planning(warn=False)

import jax  # noqa: E402  (after the cache and XLA settings are in the environment)
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from iamp_jax._cache import memory_maps  # noqa: E402

if "JAX_COMPILATION_CACHE_DIR" in os.environ:
    jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
if "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" in os.environ:
    jax.config.update(
        "jax_persistent_cache_min_compile_time_secs",
        float(os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]),
    )
os.environ.setdefault("MPLBACKEND", "Agg")


def pytest_unconfigure(config):
    if os.environ.get("IAMP_TEST_CACHE_OWNER") == str(os.getpid()):
        shutil.rmtree(os.environ["JAX_COMPILATION_CACHE_DIR"], ignore_errors=True)


# Every compiled XLA:CPU program holds memory mappings (a planner program about 1,800), and
# a process that passes the kernel's limit (vm.max_map_count, 65530 by default) crashes in
# LLVM ("Cannot allocate memory", then a segfault). A worker of the default run held
# 18-20k mappings after 220 tests (2026-12-21), so between modules a worker over the
# threshold drops JAX's compiled programs; the next module recompiles what it uses.
_MAPS_LIMIT = int(os.environ.get("IAMP_TEST_MAPS_LIMIT", "40000"))


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    yield
    if memory_maps() > _MAPS_LIMIT:
        jax.clear_caches()


@pytest.fixture
def x64():
    """Run a test with float64 enabled, restoring the previous setting afterwards."""
    with jax.enable_x64(True):
        yield


@pytest.fixture
def rng():
    return np.random.default_rng(0)
