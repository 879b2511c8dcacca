"""What a sweep worker runs: one cell at a time, on programs compiled once per process.

A worker process (a local pool's or a Ray worker) keeps, across the cells it serves, the
loaded predictors, the workspaces and MuJoCo scenes, and JAX's compiled programs, so it
compiles a row's planner once and then only runs it. Every compiled XLA:CPU program holds
memory mappings (a planner program about 1,800), and a process past the kernel's limit
(``vm.max_map_count``, 65530) crashes in LLVM; so before each cell a worker over
``MAPS_LIMIT`` mappings drops its compiled programs (``jax.clear_caches()``, as the test
suite does between modules) and recompiles what the cell needs: the figures do not change,
only that cell's time.

The worker sets ``XLA_FLAGS`` (and the other ``WORKER_ENV`` variables) from the driver
before JAX starts, so every backend runs the driver's XLA settings.
"""

from __future__ import annotations

import os
import socket
import tempfile
import time

from .._cache import memory_maps

__all__ = ["run_cell", "init_worker", "MAPS_LIMIT", "WORKER_ENV", "KILL_ENV"]

MAPS_LIMIT = int(os.environ.get("IAMP_SWEEP_MAPS_LIMIT", "40000"))
"""Memory mappings above which a worker clears JAX's compiled programs before a cell."""

KILL_ENV = "IAMP_SWEEP_TEST_KILL"
"""Test hook: a file path. The first worker to start a cell while the file is missing
creates it and kills itself (SIGKILL), mid-cell, so the tests see a worker die once."""

WORKER_ENV = ("XLA_FLAGS", "IAMP_XLA_TUNING", "JAX_ENABLE_X64", "IAMP_SWEEP_MAPS_LIMIT", KILL_ENV)
"""The driver's environment variables every worker gets."""

_STATE: dict = {"predictors": {}, "scenes": {}, "cells": 0, "clears": 0}


def driver_env() -> dict:
    """The ``WORKER_ENV`` variables of this process that are set."""
    return {k: os.environ[k] for k in WORKER_ENV if k in os.environ}


def init_worker(env: dict) -> None:
    """A pool worker's initializer: the driver's environment, before JAX starts."""
    os.environ.update(env)


def _release_if_needed() -> None:
    limit = int(os.environ.get("IAMP_SWEEP_MAPS_LIMIT", MAPS_LIMIT))
    if memory_maps() > limit:
        import jax

        jax.clear_caches()
        _STATE["clears"] += 1


def _maybe_die() -> None:
    path = os.environ.get(KILL_ENV)
    if path and not os.path.exists(path):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            return
        os.close(fd)
        import signal

        os.kill(os.getpid(), signal.SIGKILL)


def _predictor(key: str, blob: bytes):
    from ..predict import IntentionPredictor

    cache = _STATE["predictors"]
    if key not in cache:
        with tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "predictor.npz")
            with open(path, "wb") as f:
                f.write(blob)
            cache[key] = IntentionPredictor.load(path)
    return cache[key]


def _scene(sc, config):
    from ..sim._workspace import build_scene, workspace

    key = (sc.arrangement, str(sc.task_order), sc.robot, config.execution, config.contacts)
    cache = _STATE["scenes"]
    if key not in cache:
        ws = workspace(sc.task, sc.robot)
        scene = build_scene(ws, mode=config.execution) if config.contacts else None
        cache[key] = (ws, scene)
    return cache[key]


def _episode(task: dict, blob: bytes) -> dict:
    """One arm of one seed, exactly as ``sim.run_scenario`` runs it."""
    import dataclasses

    from ..human import synthetic
    from ..sim._loop import run_episode
    from ..sim._reproduce import arm_loop, policy_chooser

    sc, config, seed, arm = task["scenario"], task["config"], task["seed"], task["arm"]
    pred = _predictor(task["predictor_key"], blob)
    ws, scene = _scene(sc, config)
    loop = dataclasses.replace(config.loop, delta=sc.delta)
    subject = synthetic.draw_subject(ws.task, seed=10_000 + seed, name=f"sim{seed}")
    ep = run_episode(
        ws, pred, sc.task_order, subject=subject, scene=scene,
        choose=policy_chooser(task["table"]), behaviour=sc.behaviour,
        config=arm_loop(loop, arm), seed=seed,
    )  # fmt: skip
    fetches = [f.to_json() for f in ep.fetches if f.after is not None]
    return dict(metrics=ep.metrics.to_json(), fetches=fetches if arm == "pred" else [])


def _plan(task: dict) -> dict:
    """One plan of a ``PlanGrid`` cell: the status, the bound, the clearance to the mean
    forearm and (with ``mc_samples``) the sampled whole-body collision probability."""
    import jax
    import numpy as np

    from .. import plan as jit_plan
    from .. import planner

    config = task["config"]
    problem = planner.crossing_problem(
        n_waypoints=config.n_waypoints, delta=task["delta"], **dict(task["problem_args"])
    )
    res = jit_plan(problem, config=config)  # one program per config, delta is traced
    S = np.asarray(jax.vmap(problem.robot.spheres)(res.trajectory))
    S = S[:, np.asarray(problem.robot.sphere_moving)]
    mu = np.asarray(problem.human.means[0])
    gap = np.linalg.norm(S[:, :, None, :3] - mu[:, None], axis=-1) - S[:, :, None, 3]
    gap = float((gap - np.asarray(problem.human.radii)).min())
    out = dict(
        status=res.status_name, max_bound=float(res.max_bound), clearance_m=gap,
        cost=float(res.cost), trajectory=np.asarray(res.trajectory).tolist(),
        times=np.asarray(res.times).tolist(),
    )  # fmt: skip
    n = int(task["mc_samples"])
    if n:
        t = np.asarray(problem.times)
        ts = np.unique(np.concatenate([np.linspace(a, b, 9) for a, b in zip(t, t[1:])]))
        p, _ = planner.monte_carlo_collision(problem, res.trajectory, ts, n_samples=n, seed=0)
        out["mc_body"] = float(np.max(p))
    return out


def run_cell(task: dict, blob: bytes = b"") -> dict:
    """Run one cell (``task["kind"]``: "episode" or "plan"); returns its figures with the
    host, process, wall time and how many cells this worker served before it.

    Args:
      task: the cell's inputs (``_engine`` builds them).
      blob: the episode's predictor, as the bytes of its ``.npz`` (loaded once per worker
        and predictor).
    """
    _release_if_needed()
    _maybe_die()
    t0 = time.perf_counter()
    out = _episode(task, blob) if task["kind"] == "episode" else _plan(task)
    _STATE["cells"] += 1
    out.update(
        host=socket.gethostname(), pid=os.getpid(), wall_s=time.perf_counter() - t0,
        worker_cells=_STATE["cells"], worker_clears=_STATE["clears"],
    )  # fmt: skip
    return out
