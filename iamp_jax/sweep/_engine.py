"""Run a grid's cells on a backend, appending each result as a JSON line as it comes.

``run_sweep(grid, backend=..., out=...)``:

1. reads ``out/results.jsonl`` (if any): the cells already done with the same settings
   (``grid.fingerprint``) are not run again; a line of other settings is a ValueError;
2. for an ``EpisodeGrid``, trains here what the cells share (``sim.train_predictor`` per
   arrangement and order, ``sim.train_policy`` per chain) and replays, seed by seed, the
   Q-table updates of the prediction cells already done (``_grid``'s docstring: why the
   seeds of a chain are not independent);
3. hands every cell whose inputs are known to the backend and, as cells come back, writes
   their lines (fsync'd) and releases the cells that waited for them;
4. returns a ``SweepResult`` of every cell of the grid.

Each line: ``key``, the cell's fields, ``fingerprint``, the figures (``metrics``:
``EpisodeMetrics.to_json``; a prediction cell's ``fetches`` too), and where it ran:
``backend``, ``workers``, ``host``, ``pid``, ``wall_s``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import tempfile
import time
from pathlib import Path

from ._backends import make_backend
from ._grid import EpisodeCell, EpisodeGrid, PlanGrid
from ._result import SweepResult

__all__ = ["run_sweep", "RESULTS_FILE"]

RESULTS_FILE = "results.jsonl"
"""The JSON lines file a sweep appends to, in its ``out`` folder."""


def _read_done(path: Path, fingerprint: str) -> dict:
    done: dict = {}
    if not path.exists():
        return done
    with open(path) as f:
        lines = f.read().splitlines()
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            if i == len(lines) - 1:
                continue  # a line cut short by a crash: that cell runs again
            raise ValueError(f"{path} line {i + 1} is not JSON; delete or fix it.") from None
        if rec.get("fingerprint") != fingerprint:
            raise ValueError(
                f"{path} holds results of other settings (fingerprint {rec.get('fingerprint')}"
                f", this sweep's {fingerprint}); give another --out folder or delete it."
            )
        done[rec["key"]] = rec
    return done


class _Store:
    """The JSON lines file, appended one cell at a time."""

    def __init__(self, path: Path | None):
        self.path = path
        if path is not None and path.exists():  # drop a line cut short by a crash
            data = path.read_bytes()
            if data and not data.endswith(b"\n"):
                with open(path, "r+b") as f:
                    f.truncate(data.rfind(b"\n") + 1)
        self._f = None if path is None else open(path, "a")

    def write(self, rec: dict):
        if self._f is not None:
            self._f.write(json.dumps(rec) + "\n")
            self._f.flush()
            os.fsync(self._f.fileno())

    def close(self):
        if self._f is not None:
            self._f.close()


def _progress(total: int, initial: int, enabled: bool, desc: str):
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, desc=desc, unit="cell", disable=not enabled)


def _learn(model, next_proba):
    from ..sim import Fetch
    from ..sim._reproduce import learn_fetches

    def learn(table, fetches):
        learn_fetches(table, [Fetch.from_json(f) for f in fetches], model, next_proba)

    return learn


class _Chains:
    """The driver's side of an ``EpisodeGrid``: what the cells share, and their order."""

    def __init__(self, grid: EpisodeGrid, done: dict, tmp: Path, log):
        from ..sim import train_policy, train_predictor

        self.grid, cfg = grid, grid.config
        self.seeds = cfg.seed_list
        self.timings: dict = {"train_predictor_s": 0.0, "train_policy_s": 0.0}
        trained: dict = {}  # (arrangement, order) -> (database, predictor key, its bytes)
        self.state: dict = {}  # chain -> its scenario, learning table and snapshots
        todo = [c for c in grid.cells() if c.key not in done]
        for chain in dict.fromkeys(c.chain for c in todo):
            sc = grid.scenario(*chain)
            tkey = (sc.arrangement, str(sc.task_order))
            if tkey not in trained:
                log(f"training the predictor of {sc.arrangement} {sc.order} ...")
                t0 = time.perf_counter()
                pred, db = train_predictor(sc, cfg)
                self.timings["train_predictor_s"] += time.perf_counter() - t0
                path = tmp / f"predictor-{len(trained)}.npz"
                pred.save(path)
                trained[tkey] = (db, f"{grid.fingerprint}-{len(trained)}", path.read_bytes())
            db, pkey, blob = trained[tkey]
            t0 = time.perf_counter()
            table, model, next_proba = train_policy(sc, db, cfg)
            self.timings["train_policy_s"] += time.perf_counter() - t0
            self.state[chain] = dict(
                sc=sc, table=table, learn=_learn(model, next_proba), pkey=pkey, blob=blob,
                snap={}, learned=-1,
            )  # fmt: skip
            self._advance(chain, done)

    def _advance(self, chain, done):
        """Snapshot the table for every seed whose previous prediction cell is done."""
        st = self.state[chain]
        for i, seed in enumerate(self.seeds):
            if i > st["learned"] + 1:
                break
            if seed not in st["snap"]:
                st["snap"][seed] = st["table"].copy()
            pred_key = EpisodeCell(*chain, seed, "pred").key
            if i == st["learned"] + 1 and pred_key in done:
                st["learn"](st["table"], done[pred_key]["fetches"])
                st["learned"] = i

    def ready(self, done: dict, submitted: set):
        """The cells not done nor submitted whose seed's snapshot exists: (cell, task, blob)."""
        out = []
        for chain, st in self.state.items():
            self._advance(chain, done)
            for seed in self.seeds:
                if seed not in st["snap"]:
                    break
                for arm in self.grid.config.arms:
                    cell = EpisodeCell(*chain, seed, arm)
                    if cell.key in done or cell.key in submitted:
                        continue
                    task = dict(
                        kind="episode", scenario=st["sc"], config=self.grid.config, seed=seed,
                        arm=arm, table=st["snap"][seed], predictor_key=st["pkey"],
                    )  # fmt: skip
                    out.append((cell, task, st["blob"]))
        return out


def _plan_ready(grid: PlanGrid, done: dict, submitted: set):
    out = []
    for cell in grid.cells():
        if cell.key in done or cell.key in submitted:
            continue
        task = dict(
            kind="plan", delta=cell.delta, config=grid.configs[cell.config],
            problem_args=grid.problem_args, mc_samples=grid.mc_samples,
        )  # fmt: skip
        out.append((cell, task, b""))
    return out


def run_sweep(
    grid: EpisodeGrid | PlanGrid,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    out=None,
    progress: bool = True,
    log=print,
) -> SweepResult:
    """Run every cell of ``grid`` not yet in ``out`` (module docstring).

    Args:
      grid: an ``EpisodeGrid`` or a ``PlanGrid``.
      backend: "local" (a process pool), "ray" or "inprocess" (``_backends``).
      workers: the pool's processes, or a local Ray instance's CPUs (default: the cores).
      address: a Ray cluster's ``HOST:PORT`` (default ``RAY_ADDRESS``, else a local Ray).
      out: a folder for ``results.jsonl`` (created); None keeps nothing on disk.
      progress: show a progress bar.
      log: where the driver's messages go (None: nowhere).

    Returns:
      A ``SweepResult`` of every cell, in the grid's order.

    Raises:
      ValueError: a bad grid or backend, a Ray address that does not answer, or an ``out``
        folder holding other settings' results.
    """
    if not isinstance(grid, (EpisodeGrid, PlanGrid)):
        raise ValueError(f"grid must be an EpisodeGrid or a PlanGrid, got {type(grid).__name__}.")
    log = log or (lambda *_: None)
    path = None
    if out is not None:
        folder = Path(out)
        if folder.exists() and not folder.is_dir():
            raise ValueError(f"out {folder} is a file; give a folder.")
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / RESULTS_FILE
    done = _read_done(path, grid.fingerprint) if path else {}
    cells = grid.cells()
    keys = {c.key for c in cells}
    done = {k: v for k, v in done.items() if k in keys}
    if done:
        log(f"{len(done)} of {len(cells)} cells already in {path}; running the rest.")
    t_start = time.perf_counter()
    timings: dict = {}
    be = None
    store = _Store(path)
    bar = _progress(len(cells), len(done), progress, "sweep")
    try:
        with tempfile.TemporaryDirectory() as tmp:
            # the backend first: a cluster that does not answer fails before any training
            t_backend = time.perf_counter()
            if len(done) < len(cells):
                be = make_backend(backend, workers, address)
            timings["backend_start_s"] = time.perf_counter() - t_backend
            episodes = isinstance(grid, EpisodeGrid)
            chains = _Chains(grid, done, Path(tmp), log) if episodes else None
            if chains is not None:
                timings.update(chains.timings)
            submitted: set = set()
            by_key = {c.key: c for c in cells}
            while be is not None:
                ready = chains.ready(done, submitted) if episodes else _plan_ready(
                    grid, done, submitted
                )  # fmt: skip
                for cell, task, blob in ready:
                    be.submit(cell.key, task, blob)
                    submitted.add(cell.key)
                if not be.pending():
                    break
                key, res = be.next_done()
                rec = dict(key=key, **dataclasses.asdict(by_key[key]),
                           fingerprint=grid.fingerprint, backend=be.name,
                           workers=be.workers, **res)  # fmt: skip
                store.write(rec)
                done[key] = rec
                bar.update()
            timings["run_s"] = time.perf_counter() - t_start
    finally:
        bar.close()
        store.close()
        if be is not None:
            be.close()
    missing = keys - set(done)
    if missing:  # pragma: no cover - the scheduler releases every cell
        raise RuntimeError(f"{len(missing)} cells never ran, e.g. {sorted(missing)[0]}.")
    return SweepResult(grid, tuple(done[c.key] for c in cells), timings)
