"""The sweep engine: bad input fails early and clearly; on a tiny grid every backend gives
the single-process ``reproduce`` figures exactly, a worker killed mid-cell loses nothing,
and a rerun runs only the cells not yet done."""

from __future__ import annotations

import json
import socket
import time

import pytest

from iamp_jax import sim, sweep
from iamp_jax.sweep import _worker
from iamp_jax.sweep._backends import make_backend

# 2x2 quick, 2 deltas, 2 seeds; smaller than the quick row in two ways so the slow tests
# stay minutes: 8 s episodes, and no straight-line arm (8 cells a run)
TINY = sim.ReproduceConfig.quick(seeds=2, blind=False, loop=sim.LoopConfig(max_time_s=8.0))
GRID = sweep.EpisodeGrid(("2x2",), (0.9, 0.99), TINY)


# ---- bad input --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "rows, deltas, match",
    [
        (("2x2",), (), "at least one confidence level"),
        (("2x2",), (0.9, 1.0), r"in \(0, 1\).*\[1.0\]"),
        (("2x2",), (0.0,), r"in \(0, 1\)"),
        (("2x2",), (-0.5, 0.9), r"in \(0, 1\)"),
        (("3x3",), (0.9,), "unknown rows \\['3x3'\\]; choose from"),
        ((), (0.9,), "at least one row"),
        (("2x2",), (0.9, 0.9), "repeat"),
    ],
)
def test_bad_grids_are_a_clear_value_error(rows, deltas, match):
    with pytest.raises(ValueError, match=match):
        sweep.EpisodeGrid(rows, deltas, TINY)


def test_bad_backends_and_out_folders(tmp_path):
    with pytest.raises(ValueError, match="unknown backend 'dask'"):
        make_backend("dask")
    with pytest.raises(ValueError, match="workers must be >= 1"):
        make_backend("local", workers=0)
    with pytest.raises(ValueError, match="needs --backend ray"):
        make_backend("local", address="127.0.0.1:6379")
    with pytest.raises(ValueError, match="not HOST:PORT"):
        make_backend("ray", address="somewhere")
    (tmp_path / "file").write_text("")
    with pytest.raises(ValueError, match="is a file"):
        sweep.run_sweep(GRID, out=tmp_path / "file", progress=False)
    other = tmp_path / "other"
    other.mkdir()
    (other / sweep.RESULTS_FILE).write_text(json.dumps({"key": "x", "fingerprint": "0"}) + "\n")
    with pytest.raises(ValueError, match="other settings.*another --out folder"):
        sweep.run_sweep(GRID, out=other, progress=False)
    with pytest.raises(ValueError, match="EpisodeGrid or a PlanGrid"):
        sweep.run_sweep(object())


def test_an_unreachable_ray_address_fails_within_seconds():
    pytest.importorskip("ray")
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=f"cannot reach the Ray cluster at 127.0.0.1:{port}"):
        make_backend("ray", address=f"127.0.0.1:{port}")
    assert time.perf_counter() - t0 < 10


def test_cli_sweep_refuses_bad_input_before_running(tmp_path, capsys):
    from iamp_jax.cli import main

    assert main(["sweep", "--delta", "1.5", "--out", str(tmp_path)]) == 2
    assert "in (0, 1)" in capsys.readouterr().err
    assert main(["sweep", "--delta", "0.9", "--rows", "9x9", "--out", str(tmp_path)]) == 2
    assert "unknown rows" in capsys.readouterr().err
    assert main(["demo", "--delta", "1.0", "--out", str(tmp_path / "d")]) == 2
    assert "in (0, 1)" in capsys.readouterr().err
    assert main(["reproduce", "table1", "--workers", "2"]) == 2
    assert "needs --backend" in capsys.readouterr().err
    pytest.importorskip("ray")
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.perf_counter()  # the address is tried before any training
    assert main(["reproduce", "table1", "--rows", "2x2", "--quick", "--backend", "ray",
                 "--address", f"127.0.0.1:{port}"]) == 2  # fmt: skip
    assert "cannot reach the Ray cluster" in capsys.readouterr().err
    assert time.perf_counter() - t0 < 10


def test_cells_keys_and_chains():
    cells = GRID.cells()
    assert len(cells) == 2 * 2 * 2 and len({c.key for c in cells}) == len(cells)
    assert [c.chain for c in cells[:4]] == [("2x2", 0.9)] * 4
    assert [(c.seed, c.arm) for c in cells[:4]] == [(0, "pred"), (0, "nopred"), (1, "pred"),
                                                    (1, "nopred")]  # fmt: skip
    # the seeds decide which cells exist, not what one computes: a longer run resumes
    longer = sweep.EpisodeGrid(("2x2",), (0.9,), sim.ReproduceConfig.quick(seeds=5))
    block = sweep.EpisodeGrid(("2x2",), (0.9,), sim.ReproduceConfig.quick(first_seed=5))
    assert longer.fingerprint == sweep.EpisodeGrid(("2x2",), (0.99,), TINY.quick()).fingerprint
    assert GRID.fingerprint != longer.fingerprint != block.fingerprint
    own = sweep.EpisodeGrid(("delta 0.90", "2x2"), None, TINY)
    assert own.chains == (("delta 0.90", 0.90), ("2x2", 0.95))


# ---- the engine on real episodes ---------------------------------------------------------


def _same(reference_rows, result):
    """Every cell's figures (all but the machine's timings) equal the reference's."""
    rows = result.table_rows()
    assert len(rows) == len(reference_rows)
    for ref, got in zip(reference_rows, rows):
        assert (ref["name"], ref["delta"]) == (got["name"], got["delta"])
        for arm in TINY.arms:
            for a, b in zip(ref["episodes"][arm], got["episodes"][arm], strict=True):
                a = {k: v for k, v in a.items() if k not in sweep.TIMING_FIELDS}
                b = {k: v for k, v in b.items() if k not in sweep.TIMING_FIELDS}
                assert json.dumps(a) == json.dumps(b), (ref["name"], ref["delta"], arm)


@pytest.fixture(scope="module")
def reference():
    """The single-process run: ``sim.reproduce`` of the grid's rows at each delta."""
    scenarios = [GRID.scenario(*chain) for chain in GRID.chains]
    return sim.reproduce(scenarios, TINY, progress=False)


@pytest.mark.slow
def test_local_pool_equals_reproduce_through_a_killed_worker(reference, tmp_path, monkeypatch):
    monkeypatch.setenv(_worker.KILL_ENV, str(tmp_path / "killed"))
    res = sweep.run_sweep(GRID, backend="local", workers=2, out=tmp_path / "out", progress=False)
    assert (tmp_path / "killed").exists()  # a worker died mid-cell, once
    _same(reference, res)
    assert {r["backend"] for r in res.records} == {"local"}
    assert {r["workers"] for r in res.records} == {2}
    assert all(r["host"] and r["pid"] for r in res.records)
    assert len({r["pid"] for r in res.records}) >= 2  # the pool was restarted
    lines = (tmp_path / "out" / sweep.RESULTS_FILE).read_text().splitlines()
    assert sorted(json.loads(x)["key"] for x in lines) == sorted(c.key for c in GRID.cells())

    # a rerun: nothing runs
    again = sweep.run_sweep(GRID, backend="local", out=tmp_path / "out", progress=False)
    assert (
        again.records == res.records
        and "backend_start_s" not in again.timings
        or (again.timings["backend_start_s"] < 1)
    )
    # a sweep cut short (3 lines and half a fourth kept): only the rest run, here
    path = tmp_path / "out" / sweep.RESULTS_FILE
    path.write_text("\n".join(lines[:3]) + "\n" + lines[3][:20])
    resumed = sweep.run_sweep(GRID, backend="inprocess", out=tmp_path / "out", progress=False)
    _same(reference, resumed)
    backends = [r["backend"] for r in resumed.records]
    assert backends.count("local") == 3 and backends.count("inprocess") == 5
    lines = [json.loads(x) for x in path.read_text().splitlines()]  # the cut line dropped
    assert sorted(r["key"] for r in lines) == sorted(c.key for c in GRID.cells())

    # iamp sweep on the finished folder: every cell is there, so it only writes the tables
    from iamp_jax.cli import main

    args = ["sweep", "--delta", "0.9", "0.99", "--rows", "2x2", "--seeds", "2", "--quick",
            "--no-blind", "--max-time", "8", "--out", str(tmp_path / "out")]  # fmt: skip
    assert main(args) == 0
    out = tmp_path / "out"
    assert {p.name for p in out.iterdir()} >= {
        "results.jsonl", "summary.txt", "summary.json", "sweep.png"
    }  # fmt: skip
    assert "1-delta" in (out / "summary.txt").read_text()
    summary = json.loads((out / "summary.json").read_text())["summary"]
    assert [(s["delta"], s["arm"]) for s in summary] == [
        (0.9, "pred"), (0.9, "nopred"), (0.99, "pred"), (0.99, "nopred")
    ]  # fmt: skip
    assert (out / "sweep.png").stat().st_size < 200_000


@pytest.mark.slow
def test_ray_equals_reproduce_through_a_killed_worker(reference, tmp_path, monkeypatch):
    ray = pytest.importorskip("ray")
    monkeypatch.setenv(_worker.KILL_ENV, str(tmp_path / "killed"))
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": _worker.driver_env()})  # fmt: skip
    try:
        res = sweep.run_sweep(GRID, backend="ray", out=tmp_path / "out", progress=False)
    finally:
        ray.shutdown()
    assert (tmp_path / "killed").exists()
    _same(reference, res)
    assert {r["backend"] for r in res.records} == {"ray"}
    assert {r["workers"] for r in res.records} == {2}


def test_a_worker_past_the_mapping_limit_drops_its_compiled_programs(monkeypatch):
    import jax
    import jax.numpy as jnp

    from iamp_jax._cache import memory_maps

    if not memory_maps():
        pytest.skip("no /proc/self/maps here")
    f = jax.jit(lambda x: x + 1)
    f(jnp.zeros(3))
    assert f._cache_size() == 1
    before = _worker._STATE["clears"]
    monkeypatch.setenv("IAMP_SWEEP_MAPS_LIMIT", str(10**9))
    _worker._release_if_needed()
    assert _worker._STATE["clears"] == before and f._cache_size() == 1
    monkeypatch.setenv("IAMP_SWEEP_MAPS_LIMIT", "1")  # any process holds more
    _worker._release_if_needed()
    assert _worker._STATE["clears"] == before + 1 and f._cache_size() == 0
