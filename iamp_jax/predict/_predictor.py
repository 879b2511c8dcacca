"""IntentionPredictor: IVM + SPGP + temporal coherence combined per eq. 4 (paper IV.B).

Training (``fit``) collects windows ``(F_prev, p, c, xi_next)`` from a MotionDatabase. It
then trains:
- one IVM per progress state p, for p(c | F_prev, p) (eq. 3);
- one SPGP per (p, c), for p(xi_next | F_prev, p, c) (eq. 2), predicting the
  displacement from the current pose;
- the temporal-coherence histograms (eq. 1).

Prediction (``predict``) runs in three steps:
1. Fill and featurise the last n_p frames.
2. Run one jitted function per progress state (static shapes): the IVM, the A stacked
   SPGPs and the mixture weights.
3. Return a HumanPrediction.

Fallbacks (reported in ``HumanPrediction.source``):
- An unseen progress state uses the nearest seen state (fewest differing action counts).
- A single-class state has ``p(c) = 1`` for its only action.
- An action that has no SPGP at p holds the current pose with the pooled variance (its
  weight there is 0).
Untracked frames in the window are filled by interpolation (``human.fill_invalid``); a
window with no tracked frame at all raises ValueError.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from .._archive import read_archive, write_archive
from ..human import FeatureConfig, MotionDatabase, fill_invalid, frame_features, windows
from ..task import progress_key, progress_states
from ._coherence import TemporalCoherence
from ._ivm import IVM, IVMParams, ivm_predict_proba
from ._spgp import SPGP, SPGPParams, spgp_predict

__all__ = ["PredictorConfig", "HumanPrediction", "IntentionPredictor", "PREDICTOR_FORMAT_VERSION"]

PREDICTOR_FORMAT_VERSION = 1
_KIND = "iamp_jax.IntentionPredictor"


@dataclass(frozen=True)
class PredictorConfig:
    """Training settings (static)."""

    features: FeatureConfig = FeatureConfig()
    n_pseudo: int = 100
    """SPGP pseudo-inputs M (the paper's 100; fewer for small groups)."""
    spgp_kernel: str = "se"
    """"se" on flattened windows (default, 8x faster to train) or "gak"."""
    spgp_steps: int = 100
    ivm_kernel: str = "gak"
    ivm_sigma: float | None = None
    ivm_lam: float | None = None
    ivm_max_import: int = 60
    max_windows: int = 400
    """Windows per model (uniform subsample; bounds training time)."""
    progress: bool = True
    seed: int = 0


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class HumanPrediction:
    """Predicted human intention and short-term motion (eq. 4 mixture components)."""

    action_proba: jax.Array
    """(A,) current-action probabilities p(c | F, p) (eq. 3)."""
    next_action_proba: jax.Array
    """(A,) next-action probabilities sum_c p(c | F, p) p(n | p, c) (eq. 1)."""
    mean: jax.Array
    """(A, n_f, J, 3) per-action predicted joint positions, m."""
    var: jax.Array
    """(A, n_f, J, 3) per-action per-channel variances, m^2."""
    dt: float = field(metadata=dict(static=True), default=1 / 15)
    """Time between predicted frames, s."""
    source: str = field(metadata=dict(static=True), default="exact")
    """How the progress state was served: "exact" or "nearest-progress"."""


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class _StateModel:
    ivm: IVMParams | None
    """Classifier at this progress state (None when only one action occurs)."""
    class_index: jax.Array
    """(C,) global action index of each IVM class (or the single action)."""
    spgp: SPGPParams
    """Stacked per-action SPGPs, leading axis A (padded pseudo-inputs contribute 0)."""
    has_spgp: jax.Array
    """(A,) bool: a model exists for (p, c)."""
    pooled_var: jax.Array
    """(P,) fallback displacement variance."""


def _online(model: _StateModel, positions, valid, objects, next_table, *, fps, hands, cfg, A):
    """The jitted online path for one progress state."""
    pos = fill_invalid(positions, valid)
    F = frame_features(pos, fps, objects, hands, cfg)  # (n_p, D)
    if model.ivm is None:
        proba = jnp.zeros(A).at[model.class_index[0]].set(1.0)
    else:
        pc = ivm_predict_proba(model.ivm, F[None])[0]
        proba = jnp.zeros(A).at[model.class_index].set(pc)
    x = F.reshape(1, -1) if model.spgp.kernel == "se" else F[None]
    mean_d, var_d = jax.vmap(lambda p: spgp_predict(p, x))(model.spgp)  # (A, 1, P)
    mean_d, var_d = mean_d[:, 0], var_d[:, 0]
    var_d = jnp.where(model.has_spgp[:, None], var_d, model.pooled_var[None])
    mean_d = jnp.where(model.has_spgp[:, None], mean_d, 0.0)
    J = pos.shape[1]
    n_f = cfg.n_f
    mean = pos[-1][None, None] + mean_d.reshape(A, n_f, J, 3)
    nxt = proba @ next_table  # (A,) eq. 1 marginalised over the current action
    return proba, nxt, mean, var_d.reshape(A, n_f, J, 3)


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
        """Train on a MotionDatabase (see the module docstring)."""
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
        W = windows(db, db.skeleton, fc)
        prog = np.concatenate(
            [progress_states(d.labels, A)[W.frame[W.demo == i]] for i, d in enumerate(db)]
        )
        cur = np.concatenate([d.labels[W.frame[W.demo == i]] for i, d in enumerate(db)])
        disp = (W.xi_next - W.xi_now[:, None]).reshape(len(cur), -1)
        self.coherence_ = TemporalCoherence(A).fit([d.labels for d in db])
        keys = [progress_key(p) for p in prog]
        rng = np.random.default_rng(cfg.seed)

        def subsample(idx):
            if len(idx) <= cfg.max_windows:
                return idx
            return np.sort(rng.choice(idx, cfg.max_windows, replace=False))

        states = sorted(set(keys))
        models, tables = {}, {}
        bar = tqdm(states, desc="IntentionPredictor", disable=not cfg.progress)
        pooled_var = disp.var(0) + 1e-6
        for key in bar:
            idx = np.flatnonzero([k == key for k in keys])
            classes = np.unique(cur[idx])
            ivm = None
            if len(classes) > 1:
                sel = subsample(idx)
                clf = IVM(
                    kernel=cfg.ivm_kernel,
                    sigma=cfg.ivm_sigma,
                    lam=cfg.ivm_lam,
                    max_import=cfg.ivm_max_import,
                    seed=cfg.seed,
                ).fit(W.F_prev[sel], cur[sel])
                ivm, classes = clf.params_, clf.classes_
            spgps, has = [], np.zeros(A, bool)
            template = None
            for c in range(A):
                ic = idx[cur[idx] == c]
                if len(ic) < 2:
                    spgps.append(None)
                    continue
                sel = subsample(ic)
                X = W.F_prev[sel]
                X = X.reshape(len(X), -1) if cfg.spgp_kernel == "se" else X
                m = SPGP(
                    kernel=cfg.spgp_kernel,
                    n_pseudo=cfg.n_pseudo,
                    steps=cfg.spgp_steps,
                    seed=cfg.seed,
                ).fit(X, disp[sel])
                spgps.append(m.params_)
                template = template or m.params_
                has[c] = True
            spgps = [p if p is not None else template for p in spgps]
            models[key] = _StateModel(
                ivm=ivm,
                class_index=jnp.asarray(classes, jnp.int32),
                spgp=_pad_stack(spgps),
                has_spgp=jnp.asarray(has),
                pooled_var=jnp.asarray(pooled_var, jnp.float32),
            )
            nt = np.stack([self.coherence_.predict(np.asarray(key), c).proba for c in range(A)])
            tables[key] = jnp.asarray(nt, jnp.float32)
        self.models_, self.next_tables_ = models, tables
        self.config_, self.skeleton_, self.action_names_ = cfg, db.skeleton, db.action_names
        self.fps_ = float(db[0].fps)
        self.objects_ = None if objects is None else jnp.asarray(objects, jnp.float32)
        self._compiled = {}
        return self

    # ---- prediction ------------------------------------------------------------------

    def _check_fitted(self):
        if not hasattr(self, "models_"):
            raise ValueError("this IntentionPredictor is not fitted yet; call fit(db) first.")

    def _serve(self, progress) -> tuple[tuple[int, ...], str]:
        key = progress_key(progress)
        if key in self.models_:
            return key, "exact"
        p = np.asarray(key)
        best = min(self.models_, key=lambda k: (np.abs(np.asarray(k) - p).sum(), k))
        return best, "nearest-progress"

    def predict(self, positions, progress, valid=None) -> HumanPrediction:
        """Predict from the last n_p tracked frames.

        Args:
          positions: (n_p, J, 3) joint positions, m (NaN allowed where untracked).
          progress: (A,) counts of completed actions (the progress state p).
          valid: optional (n_p, J) bool tracking mask (default: finite positions).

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
        key, source = self._serve(progress)
        fn = self._compiled.get(key)
        if fn is None:
            fn = jax.jit(
                lambda m, x, v, o, t: _online(
                    m, x, v, o, t, fps=self.fps_, hands=self.skeleton_.hands, cfg=cfg.features, A=A
                )
            )
            self._compiled[key] = fn
        pos = np.where(valid[..., None], positions, 0.0)
        proba, nxt, mean, var = fn(
            self.models_[key], pos, valid, self.objects_, self.next_tables_[key]
        )
        return HumanPrediction(proba, nxt, mean, var, dt=1.0 / self.fps_, source=source)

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
                    spgp_kernel=m.spgp.kernel,
                )
            )
        header = dict(
            config=dataclasses.asdict(self.config_),
            skeleton=dataclasses.asdict(self.skeleton_),
            action_names=list(self.action_names_),
            fps=self.fps_,
            states=states,
            has_objects=self.objects_ is not None,
        )
        if self.objects_ is not None:
            arrays["objects"] = np.asarray(self.objects_)
        return write_archive(path, _KIND, PREDICTOR_FORMAT_VERSION, header, arrays)

    @classmethod
    def load(cls, path) -> IntentionPredictor:
        """Read a file written by ``save``; ValueError on a corrupt or mismatched file."""
        from ..human import Skeleton

        header, arrays = read_archive(path, _KIND, PREDICTOR_FORMAT_VERSION)
        self = cls()
        c = header["config"]
        self.config_ = PredictorConfig(**{**c, "features": FeatureConfig(**c["features"])})
        self.skeleton_ = Skeleton.from_dict(header["skeleton"])
        self.action_names_ = tuple(header["action_names"])
        self.fps_ = header["fps"]
        self.objects_ = jnp.asarray(arrays["objects"]) if header["has_objects"] else None
        self.models_, self.next_tables_, self._compiled = {}, {}, {}
        for i, st in enumerate(header["states"]):
            template = _template(st)
            treedef = jax.tree_util.tree_structure(template)
            leaves = [jnp.asarray(arrays[f"s{i}_{j}"]) for j in range(st["n_leaves"])]
            key = tuple(st["key"])
            self.models_[key] = jax.tree_util.tree_unflatten(treedef, leaves)
            self.next_tables_[key] = jnp.asarray(arrays[f"t{i}"])
        return self


def _template(st) -> _StateModel:
    z = jnp.zeros(())
    ivm = IVMParams(z, z, z, z, z, kernel=st["ivm_kernel"]) if st["has_ivm"] else None
    spgp = SPGPParams(z, z, z, z, z, z, z, z, z, kernel=st["spgp_kernel"])
    return _StateModel(ivm, z, spgp, z, z)
