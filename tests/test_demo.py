"""The demo's contact and near-miss events and the GIF's overlay, on hand-made episodes."""

from __future__ import annotations

import dataclasses

import numpy as np

from iamp_jax import _demo
from iamp_jax.sim import Episode, HandRecord, StepRecord


def _episode(**kw):
    base = dict(metrics=None, times=np.arange(5) * 0.05, q=np.zeros((5, 7)))
    return Episode(**(base | kw))


def test_contacts_and_near_misses_are_runs_of_physics_steps():
    dt = 0.01
    # near (0 < d < 3 cm) at steps 1-2 and 5; contact (d <= 0) at step 4
    d = np.array([0.10, 0.02, 0.02, 0.10, -0.01, 0.01, 0.50])
    ep = _episode(min_distance=d, contact_times=np.array([0.05]))
    ev = _demo.near_misses(ep, dt)
    assert ev["contacts"] == 1 and np.allclose(ev["contact_s"], [0.05])
    assert ev["near_misses"] == 2 and np.allclose(ev["near_miss_s"], [0.02, 0.06])
    none = _demo.near_misses(_episode(min_distance=np.full(4, 0.2)), dt)
    assert none["contacts"] == 0 and none["near_misses"] == 0


def test_the_gif_draws_the_likely_hypotheses_and_the_committed_track():
    n_f = 30
    pose = np.zeros((n_f, 10, 3))
    rec = HandRecord(
        k=0, mean=pose, sd=pose, cv=pose, hold=pose[0],
        proba=np.array([0.9, 0.02]),  # the second hypothesis is too unlikely to draw
        hands_mean=np.zeros((2, n_f, 2, 3)),
        hands_sd=np.full((2, n_f, 2, 3), 0.04),
    )  # fmt: skip
    path = np.ones((10, 3))
    steps = [
        StepRecord(t=0.0, what="pick", hand=rec, track_flange=path),
        StepRecord(t=0.5, what="pick", track_flange=2 * path),
    ]
    ep = _episode(steps=steps)
    early = _demo._markers(ep, 0.2)
    hands = [m for m in early if m[1] > 0.015]
    assert len(hands) == 2 * 2  # one hypothesis, two leads, two hands
    assert all(abs(m[1] - 0.08) < 1e-9 for m in hands)  # radius 2 sd
    assert len(early) - len(hands) == 10 and np.allclose(early[-1][0], 1.0)
    late = _demo._markers(ep, 0.6)  # the newer track, the latest prediction
    assert np.allclose(late[-1][0], 2.0) and len(late) == 14
    steps[0] = dataclasses.replace(steps[0], hand=dataclasses.replace(rec, waiting=True))
    ep = _episode(steps=steps)  # a waiting person is drawn by the scene alone
    assert len(_demo._markers(ep, 0.2)) == 10
