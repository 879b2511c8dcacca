"""Helpers shared by the tests (importable as ``helpers``: pyproject puts tests/ on the
path). Fixtures stay in conftest.py."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
"""The repository root."""

DATA = REPO / "tests" / "data"
"""The tests' own data (tests/data/README.md says where each file comes from)."""


def sktime_dataset(name: str):
    """(X_train, y_train, X_test, y_test) of a UCR/UEA set bundled in the sktime wheel."""
    from iamp_jax.human import load_ts

    spec = importlib.util.find_spec("sktime")
    if spec is None:
        pytest.skip("sktime is not installed")
    root = Path(spec.submodule_search_locations[0]) / "datasets" / "data" / name
    Xtr, ytr = load_ts(root / f"{name}_TRAIN.ts")
    Xte, yte = load_ts(root / f"{name}_TEST.ts")
    return Xtr, ytr, Xte, yte
