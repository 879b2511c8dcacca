"""IntentionPredictor: IVM + SPGP + temporal coherence combined per eq. 4 (paper IV.B).

Training (``fit``) collects windows ``(F_prev, p, c, xi_next)`` from a MotionDatabase,
featurised from each window alone (``human.window_features``, the same function the
online path calls; docs/design.md §5.16). It then trains:
- the physical prior, constant velocity damped per lead time (``damped_velocity``): the
  gains and the number of velocity frames are fitted by least squares on all training
  windows;
- one IVM per progress state p, for p(c | F_prev, p) (eq. 3), on class-balanced windows
  (so that a long in-place action does not swamp the rest), its logits then shifted back
  to the state's class frequencies (prior-shift correction, +1.4 points of accuracy on the
  synthetic 1x4 task), its bandwidth and regulariser chosen by cross-validation across
  subjects;
- one SPGP per (p, c), for p(xi_next | F_prev, p, c) (eq. 2), predicting the residual of
  the future poses over the physical prior (so it can only add information);
- the temporal-coherence histograms (eq. 1).
Both models scale their inputs per group of feature channels (positions, velocities,
accelerations, object offsets; ``human.feature_groups``), which does not inflate
near-constant channels.

Prediction (``predict``) runs in three steps:
1. Fill and featurise the last n_p frames (``human.window_features``).
2. Run one jitted function per progress state (static shapes): the IVM, the A stacked
   SPGPs on top of the prior, and the mixture weights.
3. Return a HumanPrediction.

Fallbacks (reported in ``HumanPrediction.source``):
- An unseen progress state uses the nearest seen state (fewest differing action counts).
- A single-class state has ``p(c) = 1`` for its only action (before the catch-all).
- An action unseen at p (no training window of it there) is a catch-all hypothesis: it
  follows the physical prior (damped constant velocity) with the broad variance
  ``catchall_factor`` (4) times the pooled mean-square displacement or residual over the
  prior per channel, whichever is larger (plus the sensing variance), and the unseen
  actions share the weight ``unseen_weight`` (0.02); the seen ones are scaled by
  ``1 - unseen_weight``, so ``action_proba`` sums to 1. An action seen too rarely for an
  SPGP (one window) follows the prior with the pooled residual variance.
Untracked frames in the window are filled by interpolation (``human.fill_invalid``); a
window with no tracked frame at all raises ValueError.

Predictive variance (docs/design.md §5.15): ``HumanPrediction.var`` is the variance of where
the joint will be (the noise-free truth), per channel, not the posterior of the mean:

    var_k = s_k (max(latent_k + noise - N_k, 0) + D(age)) + sensing      (frame k < n_f)

- ``latent_k + noise``: the SPGP predictive variance of the displacement target (eq. 2,
  ``spgp_predict(..., noise=True)``), the learned noise ``noise_var_`` included, times
  the SPGP's per-channel scale from leave-one-subject-out predictions
  (``PredictorConfig.spgp_variance``);
- ``N_k``: the sensing error's part in those targets, which are observed futures, not
  true ones: the mean-square change of ``observed - truth`` over k frames, measured on
  the training truth (``_uncertainty._target_noise``; without truth, 2 jitter^2);
- ``sensing``: per joint and axis, the variance of the current (anchor) pose about the
  truth, since the prediction is a displacement from it. Estimated at ``fit`` from the
  training truth: the spread of ``observed - truth`` about each subject's mean per joint
  and axis (jitter, depth noise, inferred joints), plus the per-subject bias variance
  pooled over subjects, joints and axes (``_sensing_var``). Without truth, from
  docs/design.md §6: ``sensing_bias^2 + jitter^2`` (1.5 cm bias, 5 mm jitter on the body,
  11 mm on the hands);
- ``D(age)``: the growth model below at the age of the anchor pose (the last tracked
  frame; after a dropout it is up to n_p - 1 frames old), ``HumanPrediction.anchor_age``;
- ``s_k``: per-lead-time scale factors (>= 1) of the motion part, fitted on held-out
  TRAINING subjects (fit refits itself on the other training subjects, replays the
  held-out ones, and takes per lead time the smallest s >= 1 whose highest-density-region
  coverage of the truth reaches ``calibration_levels``; see ``_calibration``), then the
  models are fitted on all training subjects. Never fitted on test data.

Growth past the horizon (and for the anchor age): ``D(t) = a t^b`` per joint and axis,
the mean-square displacement of the true pose over a lead time t (the error of holding
the position), fitted by least squares in log-log over the lead times 1..n_f frames of
the training data (b clipped to [0.5, 2]). Past the horizon the mean holds the last
predicted frame (the truth, on average, comes to rest at the end of a reach) and the
variance is ``var_{n_f} + D(t - n_f dt)``, monotone in t (``HumanPrediction.at``).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from .._archive import read_archive, write_archive
from ..human import FeatureConfig, MotionDatabase, feature_groups, window_features, windows
from ..task import progress_key, progress_states
from ._baselines import damped_velocity, fit_gains
from ._coherence import TemporalCoherence
from ._ivm import IVM, IVMParams, ivm_import_norms, ivm_predict_proba
from ._knn import DTWKNN, DTWKNNParams, knn_predict_proba
from ._prediction import SOURCES, HumanPrediction, _growth
from ._spgp import SPGP, SPGPParams, check_variance_scale, spgp_predict, spgp_pseudo_sq
from ._uncertainty import _fit_growth, _fit_scales, _sensing_var, _target_noise

__all__ = ["PredictorConfig", "HumanPrediction", "IntentionPredictor", "PREDICTOR_FORMAT_VERSION"]

PREDICTOR_FORMAT_VERSION = 6
"""6: the sensing error's part in the SPGP targets (``target_noise``), SPGP variance
scales without the floor of 1, and the k-NN DTW classifier (``intention``);
5: per-channel SPGP variance scales (``PredictorConfig.spgp_variance``);
4: the IVM's current-pose kernel term (import vectors, weight, bandwidth);
3: window-only features with relative positions, the damped-velocity prior (gains);
2: SPGP noise variances and the calibration (sensing, growth, scales, catch-all)."""
_KIND = "iamp_jax.IntentionPredictor"
INTENTIONS = ("auto", "ivm", "knn")
"""Values of ``PredictorConfig.intention``."""


@dataclass(frozen=True)
class PredictorConfig:
    """Training settings (static)."""

    features: FeatureConfig = FeatureConfig()
    n_pseudo: int = 100
    """SPGP pseudo-inputs M (the paper's 100; fewer for small groups)."""
    spgp_kernel: str = "se"
    """"se" on flattened windows (default, 8x faster to train) or "gak"."""
    spgp_steps: int = 100
    spgp_variance: str = "group_loo"
    """"group_loo" (default): each SPGP output channel's variance scaled by its error on
    the training subjects left out one at a time (``SPGP(variance_scale="group_loo")``;
    recordings stand in when there is one subject); "none": the FITC variance, one
    standardised noise for every channel and lead time."""
    intention: str = "auto"
    """The classifier of eq. 3 at each progress state: "ivm" (the paper's import vector
    machine), "knn" (a calibrated k-NN DTW, ``DTWKNN``) or "auto" (default): both are
    fitted on the state's windows and the one with the lower held-out negative
    log-likelihood across subjects serves (``intention_report_``)."""
    knn_max_refs: int = 200
    """Reference windows of a k-NN DTW classifier (class-balanced among the state's
    ``max_windows``): its online cost is one DTW row per reference (docs/benchmarks.md)."""
    ivm_kernel: str = "gak"
    ivm_sigma: float | None = None
    ivm_lam: float | None = None
    ivm_max_import: int = 60
    ivm_now_weight: float | None = None
    """Weight of the IVM's current-pose kernel term (``IVM(now_weight=)``); None: chosen
    by validation across subjects."""
    ivm_now_groups: tuple[str, ...] = ("positions", "offsets")
    """Feature groups (``human.feature_groups``) in the current-pose vector; the
    velocities and accelerations of a single frame are too noisy to compare. Empty: no
    current-pose term."""
    ivm_cv_folds: int = 3
    """Cross-validation folds of the IVM's hyperparameter search (by subject)."""
    max_windows: int = 400
    """Windows per model (class-balanced for the IVMs; bounds training time)."""
    velocity_frames: tuple[int, ...] = (2, 3, 4, 6)
    """Candidate frame counts of the prior's velocity fit (chosen on the training data)."""
    progress: bool = True
    seed: int = 0
    calibrate: bool = False
    """Fit the per-lead-time variance scales on held-out training subjects (about 2x the
    training time). Off by default: with few training subjects the sub-model fitted
    without the held-out ones is weaker than the final model, and its scales over-widen
    the prediction (docs/benchmarks.md, "Why the defaults")."""
    calibration_holdout: float = 0.25
    """Fraction of the training subjects held out for the scale fit (at least one)."""
    calibration_levels: tuple[float, ...] = (0.9, 0.95, 0.99)
    """HDR levels whose coverage the fitted scales must reach on the held-out subjects."""
    calibration_step: int = 1
    """Replay every calibration_step-th frame of the held-out subjects."""
    unseen_weight: float = 0.02
    """Total weight of the catch-all hypotheses of actions unseen at a progress state."""
    catchall_factor: float = 4.0
    """Catch-all variance: this times the pooled mean-square displacement per channel."""
    sensing_bias: float = 0.015
    """Per-axis sensing bias sigma, m (docs/design.md §6), used when the data has no truth."""
    sensing_jitter: tuple[float, float] = (0.005, 0.011)
    """Per-axis jitter sigma on body and hand joints, m, used when the data has no truth."""

    def __post_init__(self):
        check_variance_scale(self.spgp_variance, "spgp_variance")
        if self.intention not in INTENTIONS:
            raise ValueError(f"intention must be one of {INTENTIONS}, got {self.intention!r}.")
        if (
            isinstance(self.knn_max_refs, bool)
            or not isinstance(self.knn_max_refs, int)
            or (self.knn_max_refs < 2)
        ):
            raise ValueError(f"knn_max_refs must be an int >= 2, got {self.knn_max_refs!r}.")
        if not 0 <= self.unseen_weight < 1:
            raise ValueError(f"unseen_weight must lie in [0, 1), got {self.unseen_weight}.")
        if not 0 < self.calibration_holdout < 1:
            raise ValueError("calibration_holdout must lie in (0, 1).")
        if any(not 0 < q < 1 for q in self.calibration_levels):
            raise ValueError("calibration_levels must lie in (0, 1).")


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class _Calibration:
    """The variance model shared by all progress states (traced leaves)."""

    sensing_var: jax.Array
    """(J, 3) variance of the observed pose about the truth, m^2."""
    growth_coef: jax.Array
    """(J, 3) a of D(t) = a t^b, m^2 s^-b."""
    growth_power: jax.Array
    """(J, 3) b of D(t) = a t^b."""
    scale: jax.Array
    """(n_f,) per-lead-time scale s_k of the motion variance (>= 1)."""
    target_noise: jax.Array
    """(n_f, J, 3) N_k, the sensing error's part in the SPGPs' observed targets, m^2
    (``_uncertainty._target_noise``)."""
    catchall_var: jax.Array
    """(n_f, J, 3) variance of a catch-all hypothesis (sensing included), m^2."""
    unseen_weight: jax.Array
    """() total weight of the catch-all hypotheses."""
    gain: jax.Array
    """(n_f,) gains of the damped-velocity prior per lead time."""


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class _StateModel:
    ivm: IVMParams | None
    """IVM classifier at this progress state (None when only one action occurs, or when
    the k-NN serves)."""
    knn: DTWKNNParams | None
    """k-NN DTW classifier at this progress state (None unless it serves)."""
    class_index: jax.Array
    """(C,) global action index of each IVM class (or the single action)."""
    spgp: SPGPParams
    """Stacked per-action SPGPs, leading axis A (padded pseudo-inputs contribute 0)."""
    has_spgp: jax.Array
    """(A,) bool: a model exists for (p, c)."""
    pooled_var: jax.Array
    """(P,) fallback displacement variance."""


def _constants(model: _StateModel):
    """Per-state constants of the online path, computed once: the IVM imports' GAK
    normalisers and the SPGPs' pseudo-input norms (``ivm_import_norms``,
    ``spgp_pseudo_sq``); each is None where it does not apply."""
    norms = None if model.ivm is None else ivm_import_norms(model.ivm)
    sq = None if model.spgp.kernel != "se" else jax.vmap(spgp_pseudo_sq)(model.spgp)
    return norms, sq


def _online(
    model: _StateModel, consts, cal: _Calibration, positions, valid, objects, next_table,
    available, *, fps, hands, cfg, A, vel_frames,
):  # fmt: skip
    """The jitted online path for one progress state (eqs. 1-4 and the variance model);
    ``consts`` is ``_constants(model)``; ``available`` (A,) bool, at least one True."""
    norms, pseudo_sq = consts
    F, pos = window_features(positions, valid, fps, objects, hands, cfg)  # (n_p, D)
    n_p, J = pos.shape[:2]
    last = jnp.max(jnp.where(valid, jnp.arange(n_p)[:, None], -1), axis=0)  # (J,)
    age = (n_p - 1 - jnp.min(last)).astype(pos.dtype) / fps  # the stalest joint's anchor
    if model.knn is not None:
        pc = knn_predict_proba(model.knn, F[None])[0]
        proba = jnp.zeros(A).at[model.class_index].set(pc)
    elif model.ivm is None:
        proba = jnp.zeros(A).at[model.class_index[0]].set(1.0)
    else:
        pc = ivm_predict_proba(model.ivm, F[None], import_norms=norms)[0]
        proba = jnp.zeros(A).at[model.class_index].set(pc)
    seen = jnp.zeros(A, bool).at[model.class_index].set(True)
    n_unseen = A - jnp.sum(seen)
    w_unseen = jnp.where(n_unseen > 0, cal.unseen_weight, 0.0)
    proba = jnp.where(seen, proba * (1 - w_unseen), w_unseen / jnp.maximum(n_unseen, 1))
    # conditioned on the current action being available: the seen actions' weight goes
    # to the available ones among them (an even split over the available actions if none
    # had weight); the catch-all hypotheses (unseen actions) keep theirs
    catch = jnp.where(seen, 0.0, proba)
    kept = jnp.where(available & seen, proba, 0.0)
    total = jnp.sum(kept)
    even = available / jnp.maximum(jnp.sum(available), 1)
    cond = jnp.where(total > 0, kept / jnp.where(total > 0, total, 1.0), even)
    proba = catch + (1.0 - jnp.sum(catch)) * cond
    x = F.reshape(1, -1) if model.spgp.kernel == "se" else F[None]
    mean_d, var_d = jax.vmap(lambda p, q: spgp_predict(p, x, noise=True, pseudo_sq=q))(
        model.spgp, pseudo_sq
    )  # (A, 1, P)
    mean_d, var_d = mean_d[:, 0], var_d[:, 0]
    var_d = jnp.where(model.has_spgp[:, None], var_d, model.pooled_var[None])
    mean_d = jnp.where(model.has_spgp[:, None], mean_d, 0.0)
    n_f = cfg.n_f
    prior = damped_velocity(pos, n_f, fps, cal.gain, vel_frames)  # (n_f, J, 3)
    mean = prior[None] + mean_d.reshape(A, n_f, J, 3)
    aged = _growth(cal.growth_coef, cal.growth_power, age)  # (J, 3) D(anchor age)
    # the SPGPs' variance is of the observed future: less its sensing part N_k, it is
    # of the true future (the sensing variance of the anchor is added below)
    motion = jnp.maximum(var_d.reshape(A, n_f, J, 3) - cal.target_noise, 0.0) + aged
    var = motion * cal.scale[:, None, None] + cal.sensing_var
    var = jnp.where(seen[:, None, None, None], var, cal.catchall_var[None] + aged)
    nxt = proba @ next_table  # (A,) eq. 1 marginalised over the current action
    return proba, nxt, mean, var, pos[-1], age


def _pad_stack(params: list[SPGPParams]) -> SPGPParams:
    """Stack SPGPs with different M by padding pseudo-inputs (zero weights, zero Q)."""
    Mmax = max(p.Z.shape[0] for p in params)

    def pad(p: SPGPParams) -> SPGPParams:
        k = Mmax - p.Z.shape[0]
        if k == 0:
            return p
        Z = jnp.concatenate([p.Z, jnp.repeat(p.Z[:1], k, axis=0)], axis=0)
        W = jnp.concatenate([p.W, jnp.zeros((k, p.W.shape[1]), p.W.dtype)], axis=0)
        Q = jnp.pad(p.Q, ((0, k), (0, k)))
        return dataclasses.replace(p, Z=Z, W=W, Q=Q)

    padded = [pad(p) for p in params]
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *padded)


_SIZE_BUCKET = 16


def _left_out_groups(subject, demo) -> np.ndarray | None:
    """What a new input is new in: subjects if two or more, else recordings, else rows."""
    for g in (subject, demo):
        if len(np.unique(g)) >= 2:
            return np.asarray(g)
    return None


def _balanced(idx, labels, n_max: int, rng) -> np.ndarray:
    """A subsample of the windows idx: at most n_max, as equal per class as they allow.

    Without labels, a uniform subsample. Sizes above 32 are rounded down to a multiple
    of 16, so that models of similar groups share one compiled training program.
    """
    n = min(len(idx), n_max)
    if n > 2 * _SIZE_BUCKET:
        n -= n % _SIZE_BUCKET
    if labels is None or n == len(idx):
        return np.sort(rng.choice(idx, n, replace=False)) if n < len(idx) else idx
    classes, counts = np.unique(labels, return_counts=True)
    quota = np.zeros(len(classes), int)
    left = n
    for i, k in enumerate(np.argsort(counts)):  # water-filling: small classes keep all
        quota[k] = min(counts[k], left // (len(classes) - i))
        left -= quota[k]
    pick = [rng.choice(idx[labels == c], q, replace=False) for c, q in zip(classes, quota)]
    return np.sort(np.concatenate(pick))


class IntentionPredictor:
    """Eq. 4: ``p(xi_next | F, p) = sum_c p(c | F, p) p(xi_next | F, p, c)``.

    Example:
      >>> from iamp_jax.human import synthetic
      >>> from iamp_jax.predict import IntentionPredictor, PredictorConfig
      >>> db = synthetic.table_task(n_subjects=2, demos_per_subject=1)
      >>> cfg = PredictorConfig(spgp_steps=10, ivm_sigma=5.0, ivm_lam=1e-3, max_windows=60,
      ...                       progress=False)
      >>> pred = IntentionPredictor().fit(db, cfg)
      >>> d = db[0]
      >>> out = pred.predict(d.positions[20:30], [0, 0, 0, 0], valid=d.valid[20:30])
      >>> out.mean.shape
      (4, 15, 10, 3)
    """

    def fit(self, db: MotionDatabase, config: PredictorConfig | None = None) -> IntentionPredictor:
        """Train on a MotionDatabase (see the module docstring).

        Trains the IVMs, SPGPs and coherence tables, the sensing and growth models and,
        with ``config.calibrate``, the per-lead-time variance scales on held-out training
        subjects (``calibration_scale_``; ``calibration_report_`` has their coverage).
        ``fit_report_`` has the wall time of each part (windows, IVMs and their
        hyperparameter search, SPGPs, total), s.
        """
        if not isinstance(db, MotionDatabase):
            raise ValueError("fit needs a MotionDatabase (see iamp_jax.human).")
        cfg = config or PredictorConfig()
        fc = cfg.features
        A = db.n_actions
        objects = db[0].objects
        for d in db:
            if (d.objects is None) != (objects is None) or (
                objects is not None and d.objects.shape != objects.shape
            ):
                raise ValueError("all demonstrations must share the same object layout.")
        t_start = time.perf_counter()
        times = dict(windows_s=0.0, ivm_s=0.0, ivm_selection_s=0.0, knn_s=0.0, spgp_s=0.0)
        report = {}
        W = windows(db, db.skeleton, fc)
        times["windows_s"] = time.perf_counter() - t_start
        fps = float(db[0].fps)
        prog = np.concatenate(
            [progress_states(d.labels, A)[W.frame[W.demo == i]] for i, d in enumerate(db)]
        )
        cur = np.concatenate([d.labels[W.frame[W.demo == i]] for i, d in enumerate(db)])
        subject = np.array([db[i].subject for i in W.demo])
        # the physical prior: damped constant velocity, frames and gains by least squares
        best = None
        for k in cfg.velocity_frames:
            g = fit_gains(W.pose, W.xi_next, fps, k)
            prior = np.asarray(damped_velocity(W.pose, fc.n_f, fps, g, k))
            err = float(np.mean((prior - W.xi_next) ** 2))
            if best is None or err < best[0]:
                best = (err, k, g, prior)
        _, self.velocity_frames_, gain, prior = best
        disp = (W.xi_next - W.xi_now[:, None]).reshape(len(cur), -1)
        resid = (W.xi_next - prior).reshape(len(cur), -1)
        groups, group_names = feature_groups(
            fc, db.skeleton.n_joints, len(db.skeleton.hands), 0 if objects is None else len(objects)
        )
        now_ids = [k for k, g in enumerate(group_names) if g in cfg.ivm_now_groups]
        now_channels = np.isin(groups, now_ids) if now_ids else None
        now_weight = cfg.ivm_now_weight if now_ids else 0.0  # no group: no current-pose term
        self.coherence_ = TemporalCoherence(A).fit([d.labels for d in db])
        keys = [progress_key(p) for p in prog]
        rng = np.random.default_rng(cfg.seed)
        states = sorted(set(keys))
        models, tables = {}, {}
        bar = tqdm(states, desc="IntentionPredictor", disable=not cfg.progress)
        pooled_var = resid.var(0) + 1e-6
        key_arr = np.array([hash(k) for k in keys])
        for key in bar:
            idx = np.flatnonzero(key_arr == hash(key))
            classes = np.unique(cur[idx])
            ivm = knn = None
            if len(classes) > 1:
                sel = _balanced(idx, cur[idx], cfg.max_windows, rng)
                prior = np.bincount(cur[idx], minlength=A)[classes]
                choice = dict(ivm_nll=None, knn_nll=None)
                if cfg.intention in ("ivm", "auto"):
                    clf = IVM(
                        kernel=cfg.ivm_kernel,
                        sigma=cfg.ivm_sigma,
                        lam=cfg.ivm_lam,
                        max_import=cfg.ivm_max_import,
                        standardize=groups,
                        cv_folds=cfg.ivm_cv_folds,
                        now_weight=now_weight,
                        now_channels=now_channels,
                        seed=cfg.seed,
                        cv_score=cfg.intention == "auto",
                    ).fit(W.F_prev[sel], cur[sel], groups=subject[sel], class_prior=prior)
                    ivm, classes = clf.params_, clf.classes_
                    times["ivm_s"] += clf.fit_seconds_
                    times["ivm_selection_s"] += clf.selection_seconds_
                    choice["ivm_nll"] = clf.cv_nll_
                if cfg.intention in ("knn", "auto"):
                    t0 = time.perf_counter()
                    ref = sel
                    if len(sel) > cfg.knn_max_refs:
                        ref = _balanced(
                            sel, cur[sel], cfg.knn_max_refs, np.random.default_rng(cfg.seed)
                        )
                    nn = DTWKNN(standardize=groups).fit(
                        W.F_prev[ref], cur[ref], groups=subject[ref], class_prior=prior
                    )
                    times["knn_s"] += time.perf_counter() - t0
                    choice.update(knn_nll=nn.cv_nll_, knn_accuracy=nn.cv_accuracy_)
                    ivm_nll = choice["ivm_nll"]
                    if cfg.intention == "knn" or ivm_nll is None or nn.cv_nll_ < ivm_nll:
                        ivm, knn, classes = None, nn.params_, nn.classes_
                choice["served"] = "knn" if knn is not None else "ivm"
                report[key] = choice
            spgps, has = [], np.zeros(A, bool)
            template = None
            for c in range(A):
                ic = idx[cur[idx] == c]
                if len(ic) < 2:
                    spgps.append(None)
                    continue
                sel = _balanced(ic, None, cfg.max_windows, rng)
                t0 = time.perf_counter()
                X = W.F_prev[sel]
                X = X.reshape(len(X), -1) if cfg.spgp_kernel == "se" else X
                m = SPGP(
                    kernel=cfg.spgp_kernel,
                    n_pseudo=cfg.n_pseudo,
                    steps=cfg.spgp_steps,
                    standardize=groups,
                    seed=cfg.seed,
                    variance_scale=cfg.spgp_variance,
                ).fit(X, resid[sel], groups=_left_out_groups(subject[sel], W.demo[sel]))
                spgps.append(m.params_)
                times["spgp_s"] += time.perf_counter() - t0
                template = template or m.params_
                has[c] = True
            spgps = [p if p is not None else template for p in spgps]
            models[key] = _StateModel(
                ivm=ivm,
                knn=knn,
                class_index=jnp.asarray(classes, jnp.int32),
                spgp=_pad_stack(spgps),
                has_spgp=jnp.asarray(has),
                pooled_var=jnp.asarray(pooled_var, jnp.float32),
            )
            nt = np.stack([self.coherence_.predict(np.asarray(key), c).proba for c in range(A)])
            tables[key] = jnp.asarray(nt, jnp.float32)
        self.models_, self.next_tables_ = models, tables
        self.intention_report_ = report
        self.config_, self.skeleton_, self.action_names_ = cfg, db.skeleton, db.action_names
        self.fps_ = fps
        self.objects_ = None if objects is None else jnp.asarray(objects, jnp.float32)
        self._compiled = {}
        sensing = _sensing_var(db, cfg)
        coef, power = _fit_growth(db, cfg, sensing)
        spread = np.maximum(np.mean(disp**2, 0), np.mean(resid**2, 0))  # hold or prior error
        catchall = cfg.catchall_factor * spread.reshape(fc.n_f, -1, 3) + sensing
        f32 = lambda a: jnp.asarray(a, jnp.float32)  # noqa: E731
        self.calibration_ = _Calibration(
            sensing_var=f32(sensing),
            growth_coef=f32(coef),
            growth_power=f32(power),
            scale=jnp.ones(fc.n_f, jnp.float32),
            target_noise=f32(_target_noise(db, cfg)),
            catchall_var=f32(catchall),
            unseen_weight=f32(cfg.unseen_weight),
            gain=f32(gain),
        )
        self.calibration_report_ = None
        if cfg.calibrate:
            scale, report = _fit_scales(db, cfg)
            self.calibration_ = dataclasses.replace(self.calibration_, scale=f32(scale))
            self.calibration_report_ = report
        self.fit_report_ = dict(times, total_s=time.perf_counter() - t_start)
        return self

    @property
    def calibration_scale_(self) -> np.ndarray:
        """(n_f,) fitted per-lead-time variance scales s_k (ones when not calibrated)."""
        self._check_fitted()
        return np.asarray(self.calibration_.scale)

    # ---- prediction ------------------------------------------------------------------

    def _check_fitted(self):
        if not hasattr(self, "models_"):
            raise ValueError("this IntentionPredictor is not fitted yet; call fit(db) first.")

    def warm_up(self) -> float:
        """Compile the online path of every progress state now (a control loop calls this
        before its first step, so that no step compiles). Returns the seconds it took."""
        self._check_fitted()
        t0 = time.perf_counter()
        n_p, J = self.config_.features.n_p, self.skeleton_.n_joints
        pose = np.zeros((n_p, J, 3), np.float32)
        for key in self.models_:
            jax.block_until_ready(self.predict(pose, np.asarray(key)).mean)
        return time.perf_counter() - t0

    def _serve(self, progress) -> tuple[tuple[int, ...], str]:
        key = progress_key(progress)
        if key in self.models_:
            return key, "exact"
        p = np.asarray(key)
        best = min(self.models_, key=lambda k: (np.abs(np.asarray(k) - p).sum(), k))
        return best, "nearest-progress"

    def predict(
        self, positions, progress, valid=None, objects=None, available=None
    ) -> HumanPrediction:
        """Predict from the last n_p tracked frames.

        Args:
          positions: (n_p, J, 3) joint positions, m (NaN allowed where untracked).
          progress: (A,) counts of completed actions (the progress state p).
          valid: optional (n_p, J) bool tracking mask (default: finite positions).
          objects: optional (O, 3) current object positions, m (default: the training
            layout); objects move when the robot delivers them. Traced: no recompile.
          available: optional (A,) bool, the actions that can be under way now (in the
            table task: the objects the robot has delivered and the person has not
            finished taking). The current-action probabilities of the actions seen at
            the progress state are conditioned on it (eq. 3 times the indicator,
            renormalised to their total; an even split over the available actions if the
            IVM gave them no weight), the catch-all hypotheses of unseen actions keep
            their weight (they stand for what the model never saw), and
            ``next_action_proba`` follows them. Default: every action. Traced: no
            recompile.

        Returns:
          HumanPrediction with per-action means and variances over the next n_f frames.
        """
        self._check_fitted()
        cfg = self.config_
        positions = np.asarray(positions, np.float32)
        n_p, J = cfg.features.n_p, self.skeleton_.n_joints
        if positions.shape != (n_p, J, 3):
            raise ValueError(
                f"positions must have shape ({n_p}, {J}, 3) (the last n_p frames of the "
                f"{self.skeleton_.name} skeleton), got {positions.shape}."
            )
        valid = np.all(np.isfinite(positions), -1) if valid is None else np.asarray(valid, bool)
        if valid.shape != (n_p, J):
            raise ValueError(f"valid must have shape ({n_p}, {J}), got {valid.shape}.")
        if not valid.any(axis=0).all():
            missing = [self.skeleton_.joints[j] for j in np.flatnonzero(~valid.any(0))]
            raise ValueError(
                f"joints {missing} are untracked in the whole window; wait for "
                "tracking to recover or hold the last prediction."
            )
        A = len(self.action_names_)
        progress = np.asarray(progress)
        if progress.shape != (A,):
            raise ValueError(f"progress must have shape ({A},), got {progress.shape}.")
        if available is None:
            avail = np.ones(A, bool)
        else:
            avail = np.asarray(available)
            if avail.shape != (A,) or avail.dtype != bool:
                raise ValueError(
                    f"available must be a ({A},) bool mask of the actions that can be under "
                    f"way, got {avail.dtype} {avail.shape}."
                )
            if not avail.any():
                raise ValueError(
                    "available marks no action: the person cannot be doing any of them "
                    "(they are waiting); predict with available=None, or hold the current "
                    "pose as the closed loop does (sim.LoopConfig.task_aware)."
                )
        key, source = self._serve(progress)
        compiled = self._compiled.get(key)
        if compiled is None:
            fn = jax.jit(
                lambda m, k, c, x, v, o, t, a: _online(
                    m, k, c, x, v, o, t, a, fps=self.fps_, hands=self.skeleton_.hands,
                    cfg=cfg.features, A=A, vel_frames=self.velocity_frames_,
                )
            )  # fmt: skip
            compiled = self._compiled[key] = (fn, jax.jit(_constants)(self.models_[key]))
        fn, consts = compiled
        pos = np.where(valid[..., None], positions, 0.0)
        cal = self.calibration_
        obj = self.objects_
        if objects is not None:
            if obj is None:
                raise ValueError("this predictor was trained without objects; omit objects.")
            obj = np.asarray(objects, np.float32)
            if obj.shape != self.objects_.shape or not np.all(np.isfinite(obj)):
                raise ValueError(
                    f"objects must be finite with shape {tuple(self.objects_.shape)} (the "
                    f"training layout), got {obj.shape}."
                )
        proba, nxt, mean, var, anchor, age = fn(
            self.models_[key], consts, cal, pos, valid, obj, self.next_tables_[key], avail
        )
        return HumanPrediction(
            proba,
            nxt,
            mean,
            var,
            anchor=anchor,
            anchor_age=age,
            sensing_var=cal.sensing_var,
            growth_coef=cal.growth_coef,
            growth_power=cal.growth_power,
            dt=1.0 / self.fps_,
            source_code=np.int32(SOURCES.index(source)),
        )

    # ---- persistence -------------------------------------------------------------------

    def save(self, path) -> Path:
        """Write a versioned ``.npz`` with a SHA-256 checksum of every array."""
        self._check_fitted()
        arrays, states = {}, []
        for i, (key, m) in enumerate(self.models_.items()):
            leaves = jax.tree_util.tree_leaves(m)
            for j, leaf in enumerate(leaves):
                arrays[f"s{i}_{j}"] = np.asarray(leaf)
            arrays[f"t{i}"] = np.asarray(self.next_tables_[key])
            states.append(
                dict(
                    key=list(key),
                    n_leaves=len(leaves),
                    has_ivm=m.ivm is not None,
                    ivm_kernel=None if m.ivm is None else m.ivm.kernel,
                    ivm_shift=m.ivm is not None and m.ivm.logit_shift is not None,
                    ivm_now_frames=None if m.ivm is None else m.ivm.now_frames,
                    has_knn=m.knn is not None,
                    knn_k=None if m.knn is None else m.knn.k,
                    spgp_kernel=m.spgp.kernel,
                    spgp_var_scale=m.spgp.var_scale is not None,
                )
            )
        header = dict(
            config=dataclasses.asdict(self.config_),
            skeleton=dataclasses.asdict(self.skeleton_),
            action_names=list(self.action_names_),
            fps=self.fps_,
            velocity_frames=self.velocity_frames_,
            states=states,
            has_objects=self.objects_ is not None,
            calibration_report=self.calibration_report_,
            intention_report=[dict(key=list(k), **v) for k, v in self.intention_report_.items()],
        )
        if self.objects_ is not None:
            arrays["objects"] = np.asarray(self.objects_)
        for f in dataclasses.fields(_Calibration):
            arrays[f"cal_{f.name}"] = np.asarray(getattr(self.calibration_, f.name))
        return write_archive(path, _KIND, PREDICTOR_FORMAT_VERSION, header, arrays)

    @classmethod
    def load(cls, path) -> IntentionPredictor:
        """Read a file written by ``save``; ValueError on a corrupt or mismatched file."""
        from ..human import Skeleton

        header, arrays = read_archive(path, _KIND, PREDICTOR_FORMAT_VERSION)
        self = cls()
        c = header["config"]
        c = {k: tuple(v) if isinstance(v, list) else v for k, v in c.items()}
        self.config_ = PredictorConfig(**{**c, "features": FeatureConfig(**c["features"])})
        self.skeleton_ = Skeleton.from_dict(header["skeleton"])
        self.action_names_ = tuple(header["action_names"])
        self.fps_ = header["fps"]
        self.velocity_frames_ = int(header["velocity_frames"])
        self.objects_ = jnp.asarray(arrays["objects"]) if header["has_objects"] else None
        self.models_, self.next_tables_, self._compiled = {}, {}, {}
        for i, st in enumerate(header["states"]):
            template = _template(st)
            treedef = jax.tree_util.tree_structure(template)
            leaves = [jnp.asarray(arrays[f"s{i}_{j}"]) for j in range(st["n_leaves"])]
            key = tuple(st["key"])
            self.models_[key] = jax.tree_util.tree_unflatten(treedef, leaves)
            self.next_tables_[key] = jnp.asarray(arrays[f"t{i}"])
        self.calibration_ = _Calibration(
            **{
                f.name: jnp.asarray(arrays[f"cal_{f.name}"])
                for f in dataclasses.fields(_Calibration)
            }
        )
        self.calibration_report_ = header.get("calibration_report")
        self.intention_report_ = {
            tuple(r.pop("key")): r for r in [dict(r) for r in header.get("intention_report", [])]
        }
        return self


def _template(st) -> _StateModel:
    z = jnp.zeros(())
    shift = z if st.get("ivm_shift") else None
    ivm = (
        IVMParams(
            z,
            z,
            z,
            z,
            z,
            logit_shift=shift,
            kernel=st["ivm_kernel"],
            import_now=z,
            now_weight=z,
            now_sigma=z,
            now_frames=st["ivm_now_frames"],
            now_mask=z,
        )  # fmt: skip
        if st["has_ivm"]
        else None
    )
    scale = z if st.get("spgp_var_scale") else None
    spgp = SPGPParams(
        z, z, z, z, z, z, z, z, z, noise_var=z, var_scale=scale, kernel=st["spgp_kernel"]
    )
    knn = DTWKNNParams(z, z, z, z, z, z, z, k=st["knn_k"]) if st.get("has_knn") else None
    return _StateModel(ivm, knn, z, spgp, z, z)


# ---- the variance model (fit-time helpers) --------------------------------------------
