"""Reproduce the paper's Tables I and II: train, run every row with and without
prediction over seeds, and print our figures beside the paper's.

Per row (``Scenario``):
1. the predictor is trained on synthetic demonstrations of the row's arrangement and task
   order (``train_predictor``; subjects drawn from ``train_seed``);
2. the task policy is learned by Q-learning against the task-level simulator
   (``train_policy``; R_prep from the demonstrations' next-action frequencies, eq. 5);
3. each seed (``first_seed``, ``first_seed + 1``, ...) draws a person the predictor never
   saw (``synthetic.draw_subject`` with seed ``10_000 + seed``) and runs every arm (with
   prediction, the current pose only and, with ``blind``, a robot that ignores the
   person) on the same person, sensor noise and policy: a snapshot of the Q table taken
   before the seed's first arm. Only then does the measured delay of every fetch of the
   prediction arm update the table, for the next seed (paper IV.B: "the delay reward is
   measured during runtime");
4. each row holds the mean and std over seeds of every scalar of ``EpisodeMetrics``, the
   episodes themselves, and paired per-seed ratios of the arms (``PAIRED``, ``PAIRS``)
   with the bootstrap 95 % CI of their median.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from .. import task as tasks
from ..human import synthetic
from ..predict import IntentionPredictor, PredictorConfig
from ._loop import LoopConfig, run_episode
from ._metrics import EpisodeMetrics, PairedRatio
from ._scenarios import Scenario
from ._timing import nominal_duration
from ._workspace import build_scene, workspace

__all__ = [
    "ReproduceConfig",
    "train_predictor",
    "train_policy",
    "run_scenario",
    "reproduce",
    "format_table",
    "next_start_proba",
    "policy_chooser",
    "summarize",
    "table_row",
    "paired_ratios",
    "arm_loop",
    "PAIRED",
    "PAIRS",
]

ARMS = ("pred", "nopred", "blind")
"""The arms of a reproduced row: with prediction, the current pose only, no one."""

PAIRED = ("smoothness", "accel_integral", "completion_s")
"""The ``EpisodeMetrics`` fields every row compares seed by seed (``paired_ratios``)."""
PAIRS = (("nopred", "pred"), ("pred", "blind"))
"""The ratios of arms every row holds per seed: without prediction over with it, and with
prediction over the robot that ignores the person."""


@dataclass(frozen=True)
class ReproduceConfig:
    """Sizes of a reproduction run (``quick()`` for CI and smoke tests)."""

    seeds: int = 3
    """Seeds per row and arm."""
    first_seed: int = 0
    """The first seed: a row runs ``first_seed``, ``first_seed + 1``, ... (each its own
    person, sensor noise and loop seed), so a block no design choice looked at can be
    run."""
    train_subjects: int = 5
    train_demos: int = 3
    train_seed: int = 0
    predictor: PredictorConfig = dataclasses.field(
        default_factory=lambda: PredictorConfig(spgp_steps=60, max_windows=200, progress=False)
    )
    q_episodes: int = 1000
    loop: LoopConfig = dataclasses.field(default_factory=LoopConfig)
    contacts: bool = True
    """Ground truth from MuJoCo (False: no scene, no contact figures)."""
    blind: bool = True
    """Also run each seed with a robot that ignores the person (``LoopConfig(avoid=False)``,
    the straight-line baseline, arm ``"blind"``): what the task costs with nothing to
    avoid, and how often the person comes into the robot's path. Its episodes plan no
    human term (a few seconds each); its fetch delays do not train the task policy."""
    execution: str = "kinematic"
    """How the robot executes its track: "kinematic" playback or MuJoCo "position"
    actuators (``Scene.build(mode=...)``)."""

    @property
    def seed_list(self) -> tuple[int, ...]:
        """The seeds every row runs, ``first_seed`` on."""
        return tuple(range(self.first_seed, self.first_seed + self.seeds))

    @property
    def arms(self) -> tuple[str, ...]:
        """The arms every seed runs: "pred", "nopred" and, with ``blind``, "blind"."""
        return ARMS if self.blind else ARMS[:2]

    def __post_init__(self):
        if (
            isinstance(self.seeds, bool)
            or not isinstance(self.seeds, (int, np.integer))
            or (self.seeds < 1)
        ):
            raise ValueError(f"seeds must be an int >= 1 (seeds per row), got {self.seeds!r}.")
        if (
            isinstance(self.first_seed, bool)
            or not isinstance(self.first_seed, (int, np.integer))
            or self.first_seed < 0
        ):
            raise ValueError(
                f"first_seed must be an int >= 0 (the first seed of the block), got "
                f"{self.first_seed!r}."
            )
        if self.execution not in ("kinematic", "position"):
            raise ValueError(
                f"execution must be 'kinematic' or 'position', got {self.execution!r}."
            )
        if self.execution == "position" and not self.contacts:
            raise ValueError("execution='position' needs the MuJoCo scene (contacts=True).")

    @classmethod
    def quick(cls, **overrides) -> ReproduceConfig:
        """One seed, a small predictor and short episodes (about a minute a row).

        The predictor's intention is the calibrated k-NN DTW (``intention="knn"``), so no
        IVM hyperparameter search runs (docs/benchmarks.md compares the two)."""
        base = dict(
            seeds=1,
            train_subjects=3,
            train_demos=2,
            predictor=PredictorConfig(
                spgp_steps=20,
                max_windows=80,
                intention="knn",
                progress=False,
            ),
            q_episodes=200,
            loop=LoopConfig(max_time_s=45.0),
        )
        base.update(overrides)
        return cls(**base)


def train_predictor(sc: Scenario, config: ReproduceConfig):
    """(predictor, database) trained on the row's arrangement and order, with the row's
    person (Table II's waving or blocking) in every second demonstration."""
    task = sc.task
    db = synthetic.table_task(
        task, seed=config.train_seed, n_subjects=config.train_subjects,
        demos_per_subject=config.train_demos, behaviour=sc.behaviour,
    )  # fmt: skip
    return IntentionPredictor().fit(db, config.predictor), db


def next_start_proba(db, ids):
    """p(n^h | p) for eq. 5: how often each action starts next at each human progress
    state in the demonstrations (counts in ``ids`` order); unseen states: uniform over the
    actions not done yet."""
    counts: dict = {}
    A = len(ids)
    for d in db:
        done = np.zeros(A, np.int64)
        for lab, _, _ in tasks.segments(d.labels):
            counts.setdefault(tuple(done), np.zeros(A))[lab] += 1
            done[lab] += 1

    def fn(p_human):
        key = tuple(int(x) for x in np.asarray(p_human)[:A])
        c = counts.get(key)
        if c is None or c.sum() == 0:
            open_ = np.asarray(p_human)[:A] == 0
            return open_ / max(open_.sum(), 1)
        return c / c.sum()

    return fn


def task_durations(ws, db, loop: LoopConfig) -> tuple[dict, dict]:
    """The task simulator's mean durations, s, from the scene and the demonstrations:
    ``({object id: the person's Take}, {object id: the robot's Fetch})``.

    A Take lasts as its segments do in ``db`` (its labels at the task's frame rate: the
    lead-in, reach, grasp, carry to the bin and return); a Fetch as the loop times it
    with no one in the way: the move to the pick (the mean over its starts, home and the
    other objects' places), the grasp, the move to the place and the release
    (``_timing.nominal_duration``, ``loop.min_move_s``, ``loop.grasp_s``). An action no
    demonstration shows takes the mean of the others."""
    ids = list(ws.task.ids)
    fps = float(ws.task.fps)
    takes: dict[int, list[float]] = {a: [] for a in ids}
    for d in db:
        for lab, a, b in tasks.segments(d.labels):
            takes[ids[lab]].append((b - a) / fps)
    seen = [v for v in takes.values() if v]
    if not seen:
        raise ValueError("the demonstrations hold no action segment to time the person's takes.")
    pooled = float(np.mean(np.concatenate(seen)))
    human = {a: float(np.mean(v)) if v else pooled for a, v in takes.items()}
    robot = {}
    for i, a in enumerate(ids):
        starts = [ws.q_home] + [ws.q_place[j] for j in range(len(ids)) if j != i]
        to_pick = np.mean([nominal_duration(ws, q, ws.q_pick[i], loop.min_move_s) for q in starts])
        to_place = nominal_duration(ws, ws.q_pick[i], ws.q_place[i], loop.min_move_s)
        robot[a] = float(to_pick + to_place + 2 * loop.grasp_s)
    return human, robot


def train_policy(sc: Scenario, db, config: ReproduceConfig):
    """(QTable, TaskModel, next_proba) learned by Q-learning on the task simulator, with
    the durations of the row's scene and demonstrations (``task_durations``)."""
    ids = synthetic.ARRANGEMENTS[sc.arrangement]
    model = tasks.TaskModel.from_order(
        str(sc.task_order), actions=ids, human_actions=ids, robot_actions=ids
    )
    next_proba = next_start_proba(db, ids)
    human_s, robot_s = task_durations(workspace(sc.task, sc.robot), db, config.loop)
    sim = tasks.TaskSimulator(model, human_duration_s=human_s, robot_duration_s=robot_s)
    table = tasks.q_learning(
        model, sim, tasks.QLearningConfig(episodes=config.q_episodes, seed=config.train_seed),
        next_proba=next_proba,
    )  # fmt: skip
    return table, model, next_proba


def learn_fetches(table, fetches, model, next_proba) -> None:
    """Update the Q ``table`` with each finished ``Fetch`` of an episode, in order, as its
    ``task.Transition`` (the measured delay in the reward; eq. 5's R_prep of ``model``
    with ``next_proba``)."""
    for f in fetches:
        if f.after is not None:
            t = f.transition(model, next_proba)
            table.update(t.p, t.a_r, t.reward, t.p_next)


def arm_loop(loop: LoopConfig, arm: str) -> LoopConfig:
    """``loop`` for one arm of ``ARMS``: "pred" (the predictor's mixture), "nopred" (the
    current pose only) or "blind" (the straight-line baseline: no one)."""
    if arm not in ARMS:
        raise ValueError(f"arm must be 'pred', 'nopred' or 'blind', got {arm!r}.")
    return dataclasses.replace(loop, prediction=arm == "pred", avoid=arm != "blind")


def policy_chooser(table):
    """``choose(p, options)`` for ``run_episode`` from a QTable: its greedy action when it is
    one of the options, else the lowest option id."""

    def choose(p, options):
        try:
            a = table.policy(p)
        except ValueError:
            return min(options)
        return a if a in options else min(options)

    return choose


def _run_seeds(seeds, arms, table, run_arm, learn) -> dict:
    """Every arm of every seed under the same task policy.

    Per seed, the arms run ``policy_chooser`` of a copy of ``table`` taken before the
    seed's first arm; then ``learn(table, episode)`` updates the table with the
    prediction arm's episode, for the next seed.

    Args:
      seeds: the seeds, in order.
      arms: the arms every seed runs (``ARMS``, "pred" among them).
      table: the learning ``task.QTable`` (updated in place).
      run_arm: ``run_arm(arm, seed, choose) -> Episode``.
      learn: ``learn(table, episode)``.

    Returns:
      ``{arm: [EpisodeMetrics per seed]}``.
    """
    out: dict = {arm: [] for arm in arms}
    for seed in seeds:
        choose = policy_chooser(table.copy())  # the seed's policy, whatever learns next
        episodes = {arm: run_arm(arm, seed, choose) for arm in arms}
        learn(table, episodes["pred"])  # the delays of the prediction arm train the policy
        for arm, ep in episodes.items():
            out[arm].append(ep.metrics)
    return out


def run_scenario(
    sc: Scenario, config: ReproduceConfig | None = None, progress=None, trained=None
) -> dict:
    """Train and run one row; returns per-arm lists of ``EpisodeMetrics`` (one per seed of
    ``config.seed_list``, in its order) and timings.

    ``trained``: ``(predictor, database, train_s)`` from an earlier row of the same
    arrangement and order (``train_predictor`` does not depend on delta, robot or
    behaviour), used instead of training again; the result returns it as ``trained``."""
    config = config or ReproduceConfig()
    if trained is None:
        t0 = time.perf_counter()
        pred, db = train_predictor(sc, config)
        trained = (pred, db, time.perf_counter() - t0)
    pred, db, train_s = trained
    table, model, next_proba = train_policy(sc, db, config)
    ws = workspace(sc.task, sc.robot)
    scene = build_scene(ws, mode=config.execution) if config.contacts else None
    loop = dataclasses.replace(config.loop, delta=sc.delta)
    order = sc.task_order

    def run_arm(arm, seed, choose):
        subject = synthetic.draw_subject(ws.task, seed=10_000 + seed, name=f"sim{seed}")
        ep = run_episode(
            ws, pred, order, subject=subject, scene=scene, choose=choose,
            behaviour=sc.behaviour, config=arm_loop(loop, arm), seed=seed,
        )  # fmt: skip
        if progress is not None:
            progress.update()
        return ep

    def learn(q_table, ep):
        learn_fetches(q_table, ep.fetches, model, next_proba)

    arms = _run_seeds(config.seed_list, config.arms, table, run_arm, learn)
    return dict(scenario=sc, arms=arms, seeds=list(config.seed_list), train_s=train_s,
                fit_report=pred.fit_report_, trained=trained)  # fmt: skip


def summarize(runs: list[EpisodeMetrics]) -> dict:
    """Mean and std over episodes of every scalar of ``EpisodeMetrics`` (non-finite values
    left out; NaN where none is finite)."""
    out = {}
    for k in EpisodeMetrics.scalars():
        vals = np.array([float(getattr(r, k)) for r in runs], np.float64)
        finite = vals[np.isfinite(vals)]
        out[k] = dict(
            mean=float(finite.mean()) if finite.size else float("nan"),
            std=float(finite.std()) if finite.size else float("nan"),
        )
    return out


def paired_ratios(arms: dict) -> dict:
    """Per ``PAIRED`` figure and ``PAIRS`` ratio of two arms that ran, the ratio seed by
    seed with its median and bootstrap 95 % CI (``PairedRatio``, as JSON):
    ``out["smoothness"]["nopred/pred"] = {"per_seed": [...], "median": x, "ci95": [lo, hi]}``.

    With one seed the CI is ``[x, x]``; where no seed's ratio is defined (a NaN figure or
    a zero denominator), the median and CI are NaN.

    Args:
      arms: ``{arm: [EpisodeMetrics per seed]}``, every arm over the same seeds in the
        same order.
    """
    lengths = {arm: len(runs) for arm, runs in arms.items()}
    if len(set(lengths.values())) > 1:
        raise ValueError(
            f"the arms ran different numbers of seeds {lengths}; pair the episodes of the "
            "same seeds (run_scenario runs every arm of each seed)."
        )
    out: dict = {}
    for name in PAIRED:
        out[name] = {}
        for num, den in PAIRS:
            if num in arms and den in arms:
                fig = [[getattr(m, name) for m in arms[a]] for a in (num, den)]
                out[name][f"{num}/{den}"] = PairedRatio.of(*fig).to_json()
    return out


def table_row(sc: Scenario, arms: dict, *, seeds, **extra) -> dict:
    """One JSON-ready table row: the scenario, the paper's figures, ``summarize`` of each
    arm's episodes (``arms = {"pred": [...], "nopred": [...]}``, and ``"blind"`` where it
    ran, ``EpisodeMetrics`` per seed), the ``paired_ratios`` of the arms, the seeds and
    the episodes themselves (``episodes[arm]``: ``EpisodeMetrics.to_json`` per seed).

    Args:
      sc: the row's scenario.
      arms: ``{arm: [EpisodeMetrics]}``, one per seed of ``seeds``, in its order.
      seeds: the seeds the episodes ran.
      extra: more JSON-ready entries (e.g. ``train_s``).
    """
    seeds = [int(x) for x in seeds]
    for arm, runs in arms.items():
        if len(runs) != len(seeds):
            raise ValueError(
                f"arm {arm!r} holds {len(runs)} episodes for {len(seeds)} seeds; give one "
                "episode per seed, in the order of seeds."
            )
    return dict(
        name=sc.name, group=sc.group, arrangement=sc.arrangement, order=sc.order,
        delta=sc.delta, robot=sc.robot, behaviour=sc.behaviour, paper=sc.paper,
        **{arm: summarize(runs) for arm, runs in arms.items()},
        paired=paired_ratios(arms), seeds=seeds,
        episodes={arm: [m.to_json() for m in runs] for arm, runs in arms.items()},
        **extra,
    )  # fmt: skip


def reproduce(scenarios, config: ReproduceConfig | None = None, progress: bool = True) -> list:
    """Run every scenario; returns one JSON-ready dict per row (``table_row``: mean and std
    over seeds of every metric of every arm, the paired per-seed ratios with their CIs,
    the seeds and the paper's figures).

    Rows of the same arrangement and order (Table I's three confidence levels, Table
    II's two rows) share one trained predictor; each row learns its own task policy.
    ``train_s`` is the training time of the predictor the row used."""
    from tqdm.auto import tqdm

    config = config or ReproduceConfig()
    scenarios = list(scenarios)
    total = len(scenarios) * config.seeds * len(config.arms)
    bar = tqdm(total=total, desc="reproduce", unit="episode", disable=not progress)
    rows, trained = [], {}
    for sc in scenarios:
        key = (sc.arrangement, str(sc.task_order))
        res = run_scenario(sc, config, progress=bar, trained=trained.get(key))
        trained[key] = res["trained"]
        rows.append(table_row(sc, res["arms"], seeds=res["seeds"], train_s=res["train_s"]))
    bar.close()
    return rows


def _fmt(x, spec=".2f"):
    return "-" if x is None or not np.isfinite(x) else format(x, spec)


def _fmt_ci(r, *path):
    """``median [lo, hi]`` of ``r["paired"][path...]``; "-" where the row lacks it."""
    d = r.get("paired", {})
    for key in path:
        d = d.get(key, {})
    med, ci = d.get("median"), d.get("ci95") or (None, None)
    if med is None or not np.isfinite(med):
        return "-"
    return f"{med:.2f} [{_fmt(ci[0])}, {_fmt(ci[1])}]"


def format_table(rows: list) -> str:
    """Our figures beside the paper's: two blocks of one line per row.

    The first holds means over seeds. Where the rows hold the straight-line baseline
    (``"blind"``), its smoothness and contacts follow ("none": the robot that ignores the
    person). "MHD cm" is scored at the replanning steps, "frames" at every second sensed
    frame (``mhd_frames_cm``).

    The second holds the paired per-seed ratios (``paired_ratios``), each as its median
    over seeds and the bootstrap 95 % CI of the median: eq. 12 without prediction over
    with it (beside the paper's ratio of its means) and with prediction over none, and
    completion time without prediction over with it; then the mean share of the
    acceleration integral held by the top 1 % of the samples (``top1_share``) per arm.
    Rows from before the paired figures print dashes there."""
    blind = all("blind" in r for r in rows) and bool(rows)
    head = (
        f"{'scenario':<14}{'delta':>6} | {'pred ms':>8}{'paper':>7} | "
        f"{'MHD cm':>7}{'frames':>7}{'CV':>6}{'paper':>7} | {'smooth NoPred':>13}{'Pred':>7}"
        f"{'paper':>13}{'none' if blind else '':>{7 if blind else 0}} | "
        f"{'contacts P/N/none' if blind else 'contacts P/N':>17} | {'done s':>7}{'delay':>6}"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        p, n, pp = r["pred"], r["nopred"], r["paper"]
        arms = (p, n, r["blind"]) if blind else (p, n)
        contacts = " / ".join(_fmt(a["contacts"]["mean"], ".1f") for a in arms)
        none = f"{_fmt(r['blind']['smoothness']['mean']):>7}" if blind else ""
        frames = p.get("mhd_frames_cm", {}).get("mean")  # absent from older JSON
        lines.append(
            f"{r['name']:<14}{r['delta']:>6.2f} | "
            f"{_fmt(p['predict_ms_p50']['mean']):>8}{_fmt(pp.get('predict_ms'), '.1f'):>7} | "
            f"{_fmt(p['mhd_cm']['mean'], '.1f'):>7}{_fmt(frames, '.1f'):>7}"
            f"{_fmt(p['mhd_cv_cm']['mean'], '.1f'):>6}"
            f"{_fmt(pp.get('mhd_cm'), '.1f'):>7} | "
            f"{_fmt(n['smoothness']['mean']):>13}{_fmt(p['smoothness']['mean']):>7}"
            f"{_fmt(pp.get('smooth_nopred')) + ' / ' + _fmt(pp.get('smooth_pred')):>13}{none} | "
            f"{contacts:>17}"
            f" | {_fmt(p['completion_s']['mean'], '.1f'):>7}{_fmt(p['delay_s']['mean'], '.1f'):>6}"
        )
    head2 = (
        f"{'scenario':<14}{'order':<28}{'seeds':>5} | {'eq.12 NoPred/Pred [CI]':>22}"
        f"{'paper':>7} | {'Pred/none [CI]':>22} | {'done NoPred/Pred [CI]':>22} | "
        f"{'top 1 % P/N/none' if blind else 'top 1 % P/N':>18}"
    )
    lines += ["", "paired per seed: median [bootstrap 95 % CI]", head2, "-" * len(head2)]
    for r in rows:
        pp = r["paper"]
        paper = (pp.get("smooth_nopred") or np.nan) / (pp.get("smooth_pred") or np.nan)
        arms = ("pred", "nopred", "blind") if blind else ("pred", "nopred")
        top = " / ".join(_fmt(r[a].get("top1_share", {}).get("mean")) for a in arms)
        seeds = r.get("seeds")
        n_seeds = len(seeds) if isinstance(seeds, list) else seeds
        lines.append(
            f"{r['name']:<14}{r['order']:<28}{_fmt(n_seeds, 'd'):>5} | "
            f"{_fmt_ci(r, 'smoothness', 'nopred/pred'):>22}{_fmt(paper):>7} | "
            f"{_fmt_ci(r, 'smoothness', 'pred/blind'):>22} | "
            f"{_fmt_ci(r, 'completion_s', 'nopred/pred'):>22} | {top:>18}"
        )
    return "\n".join(lines)
