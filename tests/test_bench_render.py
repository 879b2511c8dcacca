"""bench/render.py turns bench/'s JSON results into a page of tables."""

from __future__ import annotations

import importlib.util
import json

from helpers import REPO


def _render():
    spec = importlib.util.spec_from_file_location("bench_render", REPO / "bench" / "render.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_render_writes_a_table_per_benchmark(tmp_path):
    doc = {
        "benchmark": "dtw_self",
        "machine": {"platform": "Linux", "cpus": 2, "jax": "0.10.2", "device": "cpu"},
        "rows": [{"impl": "ours", "ms": 13.51234}, {"impl": "peer", "ms": 90.0, "note": "a|b"}],
    }
    path = tmp_path / "dtw_self.json"
    path.write_text(json.dumps(doc))
    out = tmp_path / "page.md"
    assert _render().main([str(path), "--out", str(out), "--title", "T"]) == 0
    page = out.read_text()
    assert page.startswith("# T\n")
    assert "## dtw_self" in page and "2 CPUs, jax 0.10.2" in page
    assert "| impl | ms | note |" in page
    assert "| ours | 13.51 |  |" in page
    assert "| peer | 90 | a\\|b |" in page
