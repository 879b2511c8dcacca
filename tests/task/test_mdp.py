"""The MDP task planner: task model, eq. 5 reward, simulator, Q-learning (paper III.A, IV.B)."""

from __future__ import annotations

import doctest

import numpy as np
import pytest

import iamp_jax.task._qlearning as qlearning_module
from iamp_jax.task import (
    DelayModel,
    QLearningConfig,
    QTable,
    RewardWeights,
    TaskModel,
    TaskOrder,
    TaskSimulator,
    prep_reward,
    q_learning,
    q_learning_tabular,
    task_reward,
    uniform_next_proba,
    upcoming_proba,
    value_iteration,
)


def no_delay():
    """Simulator keywords for a fresh delay model without default delays."""
    return dict(delays=DelayModel(default_prob=0.0))


# --------------------------------------------------------------------------- task model
def test_states_and_options_hand_counted():
    m = TaskModel("0->1")
    assert m.human_actions == (0, 1) and m.robot_actions == (0, 1)
    assert m.needs == {0: (0,), 1: (1,)}
    # human done sets {}, {0}, {0,1}, each needing its Fetch: 4 + 2 + 1 states
    assert len(m.states()) == 7 and m.states()[0] == m.initial == (0, 0, 0, 0)
    assert len(TaskModel("(0,1)").states()) == 9  # H subset of R: 3^2
    p = (0, 0, 1, 0)  # Fetch_0 done, nothing taken
    assert m.robot_options(p) == (1,) and m.human_options(p) == (0,)
    assert m.human_ready(p) == (0,) and m.human_ready(m.initial) == ()
    assert not m.is_terminal(p) and m.is_terminal((1, 1, 1, 1))
    np.testing.assert_array_equal(m.prep, np.eye(2))
    with pytest.raises(ValueError, match="cannot be reached"):
        m.state_index((1, 0, 0, 0))  # Take_0 before Fetch_0
    with pytest.raises(ValueError, match="m_h \\+ m_r = 4 counts"):
        m.robot_options((0, 0, 1))


def test_custom_ids_needs_and_robot_needs():
    m = TaskModel(TaskOrder.parse("(1,5)->(2,6)"), robot_actions=(5, 1, 6, 2, 9))
    assert m.human_actions == (1, 2, 5, 6) and m.n_robot == 5
    assert m.prep.shape == (4, 5) and m.prep[0, 1] == 1 and m.prep[:, 4].sum() == 0
    # Fetch_1 may start only once the person took object 5 (its spot is then free)
    m = TaskModel("(1,5)->(2,6)", human_actions=(1, 5, 2, 6))
    assert m.human_actions == (1, 5, 2, 6) and m.prep[1, 1] == 1  # Take_5 needs Fetch_5
    np.testing.assert_allclose(uniform_next_proba(m, [0, 0, 0, 0]), [0.5, 0.5, 0, 0])
    with pytest.raises(ValueError, match="must list each action of the task order"):
        TaskModel("(1,5)->(2,6)", human_actions=(1, 5, 2))
    m = TaskModel("5->1", robot_needs={1: 5})
    assert m.robot_options(m.initial) == (5,)
    assert m.robot_options((0, 1, 0, 1)) == (1,)


def test_task_model_errors():
    with pytest.raises(ValueError, match="lists an id twice"):
        TaskModel("0->1", robot_actions=(0, 0, 1))
    with pytest.raises(ValueError, match=r"needs\[0\] = 7 is not a robot action id"):
        TaskModel("0->1", needs={0: 7})
    with pytest.raises(ValueError, match="needs has the key 3, which is not a human"):
        TaskModel("0->1", needs={3: 0})
    with pytest.raises(ValueError, match=r"prep must have shape \(m_h, m_r\) = \(2, 2\)"):
        TaskModel("0->1", prep=np.ones((2, 3)))
    with pytest.raises(ValueError, match="prep contains NaN"):
        TaskModel("0->1", prep=[[1, np.nan], [0, 1]])
    with pytest.raises(ValueError, match="spec string"):
        TaskModel(3)
    # Fetch_0 needs Take_1, Take_1 comes after Take_0, which needs Fetch_0: a cycle.
    with pytest.raises(ValueError, match="the task is impossible.*robot 0 waits for human"):
        TaskModel("0->1", robot_needs={0: 1})
    with pytest.raises(ValueError, match="remove one from needs or robot_needs"):
        TaskModel("(0,1)", robot_needs={0: 0})


# --------------------------------------------------------------------------- reward
def test_prep_prefers_the_predicted_next_action():
    m = TaskModel.from_order("random", range(4))
    take_2 = lambda h: np.eye(4)[2]  # noqa: E731
    r = [prep_reward(m, m.initial, a, take_2) for a in m.robot_actions]
    assert r == [0.0, 0.0, 1.0, 0.0]
    table = q_learning(m, TaskSimulator(m, **no_delay()), QLearningConfig(episodes=1000), take_2)
    assert table.policy(m.initial) == 2
    # default: uniform over what the order allows next (eq. 5 with the uniform prior)
    o = TaskModel("(0,1)->(2,3)")
    np.testing.assert_allclose(uniform_next_proba(o, [0, 0, 0, 0]), [0.5, 0.5, 0, 0])
    np.testing.assert_allclose(uniform_next_proba(o, [1, 1, 0, 0]), [0, 0, 0.5, 0.5])
    assert prep_reward(o, o.initial, 1) == 0.5 and prep_reward(o, o.initial, 3) == 0.0
    w = RewardWeights(prep=2.0, delay=0.5)
    assert task_reward(o, o.initial, 0, 3.0, weights=w) == pytest.approx(2 * 0.5 - 0.5 * 3)


def test_upcoming_proba_skips_prepared_actions():
    m = TaskModel("0->1->2->3")
    # Fetch_0 and Fetch_1 done, nothing taken: the next action the robot can help is Take_2
    p = (0, 0, 0, 0, 1, 1, 0, 0)
    np.testing.assert_allclose(upcoming_proba(m, p), [0, 0, 1, 0])
    assert prep_reward(m, p, 2) == 0.0 and prep_reward(m, p, 2, lookahead=True) == 1.0
    o = TaskModel("(0,1)->(2,3)")
    np.testing.assert_allclose(upcoming_proba(o, (0, 0, 0, 0, 1, 0, 0, 0)), [0, 1, 0, 0])
    np.testing.assert_allclose(upcoming_proba(o, (0, 0, 0, 0, 1, 1, 0, 0)), [0, 0, 0.5, 0.5])


def test_reward_errors():
    m = TaskModel("0->1")
    with pytest.raises(ValueError, match=r"must return \(2,\) probabilities"):
        prep_reward(m, m.initial, 0, lambda h: np.ones(3) / 3)
    with pytest.raises(ValueError, match="normalise it"):
        prep_reward(m, m.initial, 0, lambda h: np.array([0.9, 0.9]))
    with pytest.raises(ValueError, match="robot action 4 is not one of"):
        prep_reward(m, m.initial, 4)
    with pytest.raises(ValueError, match="delay_s must be a finite number"):
        task_reward(m, m.initial, 0, -1.0)
    with pytest.raises(ValueError, match="RewardWeights.delay must be finite"):
        RewardWeights(delay=np.inf)


# --------------------------------------------------------------------------- simulator
def test_simulator_timing_hand_computed():
    m = TaskModel("0->1")
    sim = TaskSimulator(m, human_duration_s=1.0, robot_duration_s=2.0, spread=0.0, **no_delay())
    ep = sim.episode(lambda p: m.robot_options(p)[0], np.random.default_rng(0))
    # Fetch_0 0-2 s, Take_0 2-3 s, Fetch_1 2-4 s, Take_1 4-5 s; the person waits 2 + 1 s.
    assert ep.completion_s == pytest.approx(5.0) and ep.human_wait_s == pytest.approx(3.0)
    assert ep.human_order == (0, 1) and ep.robot_order == (0, 1) and ep.delay_s == 0
    t0, t1 = ep.transitions
    assert (t0.p, t0.a_r, t0.p_next) == ((0, 0, 0, 0), 0, (0, 0, 1, 0))
    assert (t1.p, t1.a_r, t1.p_next) == ((0, 0, 1, 0), 1, (1, 0, 1, 1))
    assert t0.reward == t1.reward == 1.0  # each fetch precedes the person's next take
    # a recorded delay lengthens the fetch and enters the reward as -d
    sim.delays.record((0, 0, 1, 0), 1, 1.5)
    ep = sim.episode(lambda p: m.robot_options(p)[0], np.random.default_rng(0))
    assert ep.completion_s == pytest.approx(6.5) and ep.transitions[1].reward == -0.5
    with pytest.raises(ValueError, match="it must pick one of model.robot_options"):
        sim.episode(lambda p: 1, np.random.default_rng(0))


def test_delay_model_back_off_and_errors():
    d = DelayModel(default_prob=1.0, default_mean_s=2.0)
    p = (0, 0, 0, 0)
    assert d.source(p, 0) == "default" and d.mean(p, 0) == 2.0
    d.record(p, 0, 4.0)
    assert d.source(p, 0) == "exact" and d.source((0, 0, 1, 0), 0) == "action"
    assert d.source(p, 1) == "default" and DelayModel(pool_actions=False).source(p, 0) == "default"
    assert d.sample((0, 0, 1, 0), 0, np.random.default_rng(0)) == 4.0
    np.testing.assert_array_equal(d.measured(p, 0), [4.0])
    with pytest.raises(ValueError, match="finite number of seconds >= 0"):
        d.record(p, 0, -1.0)
    with pytest.raises(ValueError, match=r"default_prob must lie in \[0, 1\]"):
        DelayModel(default_prob=2.0)
    with pytest.raises(ValueError, match="lacks the actions"):
        TaskSimulator(TaskModel("0->1"), human_duration_s={0: 1.0})
    with pytest.raises(ValueError, match="durations > 0 s"):
        TaskSimulator(TaskModel("0->1"), robot_duration_s=0.0)


# --------------------------------------------------------------------------- learning
def _random_mdp(seed, S=6, A=3):
    rng = np.random.default_rng(seed)
    T = rng.dirichlet(np.ones(S) * 0.5, size=(S, A))
    R = rng.uniform(-1, 1, (S, A))
    valid = np.ones((S, A), bool)
    valid[1, 2] = valid[3, 0] = False
    valid[S - 1] = False  # absorbing end state
    return T, R, valid


def test_value_iteration_hand_computed():
    # state 0: action 0 pays 1 and stays (Q = 1 / (1 - gamma) = 2), action 1 ends (Q = 0.5)
    T = np.zeros((2, 2, 2))
    T[0, 0, 0] = T[0, 1, 1] = T[1, :, 1] = 1
    R = np.array([[1.0, 0.5], [0, 0]])
    q = value_iteration(T, R, 0.5, valid=[[True, True], [False, False]])
    np.testing.assert_allclose(q[0], [2.0, 0.5])
    assert np.all(q[1] == -np.inf)
    with pytest.raises(ValueError, match="probability distribution"):
        value_iteration(T * 2, R, 0.5)
    with pytest.raises(ValueError, match="0 <= gamma < 1"):
        value_iteration(T, R, 1.0)


@pytest.mark.parametrize("schedule", ["visits", "constant"])
def test_q_learning_matches_value_iteration(schedule):
    T, R, valid = _random_mdp(2)
    q_star = value_iteration(T, R, 0.5, valid)
    cfg = QLearningConfig(epsilon=0.5, episodes=3000, seed=1, alpha_schedule=schedule)
    table = q_learning_tabular(T, R, cfg, valid=valid, horizon=20)
    ok = valid[:-1]
    err = np.abs(table.q[:-1][ok] - q_star[:-1][ok]).max()
    assert err < 0.1, err
    vi_policy = np.argmax(q_star[:-1], 1)
    assert [table.policy((s,)) for s in range(len(T) - 1)] == vi_policy.tolist()
    # the test can tell: the greedy actions beat the runner-up by more than the error
    gaps = np.sort(q_star[:-1], 1)
    assert np.min(gaps[:, -1] - gaps[:, -2]) > 2 * err
    assert np.all(table.q[~valid] == -np.inf) and table.visits[:-1][ok].min() > 0
    # deterministic transitions: Q-learning converges to the optimum itself
    D = np.eye(len(T))[np.argmax(T, -1)]
    q_det = value_iteration(D, R, 0.5, valid)
    table = q_learning_tabular(D, R, cfg, valid=valid, start=None, horizon=20)
    np.testing.assert_allclose(table.q[:-1][ok], q_det[:-1][ok], atol=1e-3)


def test_sequential_task_learns_delivery_order_and_cuts_waiting():
    m = TaskModel("0->1->2->3")
    sim = TaskSimulator(m, **no_delay())
    table = q_learning(m, sim, QLearningConfig(episodes=1000))
    learned, rand = [], []
    for seed in range(30):
        ep = sim.episode(table.policy, np.random.default_rng(seed))
        assert ep.robot_order == (0, 1, 2, 3)
        learned.append(ep.human_wait_s)
        pick = np.random.default_rng(100 + seed)
        ep = sim.episode(
            lambda p, pick=pick: pick.choice(m.robot_options(p)), np.random.default_rng(seed)
        )
        rand.append(ep.human_wait_s)
    assert np.mean(learned) < 0.8 * np.mean(rand)
    # lower bound: 3 s for Fetch_0, then each 3 s fetch outlasts the 2 s take by 1 s
    assert 6.0 <= np.mean(learned) < 6.9


def test_recorded_delays_are_avoided():
    m = TaskModel("(0,1)")  # Fetch_0 or Fetch_1 first: equally good without delays
    for slow, fast in [(0, 1), (1, 0)]:
        sim = TaskSimulator(m, delays=DelayModel(default_prob=0.0, pool_actions=False))
        for d in (4.0, 5.0, 6.0):
            sim.delays.record(m.initial, slow, d)
        table = q_learning(m, sim, QLearningConfig(episodes=400))
        assert table.policy(m.initial) == fast
        assert table.values(m.initial)[slow] < table.values(m.initial)[fast] - 2


def test_online_update_matches_the_formula():
    m = TaskModel("0->1")
    t = QTable.from_model(m)
    p1 = (0, 0, 1, 0)
    t.q[t.index(p1), 1] = 2.0
    new = t.update(m.initial, 0, 1.0, p1, alpha=0.1, gamma=0.5)
    assert new == pytest.approx(0.9 * 0 + 0.1 * (1.0 + 0.5 * 2.0))
    assert t.value((1, 1, 1, 1)) == 0.0  # absorbing: no robot action left
    with pytest.raises(ValueError, match="cannot be taken in state"):
        t.update(p1, 0, 1.0, p1)
    with pytest.raises(ValueError, match="is not in this QTable"):
        t.policy((0, 0, 0))
    with pytest.raises(ValueError, match="no robot action can be taken"):
        t.policy((1, 1, 1, 1))
    with pytest.raises(ValueError, match=r"alpha must lie in \(0, 1\]"):
        QLearningConfig(alpha=0.0)
    with pytest.raises(ValueError, match="episodes must be a positive integer"):
        QLearningConfig(episodes=0)
    other = TaskModel("1->0")
    with pytest.raises(ValueError, match="build the simulator with TaskSimulator"):
        q_learning(m, TaskSimulator(TaskModel("(0,1)")))
    with pytest.raises(ValueError, match="start from QTable.from_model"):
        q_learning(other, TaskSimulator(other), table=QTable.from_model(TaskModel("(0,1)")))


def test_docstring_example():
    res = doctest.testmod(qlearning_module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert res.attempted > 0 and res.failed == 0


# --------------------------------------------------------------------------- I/O
def test_save_load_round_trip_and_bad_files(tmp_path):
    m = TaskModel("(0,1)->(2,3)")
    table = q_learning(m, TaskSimulator(m), QLearningConfig(episodes=50), progress=True)
    path = tmp_path / "q.npz"
    table.save(path)
    back = QTable.load(path, model=m)
    assert back.states == table.states and back.actions == table.actions
    np.testing.assert_array_equal(back.q, table.q)  # -inf entries included
    assert all(back.policy(p) == table.policy(p) for p in m.states() if m.robot_options(p))

    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip file at all")
    with pytest.raises(ValueError, match="not a readable QTable .npz file"):
        QTable.load(bad)
    bad.write_bytes(path.read_bytes()[:200])
    with pytest.raises(ValueError, match="not a readable QTable"):
        QTable.load(bad)
    np.save(tmp_path / "one.npy", np.zeros(3))
    with pytest.raises(ValueError, match="single array, not an .npz"):
        QTable.load(tmp_path / "one.npy")
    with pytest.raises(ValueError, match="learned for a different task"):
        QTable.load(path, model=TaskModel("0->1->2->3"))
    data = dict(np.load(path))
    np.savez(bad, **{**data, "version": np.array(99)})
    with pytest.raises(ValueError, match="format version 99; this iamp_jax reads version 1"):
        QTable.load(bad)
    np.savez(bad, **{k: v for k, v in data.items() if k != "q"})
    with pytest.raises(ValueError, match=r"lacks \['q'\]"):
        QTable.load(bad)
    np.savez(bad, **{**data, "q": data["q"][:, :2]})
    with pytest.raises(ValueError, match="corrupt QTable: q must have shape"):
        QTable.load(bad)
    np.savez(bad, **{**data, "q": np.full_like(data["q"], np.nan)})
    with pytest.raises(ValueError, match="q contains NaN"):
        QTable.load(bad)
