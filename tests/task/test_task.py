"""Partial-order task specs and progress states."""

from __future__ import annotations

import numpy as np
import pytest

from iamp_jax.task import TaskOrder, next_actions, progress_states, segments


def test_parse_paper_notation():
    o = TaskOrder.parse("(0,1)->(2,3)")
    assert o.groups == ((0, 1), (2, 3)) and str(o) == "(0,1)->(2,3)"
    assert sorted(o.orders()) == [(0, 1, 2, 3), (0, 1, 3, 2), (1, 0, 2, 3), (1, 0, 3, 2)]
    assert TaskOrder.parse("0->1->2->3").orders() == [(0, 1, 2, 3)]
    assert len(TaskOrder.parse("random", actions=range(4)).orders()) == 24
    assert len(TaskOrder.parse("0->(1,2)->3").orders()) == 2
    assert o.allowed_next({0}) == (1,) and o.allowed_next({0, 1}) == (2, 3)


def test_parse_errors():
    with pytest.raises(ValueError, match="cannot parse task order"):
        TaskOrder.parse("(0,1)=>(2)")
    with pytest.raises(ValueError, match="appears twice"):
        TaskOrder.parse("0->0")
    with pytest.raises(ValueError, match="needs the list of actions"):
        TaskOrder.parse("random")


def test_sampling_respects_order_and_preference():
    o = TaskOrder.parse("(0,1)->(2,3)")
    rng = np.random.default_rng(0)
    draws = [o.sample(rng) for _ in range(200)]
    assert set(draws) == set(o.orders())
    pref = {0: 0.0, 1: 5.0, 2: 5.0, 3: 0.0}
    strong = [o.sample(rng, pref, strength=5.0) for _ in range(100)]
    assert sum(s == (1, 0, 2, 3) for s in strong) > 90


def test_progress_states_hand_computed():
    labels = [2, 2, 0, 0, 0, 1, 3, 3]
    p = progress_states(labels, 4)
    np.testing.assert_array_equal(p[0], [0, 0, 0, 0])
    np.testing.assert_array_equal(p[2], [0, 0, 1, 0])
    np.testing.assert_array_equal(p[5], [1, 0, 1, 0])
    np.testing.assert_array_equal(p[7], [1, 1, 1, 0])
    np.testing.assert_array_equal(next_actions(labels), [0, 0, 1, 1, 1, 3, -1, -1])
    assert segments(labels) == [(2, 0, 2), (0, 2, 5), (1, 5, 6), (3, 6, 8)]
    with pytest.raises(ValueError, match="non-empty"):
        segments([])
