"""The reproduction's aggregation on hand-made episodes (no closed loop): the typed
episode figures and their JSON, paired per-seed ratios with bootstrap CIs, one task
policy for every arm of a seed, blocks of seeds, and the table."""

from __future__ import annotations

import ast
import dataclasses
import inspect
import json
from types import SimpleNamespace

import numpy as np
import pytest

from iamp_jax import metrics, sim, task
from iamp_jax.sim import _metrics, _reproduce


def _episode(**figures) -> sim.EpisodeMetrics:
    base = {k: 1.0 for k in sim.EpisodeMetrics.scalars()}
    base.update(contacts=0, compiles=0, plan_steps=10, finished=True)
    base.update(figures)
    return sim.EpisodeMetrics(**base, fetch_order=(0, 1), person_order=(1, 0))


def _arms(pred, nopred, blind=None, key="smoothness"):
    arms = {"pred": pred, "nopred": nopred} | ({} if blind is None else {"blind": blind})
    return {arm: [_episode(**{key: v}) for v in vals] for arm, vals in arms.items()}


# ---- EpisodeMetrics -------------------------------------------------------------------


def test_episode_metrics_fields_json_and_docstrings():
    m = _episode(smoothness=0.5, min_distance_m=float("nan"))
    d = m.to_json()
    names = [f.name for f in dataclasses.fields(sim.EpisodeMetrics)]
    assert list(d) == names  # the JSON keys are the fields, in order
    # the keys the CI checks, the demo and the README's tables read
    read = {
        "smoothness", "completion_s", "plan_ms_p50", "compiles", "contacts", "ok_fraction",
        "min_distance_m", "realtime_factor", "mhd_frames_cm", "accel_integral", "top1_share",
    }  # fmt: skip
    assert read <= set(d)
    assert d["fetch_order"] == [0, 1] and type(d["contacts"]) is int and d["finished"] is True
    assert "fetch_order" not in sim.EpisodeMetrics.scalars()
    assert "person_order" not in sim.EpisodeMetrics.scalars()
    again = sim.EpisodeMetrics.from_json(json.loads(json.dumps(d)))
    assert again.to_json()["smoothness"] == 0.5 and np.isnan(again.min_distance_m)
    assert again.fetch_order == (0, 1)
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.smoothness = 2.0
    del d["top1_share"]
    with pytest.raises(ValueError, match=r"lacks \['top1_share'\]: it was written by another"):
        sim.EpisodeMetrics.from_json(d)
    # every field carries a docstring
    tree = ast.parse(inspect.getsource(_metrics.EpisodeMetrics))
    body = tree.body[0].body
    documented = {
        a.target.id
        for a, b in zip(body, body[1:])
        if isinstance(a, ast.AnnAssign) and isinstance(b, ast.Expr)
        and isinstance(b.value.value, str)
    }  # fmt: skip
    assert documented == set(names)


def test_summarize_averages_the_scalars_and_leaves_out_nan():
    runs = [_episode(smoothness=1.0, contacts=2), _episode(smoothness=3.0, contacts=0)]
    runs.append(_episode(smoothness=float("nan"), contacts=1))
    s = sim.summarize(runs)
    assert set(s) == set(sim.EpisodeMetrics.scalars())
    assert s["smoothness"] == dict(mean=2.0, std=1.0)
    assert s["contacts"]["mean"] == 1.0
    assert np.isnan(sim.summarize([_episode(delay_s=float("nan"))])["delay_s"]["mean"])


# ---- paired per-seed ratios -----------------------------------------------------------


def test_paired_ratios_per_seed_with_the_bootstrap_ci_of_their_median():
    arms = _arms(pred=[1.0, 2.0, 4.0, 1.0], nopred=[3.0, 3.0, 3.0, 0.5], blind=[1.0, 1.0, 2.0, 1.0])
    out = sim.paired_ratios(arms)
    assert set(out) == set(sim.PAIRED) == {"smoothness", "accel_integral", "completion_s"}
    r = out["smoothness"]["nopred/pred"]
    assert r["per_seed"] == [3.0, 1.5, 0.75, 0.5]
    assert r["median"] == 1.125
    assert r["ci95"] == list(metrics.bootstrap_ci(np.array(r["per_seed"]), np.median))
    assert r["ci95"][0] <= r["median"] <= r["ci95"][1]
    assert out["smoothness"]["pred/blind"]["per_seed"] == [1.0, 2.0, 2.0, 1.0]
    assert out["completion_s"]["nopred/pred"]["per_seed"] == [1.0] * 4  # all 1.0 here
    assert sim.paired_ratios(arms) == out  # a fixed resampling seed: deterministic
    # without the baseline, only the ratio of the two arms
    two = sim.paired_ratios(_arms(pred=[1.0, 2.0], nopred=[2.0, 2.0]))
    assert set(two["smoothness"]) == {"nopred/pred"}


def test_paired_ratios_of_one_seed_undefined_seeds_and_unpaired_arms():
    one = sim.paired_ratios(_arms(pred=[2.0], nopred=[3.0]))["smoothness"]["nopred/pred"]
    assert one == dict(per_seed=[1.5], median=1.5, ci95=[1.5, 1.5])  # one seed: [x, x]
    # a zero or NaN denominator is no ratio: left out of the median and its CI
    r = sim.paired_ratios(_arms(pred=[0.0, np.nan, 2.0], nopred=[1.0, 1.0, 4.0]))
    r = r["smoothness"]["nopred/pred"]
    assert np.isnan(r["per_seed"][0]) and np.isnan(r["per_seed"][1]) and r["median"] == 2.0
    none = sim.paired_ratios(_arms(pred=[0.0], nopred=[1.0]))["smoothness"]["nopred/pred"]
    assert np.isnan(none["median"]) and all(np.isnan(none["ci95"]))
    arms = _arms(pred=[1.0, 2.0], nopred=[1.0])
    with pytest.raises(ValueError, match="arms ran different numbers of seeds"):
        sim.paired_ratios(arms)
    with pytest.raises(ValueError, match="figures of the same seeds"):
        sim.PairedRatio.of([1.0, 2.0], [1.0])


def test_table_row_records_the_seeds_episodes_and_paired_figures_and_prints_them():
    sc = sim.scenario("2x4")  # the longest order
    arms = _arms(pred=[1.0, 2.0, 4.0], nopred=[3.0, 3.0, 3.0], blind=[1.0, 1.0, 2.0])
    row = sim.table_row(sc, arms, seeds=[5, 6, 7], train_s=1.0)
    assert row["seeds"] == [5, 6, 7] and row["train_s"] == 1.0
    assert row["episodes"]["blind"][2] == arms["blind"][2].to_json()
    assert row["paired"]["smoothness"]["nopred/pred"]["median"] == 1.5
    assert json.loads(json.dumps(row))["pred"]["smoothness"]["mean"] == pytest.approx(7 / 3)
    text = sim.format_table([row, row])
    lines = text.splitlines()
    assert max(map(len, lines)) <= 160, max(map(len, lines))
    paired = [line for line in lines if line.startswith("2x4")][-1]
    ci = row["paired"]["smoothness"]["nopred/pred"]["ci95"]
    assert sc.order in paired and f"1.50 [{ci[0]:.2f}, {ci[1]:.2f}]" in paired
    assert "4.19" in paired  # the paper's ratio, 4.82 / 1.15
    assert "1.00 / 1.00 / 1.00" in paired  # the top 1 % shares
    with pytest.raises(ValueError, match="holds 3 episodes for 2 seeds"):
        sim.table_row(sc, arms, seeds=[0, 1])


# ---- one policy for every arm of a seed -----------------------------------------------


def _table():
    return task.QTable(states=[(0,), (1,)], actions=(0, 1), q=np.zeros((2, 2)))


def test_every_arm_of_a_seed_runs_the_policy_of_the_snapshot():
    """The prediction arm's delays update the learning table only after every arm of its
    seed ran: both arms of a seed choose alike, and the next seed sees the update."""
    table, chosen, learned = _table(), {}, []

    def run_arm(arm, seed, choose):
        chosen[arm, seed] = [choose((0,), {0, 1}), choose((1,), {0, 1})]
        if arm == "pred":  # the learning table changes while the seed's arms run...
            table.q[0, 1] = 5.0
        return SimpleNamespace(metrics=_episode(), arm=arm)

    def learn(q_table, ep):
        learned.append(ep.arm)
        q_table.q[1, 1] = 5.0

    out = _reproduce._run_seeds([3, 4], ("pred", "nopred", "blind"), table, run_arm, learn)
    assert learned == ["pred", "pred"] and {len(v) for v in out.values()} == {2}
    # ...but not the seed's policy: every arm of seed 3 chooses as the table was before it
    assert chosen["pred", 3] == chosen["nopred", 3] == chosen["blind", 3] == [0, 0]
    assert chosen["pred", 4] == chosen["nopred", 4] == chosen["blind", 4] == [1, 1]


def test_run_scenario_pairs_the_arms_on_the_seeds_of_the_block(monkeypatch):
    """Seeds ``first_seed`` on: the person (10_000 + seed), the loop seed and the policy
    follow the seed, every arm of a seed alike; the table learns from the prediction
    arm between seeds."""
    table, calls = _table(), []
    monkeypatch.setattr(_reproduce, "train_policy", lambda sc, db, cfg: (table, None, None))
    monkeypatch.setattr(_reproduce, "workspace", lambda *a: SimpleNamespace(task=None))
    monkeypatch.setattr(_reproduce.synthetic, "draw_subject", lambda t, seed, name: seed)
    monkeypatch.setattr(_reproduce.tasks, "task_reward", lambda *a: 10.0)
    monkeypatch.setattr(_reproduce.tasks, "prep_reward", lambda *a: 1.0)

    def run_episode(ws, pred, order, *, subject, scene, choose, behaviour, config, seed):
        arm = "pred" if config.prediction else ("nopred" if config.avoid else "blind")
        calls.append((arm, seed, subject, choose((0,), {0, 1})))
        fetch = sim.Fetch(state=(0,), action=1, start=0.0, after=(1,))
        return SimpleNamespace(metrics=_episode(completion_s=float(seed)), fetches=[fetch])

    monkeypatch.setattr(_reproduce, "run_episode", run_episode)
    cfg = sim.ReproduceConfig(seeds=2, first_seed=5, contacts=False)
    trained = (SimpleNamespace(fit_report_={}), None, 0.0)
    res = sim.run_scenario(sim.scenario("1x4"), cfg, trained=trained)
    assert res["seeds"] == [5, 6]
    assert [c[:3] for c in calls] == [
        (arm, s, 10_000 + s) for s in (5, 6) for arm in ("pred", "nopred", "blind")
    ]
    assert [c[3] for c in calls] == [0, 0, 0, 1, 1, 1]  # learned between the seeds only
    assert table.visits[0, 1] == 2  # the prediction arm of both seeds
    assert [m.completion_s for m in res["arms"]["nopred"]] == [5.0, 6.0]


# ---- blocks of seeds ------------------------------------------------------------------


def test_first_seed_picks_the_block_and_is_validated():
    assert sim.ReproduceConfig().seed_list == (0, 1, 2)
    assert sim.ReproduceConfig(seeds=2, first_seed=10).seed_list == (10, 11)
    for bad in (-1, 1.5, True, "3"):
        with pytest.raises(ValueError, match="first_seed must be an int >= 0"):
            sim.ReproduceConfig(first_seed=bad)


def test_cli_first_seed_parses_and_refuses_a_negative_seed(monkeypatch, capsys):
    from iamp_jax import cli

    args = cli._parser().parse_args(["reproduce", "table1", "--first-seed", "7"])
    assert args.first_seed == 7
    assert cli._parser().parse_args(["reproduce", "table1"]).first_seed is None
    with pytest.raises(SystemExit) as exit_:
        cli._parser().parse_args(["reproduce", "table1", "--first-seed", "x"])
    assert exit_.value.code == 2
    assert "invalid int value: 'x'" in capsys.readouterr().err
    assert cli.main(["reproduce", "table1", "--first-seed", "-1"]) == 2
    assert "--first-seed: first_seed must be an int >= 0" in capsys.readouterr().err
    seen = []
    monkeypatch.setattr(sim, "reproduce", lambda rows, cfg: seen.append(cfg) or [])
    assert cli.main(["reproduce", "table1", "--quick", "--seeds", "2", "--first-seed", "7"]) == 0
    assert seen[0].seed_list == (7, 8)
    # --seeds 0 is refused, not silently ignored
    assert cli.main(["reproduce", "table1", "--seeds", "0"]) == 2
    assert "--seeds: seeds must be an int >= 1" in capsys.readouterr().err
    with pytest.raises(ValueError, match="seeds must be an int >= 1"):
        sim.ReproduceConfig(seeds=0)


def test_a_fetch_is_a_q_learning_transition_and_round_trips_through_json():
    """``Fetch.transition`` is the Q-learning step of the measured delay (eq. 5's R_prep
    less the delay, as ``task.task_reward``); ``to_json`` / ``from_json`` invert each
    other; a fetch under way has no transition."""
    model = task.TaskModel.from_order("(0,1)->(2,3)", actions=(0, 1, 2, 3))
    f = sim.Fetch(state=(0, 0, 0, 0, 0, 0, 0, 0), action=1, start=2.5, delay=1.5,
                  after=(1, 0, 0, 0, 0, 1, 0, 0))  # fmt: skip
    t = f.transition(model)
    assert (t.p, t.a_r, t.p_next, t.delay_s) == (f.state, 1, f.after, 1.5)
    assert t.reward == task.task_reward(model, f.state, 1, 1.5)
    assert t.r_prep == task.prep_reward(model, f.state, 1)
    assert t.reward < task.task_reward(model, f.state, 1, 0.0)  # the delay costs
    assert sim.Fetch.from_json(json.loads(json.dumps(f.to_json()))) == f
    with pytest.raises(ValueError, match="under way"):
        sim.Fetch(state=f.state, action=1, start=0.0).transition(model)


def test_task_durations_come_from_the_demonstrations_and_the_scene():
    """The task simulator's Take lasts as the demonstrations' segments do; its Fetch as the
    loop times it with no one in the way (two moves at their nominal duration, two
    dwells)."""
    from iamp_jax.human import synthetic
    from iamp_jax.sim._timing import nominal_duration

    sc = sim.scenario("1x4")
    ws = sim.workspace(sc.task, sc.robot)
    db = synthetic.table_task(sc.task, seed=3, n_subjects=1, demos_per_subject=1)
    loop = sim.LoopConfig(grasp_s=0.4)
    human, robot = _reproduce.task_durations(ws, db, loop)
    ids = list(ws.task.ids)
    assert set(human) == set(robot) == set(ids)
    fps = ws.task.fps
    for lab, a, b in task.segments(db[0].labels):
        assert human[ids[lab]] == pytest.approx((b - a) / fps)
    for i, a in enumerate(ids):
        place = nominal_duration(ws, ws.q_pick[i], ws.q_place[i], loop.min_move_s)
        starts = [ws.q_home] + [q for j, q in enumerate(ws.q_place) if j != i]
        to_pick = np.mean([nominal_duration(ws, q, ws.q_pick[i], loop.min_move_s) for q in starts])
        assert robot[a] == pytest.approx(to_pick + place + 2 * loop.grasp_s)
        assert to_pick >= loop.min_move_s
    assert all(3.0 < robot[a] < 6.0 and 3.0 < human[a] < 9.0 for a in ids)
    # an action no demonstration shows takes the mean of the others
    one = [dataclasses.replace(db[0], labels=np.zeros_like(db[0].labels))]
    human1, _ = _reproduce.task_durations(ws, one, loop)
    assert human1[ids[1]] == human1[ids[0]] == pytest.approx(len(db[0].labels) / fps)


def test_task_durations_need_a_demonstration():
    sc = sim.scenario("1x4")
    ws = sim.workspace(sc.task, sc.robot)
    with pytest.raises(ValueError, match="no action segment"):
        _reproduce.task_durations(ws, [], sim.LoopConfig())
