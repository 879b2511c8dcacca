"""Where a sweep's cells run: in this process, a local process pool, or Ray.

Every backend has the same three calls: ``submit(key, task, blob)``, ``next_done()`` (the
next finished cell as ``(key, result)``, its retries done) and ``close()``; and it reports
its ``name`` and ``workers``.

- ``InProcess``: one cell after the other here (the reference run, and notebooks);
- ``LocalPool``: ``concurrent.futures.ProcessPoolExecutor``, one worker per core by
  default, started with ``spawn`` (JAX is not fork-safe). A worker that dies breaks the
  pool (``BrokenProcessPool``): the pool is recreated and every unfinished cell is
  submitted again (a cell is tried at most ``1 + max_retries`` times);
- ``RayBackend``: Ray tasks (``max_retries``) on a cluster (``address``, else
  ``RAY_ADDRESS``, else a local instance of ``workers`` CPUs). Ray reuses its worker
  processes, so each compiles once and serves many cells. An address that does not
  answer is a ValueError within seconds (a TCP probe before ``ray.init``).
"""

from __future__ import annotations

import os
import socket
from collections import deque

from ._worker import driver_env, init_worker, run_cell

__all__ = ["InProcess", "LocalPool", "RayBackend", "make_backend", "BACKENDS"]

BACKENDS = ("local", "ray", "inprocess")
"""The backend names ``make_backend`` knows."""


class InProcess:
    """Run each cell here, when ``next_done`` asks (module docstring)."""

    name = "inprocess"

    def __init__(self):
        self.workers = 1
        self._queue: deque = deque()

    def submit(self, key, task, blob=b""):
        self._queue.append((key, task, blob))

    def pending(self) -> int:
        return len(self._queue)

    def next_done(self):
        key, task, blob = self._queue.popleft()
        return key, run_cell(task, blob)

    def close(self):
        self._queue.clear()


class LocalPool:
    """A ``spawn`` process pool of ``workers`` processes (module docstring)."""

    name = "local"

    def __init__(self, workers: int | None = None, max_retries: int = 2):
        self.workers = int(workers or os.cpu_count() or 1)
        if self.workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}.")
        self.max_retries = int(max_retries)
        self._inflight: dict = {}  # future -> (key, task, blob)
        self._tries: dict = {}
        self._pool = None
        self._ready: deque = deque()
        self.restarts = 0

    def _start(self):
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        self._pool = ProcessPoolExecutor(
            max_workers=self.workers, mp_context=mp.get_context("spawn"),
            initializer=init_worker, initargs=(driver_env(),),
        )  # fmt: skip

    def submit(self, key, task, blob=b""):
        if self._pool is None:
            self._start()
        self._tries[key] = self._tries.get(key, 0) + 1
        self._inflight[self._pool.submit(run_cell, task, blob)] = (key, task, blob)

    def pending(self) -> int:
        return len(self._inflight) + len(self._ready)

    def next_done(self):
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        while not self._ready:
            done, _ = wait(list(self._inflight), return_when=FIRST_COMPLETED)
            broken = False
            for fut in done:
                try:
                    result = fut.result()
                except BrokenProcessPool:
                    broken = True
                    continue
                self._ready.append((self._inflight.pop(fut)[0], result))
            if broken:
                self._restart()
        return self._ready.popleft()

    def _restart(self):
        """A worker died: keep what finished, a new pool, every other cell again."""
        lost = []
        for fut, item in self._inflight.items():
            if fut.done() and fut.exception() is None:
                self._ready.append((item[0], fut.result()))
            else:
                lost.append(item)
        self._inflight.clear()
        self._pool.shutdown(wait=False, cancel_futures=True)
        self._pool = None
        self.restarts += 1
        for key, task, blob in lost:
            if self._tries[key] > self.max_retries:
                raise RuntimeError(
                    f"cell {key} was lost with its worker {self._tries[key]} times; see the "
                    "worker's log (out of memory?) and rerun: the cells done are kept."
                )
            self.submit(key, task, blob)

    def close(self):
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


def _probe(address: str, timeout_s: float = 3.0) -> None:
    """ValueError unless a TCP connection to ``host:port`` opens within ``timeout_s``."""
    hostport = address.split("://", 1)[-1]
    host, sep, port = hostport.rpartition(":")
    if not sep or not port.isdigit() or not host:
        raise ValueError(
            f"Ray address {address!r} is not HOST:PORT (e.g. 10.0.0.5:6379, or "
            "ray://HOST:10001 for a Ray client)."
        )
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            pass
    except OSError as e:
        raise ValueError(
            f"cannot reach the Ray cluster at {address} ({e.strerror or e}); start it with "
            "`ray start --head` there, check the address and port (the head's GCS port, "
            "default 6379), or leave --address out to run a local Ray instance."
        ) from None


class RayBackend:
    """Ray tasks, on a cluster or a local instance (module docstring)."""

    name = "ray"

    def __init__(self, workers: int | None = None, address: str | None = None,
                 max_retries: int = 2):  # fmt: skip
        try:
            import ray
        except ImportError as e:
            raise ValueError("the ray backend needs Ray: pip install 'iamp-jax[ray]'.") from e
        self._ray = ray
        address = address or os.environ.get("RAY_ADDRESS") or None
        env = {"env_vars": driver_env()}
        if address and address != "auto":
            _probe(address)
        if not ray.is_initialized():
            kw = dict(include_dashboard=False, log_to_driver=False, runtime_env=env)
            if address:
                ray.init(address=address, **kw)
            else:
                ray.init(num_cpus=int(workers or os.cpu_count() or 1), **kw)
            self._owns = True
        else:
            self._owns = False
        self.workers = int(ray.cluster_resources().get("CPU", 1))
        self._remote = ray.remote(num_cpus=1, max_retries=int(max_retries))(run_cell)
        self._inflight: dict = {}  # ref -> key
        self._blobs: dict = {}  # id(blob) -> (blob, ObjectRef), put once

    def _blob_ref(self, blob: bytes):
        hit = self._blobs.get(id(blob))
        if hit is None or hit[0] is not blob:
            hit = (blob, self._ray.put(blob))
            self._blobs[id(blob)] = hit
        return hit[1]

    def submit(self, key, task, blob=b""):
        self._inflight[self._remote.remote(task, self._blob_ref(blob))] = key

    def pending(self) -> int:
        return len(self._inflight)

    def next_done(self):
        (ref,), _ = self._ray.wait(list(self._inflight), num_returns=1)
        key = self._inflight.pop(ref)
        try:
            return key, self._ray.get(ref)
        except self._ray.exceptions.WorkerCrashedError as e:
            raise RuntimeError(
                f"cell {key} was lost with its Ray worker after every retry; rerun: the "
                "cells done are kept."
            ) from e

    def close(self):
        self._inflight.clear()
        self._blobs.clear()
        if self._owns:
            self._ray.shutdown()


def make_backend(name: str, workers: int | None = None, address: str | None = None):
    """The backend called ``name`` ("local", "ray" or "inprocess")."""
    if name not in BACKENDS:
        raise ValueError(f"unknown backend {name!r}; choose from {BACKENDS}.")
    if workers is not None and int(workers) < 1:
        raise ValueError(f"workers must be >= 1, got {workers}.")
    if address and name != "ray":
        raise ValueError(f"--address is the Ray cluster's; it needs --backend ray, not {name!r}.")
    if name == "inprocess":
        return InProcess()
    if name == "local":
        return LocalPool(workers)
    return RayBackend(workers, address)
