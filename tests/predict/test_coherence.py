"""Temporal coherence (eq. 1): hand-computed histograms and the back-off."""

from __future__ import annotations

import numpy as np
import pytest

from iamp_jax.predict import TemporalCoherence


def seq(order, frames=3):
    return np.repeat(np.asarray(order), frames)


def test_paper_example_01_then_23():
    # "(0,1)->(2,3)": orders 0123, 0132, 1023, 1032; here 0123 twice, the others once.
    data = [
        seq([0, 1, 2, 3]),
        seq([0, 1, 2, 3]),
        seq([0, 1, 3, 2]),
        seq([1, 0, 2, 3]),
        seq([1, 0, 3, 2]),
    ]
    tc = TemporalCoherence(4).fit(data)
    # p = {} and c = 0: the next action is always 1 (3 frames x 3 sequences)
    np.testing.assert_array_equal(tc.histogram([0, 0, 0, 0], 0), [0, 9, 0, 0])
    r = tc.predict([0, 0, 0, 0], 0)
    assert r.source == "exact"
    np.testing.assert_allclose(r.proba, [0, 1, 0, 0])
    # p = {0} and c = 1: next is 2 in two sequences, 3 in one
    np.testing.assert_array_equal(tc.histogram([1, 0, 0, 0], 1), [0, 0, 6, 3])
    np.testing.assert_allclose(tc.predict([1, 0, 0, 0], 1).proba, [0, 0, 2 / 3, 1 / 3])
    # p = {1} and c = 0: next is 2 once, 3 once
    np.testing.assert_allclose(tc.predict([0, 1, 0, 0], 0).proba, [0, 0, 0.5, 0.5])
    # the last action has no next action: nothing counted
    assert tc.histogram([1, 1, 1, 0], 3) is None


def test_backoff_levels():
    tc = TemporalCoherence(4).fit([seq([0, 1, 2, 3]), seq([0, 2, 1, 3])])
    # unseen (p, c) = ({2}, 1), but c = 1 was seen (next 2 once, next 3 once): pool over
    # progress states and drop the completed action 2
    r = tc.predict([0, 0, 1, 0], 1)
    assert r.source == "current"
    np.testing.assert_allclose(r.proba, [0, 0, 0, 1])
    # never seen as current (3 is always last): uniform over open actions
    r = tc.predict([1, 0, 0, 0], 3)
    assert r.source == "uniform"
    np.testing.assert_allclose(r.proba, [0, 0.5, 0.5, 0])


def test_bad_input():
    with pytest.raises(ValueError, match="at least one label sequence"):
        TemporalCoherence(3).fit([])
    tc = TemporalCoherence(3).fit([seq([0, 1, 2])])
    with pytest.raises(ValueError, match=r"progress must have shape \(3,\)"):
        tc.predict([0, 0], 0)
    with pytest.raises(ValueError, match="outside"):
        tc.predict([0, 0, 0], 5)
    with pytest.raises(ValueError, match="n_actions"):
        TemporalCoherence(2).fit([seq([0, 1, 2])])
