"""``iamp demo``: the main job, the paper's system on the embedded default.

1. Generate synthetic demonstrations of the 1x4 table task (``human.synthetic``).
2. Train the intention predictor on them (or load ``--model``).
3. Train the task policy by Q-learning (eq. 5 with the demonstrations' next actions).
4. Run the 1x4 scenario in closed loop, with and without prediction, on a simulated person
   the predictor never saw: MuJoCo scene, 0.5 s replanning, contacts from MuJoCo.
5. Print the Table I row beside the paper's, and write to ``--out DIR``: ``results.json``,
   ``prediction.png`` (the moving hand 1 s ahead, predicted mean +- 2 sd vs truth),
   ``bound.png`` (the plan's collision bound per step vs 1 - delta), ``accelerations.png``
   (joint accelerations with and without prediction, ``metrics.acceleration_profile``: the
   accelerations eq. 12 averages) and ``episode.gif`` (MuJoCo
   offscreen; skipped with the reason where no GL backend exists).
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from . import metrics, sim
from .human import synthetic
from .predict import IntentionPredictor

__all__ = ["run_demo"]


def _config(quick: bool) -> sim.ReproduceConfig:
    if quick:
        return sim.ReproduceConfig.quick(seeds=1, loop=sim.LoopConfig(max_time_s=40.0))
    return sim.ReproduceConfig(
        seeds=2,
        train_subjects=4,
        train_demos=3,
        q_episodes=500,
        predictor=dataclasses.replace(
            sim.ReproduceConfig.quick().predictor, spgp_steps=40, max_windows=150
        ),
    )


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return x


NEAR_MISS_M = 0.03
"""Robot-human distance under which the demo's clearance plot marks a near miss, m."""
_ARM_NAMES = dict(pred="with prediction", nopred="current pose only", blind="ignoring the person")


def _events(mask, times, gap: float):
    """Start times of the runs of True in mask (times (M,), runs split by gaps > gap)."""
    t = np.asarray(times)[np.asarray(mask, bool)]
    return t[np.concatenate([[True], np.diff(t) > gap])] if t.size else t


def near_misses(ep, physics_dt: float) -> dict:
    """Contact and near-miss events of an episode: their start times (s) and counts. A
    near miss is a run of physics steps with the robot-human distance in (0, NEAR_MISS_M)."""
    d = np.asarray(ep.min_distance)
    times = physics_dt * (1 + np.arange(d.size))
    contact = _events(np.ones(len(ep.contact_times), bool), ep.contact_times, 1.5 * physics_dt)
    near = _events((d > 0) & (d < NEAR_MISS_M), times, 1.5 * physics_dt)
    return dict(contact_s=contact.tolist(), near_miss_s=near.tolist(),
                contacts=int(contact.size), near_misses=int(near.size))  # fmt: skip


def _clearance_plot(plt, out: Path, episodes: dict, physics_dt: float) -> str:
    fig, axes = plt.subplots(len(episodes), 1, figsize=(7, 1.6 + 1.3 * len(episodes)),
                             sharex=True, squeeze=False)  # fmt: skip
    for ax, (arm, ep) in zip(axes[:, 0], episodes.items()):
        d = np.asarray(ep.min_distance)
        t = physics_dt * (1 + np.arange(d.size))
        ev = near_misses(ep, physics_dt)
        ax.plot(t, 100 * d, lw=0.7, color="0.3")
        ax.axhline(100 * NEAR_MISS_M, color="orange", lw=0.6, ls="--")
        near = f"near miss (< {100 * NEAR_MISS_M:.0f} cm): {ev['near_misses']}"
        ax.plot(ev["near_miss_s"], [100 * NEAR_MISS_M] * ev["near_misses"], "v", color="orange",
                ms=5, label=near)  # fmt: skip
        ax.plot(ev["contact_s"], [0.0] * ev["contacts"], "x", color="r", ms=7,
                label=f"contact: {ev['contacts']}")  # fmt: skip
        ax.set_ylim(bottom=min(-2.0, 100 * float(np.min(d, initial=0.0))))
        ax.set_ylabel("cm")
        ax.set_title(f"robot-human distance, {_ARM_NAMES.get(arm, arm)}", fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(out / "clearance.png", dpi=110)
    plt.close(fig)
    return "clearance.png"


def _plots(out: Path, episodes: dict, delta: float, physics_dt: float) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep_pred, ep_nopred = episodes["pred"], episodes["nopred"]
    written = []
    recs = [s.hand_plot for s in ep_pred.steps if s.hand_plot is not None]
    if recs:
        fig, axes = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
        t = np.array([r.t for r in recs])
        mean = np.array([r.mean for r in recs])
        sd = np.array([r.sd for r in recs])
        truth = np.array([r.truth for r in recs])
        for i, ax in enumerate(axes):
            ax.fill_between(t, mean[:, i] - 2 * sd[:, i], mean[:, i] + 2 * sd[:, i], alpha=0.3,
                            label="predicted +- 2 sd")  # fmt: skip
            ax.plot(t, mean[:, i], label="predicted mean")
            ax.plot(t, truth[:, i], "k--", label="truth")
            ax.set_ylabel(f"{'xyz'[i]} (m)")
        axes[0].set_title("right hand 1 s ahead: prediction vs truth")
        axes[0].legend(fontsize=7)
        axes[-1].set_xlabel("time the prediction is for (s)")
        fig.tight_layout()
        fig.savefig(out / "prediction.png", dpi=110)
        plt.close(fig)
        written.append("prediction.png")
    fig, ax = plt.subplots(figsize=(7, 3))
    for ep, name in ((ep_pred, "with prediction"), (ep_nopred, "current pose only")):
        pts = [(s.t, s.bound) for s in ep.steps if s.bound is not None]
        if pts:
            a = np.array(pts)
            ax.semilogy(a[:, 0], np.maximum(a[:, 1], 1e-12), ".", label=name)
    ax.axhline(1 - delta, color="r", label="1 - delta")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("plan's collision bound")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "bound.png", dpi=110)
    plt.close(fig)
    written.append("bound.png")
    fig, ax = plt.subplots(figsize=(7, 3))
    for ep, name in ((ep_pred, "with prediction"), (ep_nopred, "current pose only")):
        acc = metrics.acceleration_profile(ep.q, ep.times)
        ax.plot(acc.times, np.linalg.norm(acc.qdd, axis=1), label=name, lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("|joint acceleration| (rad/s^2)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "accelerations.png", dpi=110)
    plt.close(fig)
    written.append("accelerations.png")
    written.append(_clearance_plot(plt, out, episodes, physics_dt))
    return written


def _markers(ep, tau: float) -> list:
    """What the GIF draws over the scene at time tau: the latest prediction's hands per
    action hypothesis (weight >= 0.05) half-way and at the end of the horizon (translucent
    orange, radius 2 sd, opacity with the weight), unless the person was waiting, and the
    robot's committed flange path over the next second (green)."""
    steps = [s for s in ep.steps if s.t <= tau + 1e-9]
    marks = []
    rec = next((s.hand for s in reversed(steps) if s.hand is not None), None)
    if rec is not None and not rec.waiting:
        n_f = rec.hands_mean.shape[1]
        for a in np.flatnonzero(rec.proba >= 0.05):
            for j in (n_f // 2 - 1, n_f - 1):
                for h in range(2):
                    r = float(np.clip(2 * np.max(rec.hands_sd[a, j, h]), 0.02, 0.2))
                    alpha = 0.1 + 0.3 * float(rec.proba[a])
                    marks.append((rec.hands_mean[a, j, h], r, (1.0, 0.45, 0.1, alpha)))
    path = next((s.track_flange for s in reversed(steps) if s.track_flange is not None), None)
    if path is not None:
        marks += [(p, 0.015, (0.1, 0.8, 0.2, 0.9)) for p in path]
    return marks


def _video(out: Path, ws, ep, max_frames: int = 120) -> str:
    """Render the episode with the predicted hands and the committed track drawn in
    (``_markers``); returns what happened (the file name or why it was skipped)."""
    try:
        scene = sim.build_scene(ws)
        stride = max(1, int(np.ceil(len(ep.times) / max_frames)))
        frames = []
        with scene.renderer(240, 320) as r:
            for i in range(0, len(ep.times), stride):
                scene.set_robot(ep.q[i])
                if ep.human is not None and np.all(np.isfinite(ep.human[i])):
                    scene.set_human(ep.human[i])
                scene.forward()
                frames.append(r.render(markers=_markers(ep, float(ep.times[i]))))
        dt = (ep.times[1] - ep.times[0]) * stride
        sim.write_gif(frames, out / "episode.gif", fps=max(1, int(round(1 / dt))))
        return "episode.gif"
    except sim.OffscreenUnavailable as e:
        return f"skipped: {e}"


def run_demo(
    quick: bool = False,
    seed: int = 0,
    out: str | Path = "iamp-demo",
    model: str | None = None,
    delta: float | None = None,
) -> dict:
    """The main job (module docstring). Returns the results dict written to results.json.

    ``delta``: the confidence level in (0, 1) (default: the 1x4 row's, 0.95)."""
    sc = sim.scenario("1x4")
    if delta is not None:
        from .sweep._grid import check_deltas

        (delta,) = check_deltas([delta])
        sc = dataclasses.replace(sc, delta=delta)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cfg = _config(quick)
    cfg = dataclasses.replace(cfg, train_seed=seed)
    t0 = time.perf_counter()
    if model is not None:
        pred = IntentionPredictor.load(model)
        if pred.skeleton_.name != "KINECT_UPPER_10":
            raise ValueError(
                f"{model} predicts the {pred.skeleton_.name} skeleton; the demo's simulated "
                "person is tracked as KINECT_UPPER_10 (train on such files with `iamp train`)."
            )
        if len(pred.action_names_) != 4:
            raise ValueError(
                f"{model} predicts {len(pred.action_names_)} actions; the demo's 1x4 task "
                "needs a predictor of its 4 Take actions (train one with `iamp train`)."
            )
    stages = tqdm(total=5, desc="iamp demo", unit="stage")
    if model is None:
        pred, db = sim.train_predictor(sc, cfg)
    else:  # demonstrations for the policy's next-action frequencies only
        db = synthetic.table_task(
            sc.task, seed=seed, n_subjects=cfg.train_subjects,
            demos_per_subject=cfg.train_demos,
        )  # fmt: skip
    train_s = time.perf_counter() - t0
    stages.update()
    t0 = time.perf_counter()
    table, _, _ = sim.train_policy(sc, db, cfg)
    policy_s = time.perf_counter() - t0
    stages.update()
    ws = sim.workspace(sc.task, sc.robot)
    scene = sim.build_scene(ws)
    order = sc.task_order
    choose = sim.policy_chooser(table)
    runs = {arm: [] for arm in cfg.arms}
    episodes = {}
    seeds = [seed + s for s in range(cfg.seeds)]  # seed k: the person 10_000 + k, the loop k
    for k in seeds:  # one policy for every arm: the demo does not update the Q table
        subject = synthetic.draw_subject(ws.task, seed=10_000 + k)
        for arm in runs:  # with prediction, the current pose only, and ignoring the person
            loop = sim.arm_loop(dataclasses.replace(cfg.loop, delta=sc.delta), arm)
            ep = sim.run_episode(ws, pred, order, subject=subject, scene=scene, choose=choose,
                                 config=loop, seed=k)  # fmt: skip
            runs[arm].append(ep.metrics)
            episodes.setdefault(arm, ep)
        stages.update(1 if k == seeds[-1] else 0)
    stages.update(1 - (cfg.seeds > 0))
    row = sim.table_row(sc, runs, seeds=seeds, train_s=train_s)
    files = _plots(out, episodes, sc.delta, cfg.loop.physics_dt)
    events = {arm: near_misses(ep, cfg.loop.physics_dt) for arm, ep in episodes.items()}
    stages.update()
    video = _video(out, ws, episodes["pred"])
    if video.endswith(".gif"):
        files.append(video)
    stages.update()
    stages.close()
    results = dict(
        scenario=row, train_s=train_s, policy_s=policy_s, fit_report=pred.fit_report_
        if model is None else None, episodes=row["episodes"], files=files, video=video,
        events=events,
    )  # fmt: skip
    (out / "results.json").write_text(json.dumps(_jsonable(results), indent=2))
    print("\niamp-jax closed loop, Table I row 1x4 (ours: mean over seeds; paper beside)")
    print(sim.format_table([row]))
    p, n = row["pred"], row["nopred"]
    blind = f"; ignoring the person: {row['blind']['contacts']['mean']:.1f}" if cfg.blind else ""
    print(
        f"\nwith prediction: {p['ok_fraction']['mean']:.0%} of steps planned ok, min robot-human "
        f"distance {p['min_distance_m']['mean']:.3f} m, {p['contacts']['mean']:.1f} contacts "
        f"(current pose only: {n['contacts']['mean']:.1f}{blind}); plan p50 "
        f"{p['plan_ms_p50']['mean']:.0f} ms; loop {p['realtime_factor']['mean']:.1f}x real time"
    )
    how = f"loaded from {model}" if model else f"trained in {train_s:.0f} s"
    print(f"predictor {how}, policy trained in {policy_s:.1f} s; video: {video}")
    print(f"results and plots in {out}/: {', '.join(['results.json'] + files)}")
    return results
