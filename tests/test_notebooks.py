"""The notebooks run top to bottom (committed without outputs) and assert their claims."""

from __future__ import annotations

import json

import pytest

from helpers import REPO

NOTEBOOKS = sorted((REPO / "notebooks").glob("*.ipynb"))


def test_notebooks_exist_without_outputs():
    assert {p.name for p in NOTEBOOKS} >= {"confidence_sweep.ipynb", "prediction_latency.ipynb"}
    for p in NOTEBOOKS:
        cells = json.loads(p.read_text())["cells"]
        assert all(not c.get("outputs") for c in cells if c["cell_type"] == "code"), p


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_executes(path, tmp_path):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    client.execute()
