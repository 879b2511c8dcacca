"""Shared fixtures: float64 switch, seeded generators, the shared data folder."""

from __future__ import annotations

import os
from pathlib import Path

import jax
import numpy as np
import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

REPO = Path(__file__).resolve().parents[1]


def shared_data_dir() -> Path | None:
    """The project's shared data folder (beside the checkout), if present."""
    for cand in (REPO.parent / "shared" / "data", REPO / "shared" / "data"):
        if cand.is_dir():
            return cand
    return None


@pytest.fixture
def x64():
    """Run a test with float64 enabled, restoring the previous setting afterwards."""
    with jax.enable_x64(True):
        yield


@pytest.fixture
def rng():
    return np.random.default_rng(0)


def sktime_dataset(name: str):
    """(X_train, y_train, X_test, y_test) of a UCR/UEA set bundled in the sktime wheel."""
    import importlib.util

    from iamp_jax.human import load_ts

    spec = importlib.util.find_spec("sktime")
    if spec is None:
        pytest.skip("sktime is not installed")
    root = Path(spec.submodule_search_locations[0]) / "datasets" / "data" / name
    Xtr, ytr = load_ts(root / f"{name}_TRAIN.ts")
    Xte, yte = load_ts(root / f"{name}_TEST.ts")
    return Xtr, ytr, Xte, yte
