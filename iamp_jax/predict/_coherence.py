"""Temporal coherence between actions (paper eq. 1).

From the label sequences, every frame s gives a tuple (p_s, c_s, n_s): the progress state,
the current action and the next action. Histograms ``h(n | p, c)`` of the next action at
each (p, c) pair seen give ``p(n = a_j | p, c) = h(a_j; p, c) / sum_k h(a_k; p, c)``.

Unseen (p, c) fall back, and the result says which level answered:
1. ``"exact"``: the histogram of (p, c).
2. ``"current"``: the histogram of c pooled over all progress states, keeping only the
   actions that are not yet complete in p and are not c.
3. ``"uniform"``: uniform over the actions not complete in p other than c (over all
   actions if none remain).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..task import next_actions, progress_key, progress_states

__all__ = ["TemporalCoherence", "NextAction"]


@dataclass(frozen=True)
class NextAction:
    """Next-action distribution and the fallback level that produced it."""

    proba: np.ndarray
    """(A,) probabilities p(n | p, c), summing to 1."""
    source: str
    """"exact", "current" or "uniform" (see the module docstring)."""


class TemporalCoherence:
    """Eq. 1 next-action model with documented back-off for unseen states."""

    def __init__(self, n_actions: int):
        if n_actions < 1:
            raise ValueError(f"n_actions must be >= 1, got {n_actions}.")
        self.n_actions = int(n_actions)
        self.counts_: dict[tuple[tuple[int, ...], int], np.ndarray] = {}
        self.by_current_: np.ndarray = np.zeros((n_actions, n_actions))

    def fit(self, label_sequences) -> TemporalCoherence:
        """Count (p_s, c_s, n_s) over every frame of every label sequence.

        Frames in a sequence's last segment have no next action and are not counted.
        """
        seqs = list(label_sequences)
        if not seqs:
            raise ValueError("TemporalCoherence.fit needs at least one label sequence.")
        A = self.n_actions
        counts: dict = {}
        by_current = np.zeros((A, A))
        for labels in seqs:
            labels = np.asarray(labels)
            if labels.size and labels.max() >= A:
                raise ValueError(f"label {labels.max()} >= n_actions={A}.")
            prog = progress_states(labels, A)
            nxt = next_actions(labels)
            for s in np.flatnonzero(nxt >= 0):
                key = (progress_key(prog[s]), int(labels[s]))
                counts.setdefault(key, np.zeros(A))[nxt[s]] += 1
                by_current[labels[s], nxt[s]] += 1
        self.counts_ = counts
        self.by_current_ = by_current
        return self

    def histogram(self, progress, current: int) -> np.ndarray | None:
        """Raw counts h(. ; p, c), or None when (p, c) was never seen."""
        return self.counts_.get((progress_key(progress), int(current)))

    def predict(self, progress, current: int) -> NextAction:
        """p(n | p, c) with back-off (module docstring).

        Args:
          progress: (A,) counts of completed actions.
          current: the current action index.
        """
        A = self.n_actions
        progress = np.asarray(progress)
        if progress.shape != (A,):
            raise ValueError(f"progress must have shape ({A},), got {progress.shape}.")
        if not 0 <= int(current) < A:
            raise ValueError(f"current action {current} outside [0, {A}).")
        h = self.histogram(progress, current)
        if h is not None and h.sum() > 0:
            return NextAction(h / h.sum(), "exact")
        open_ = (progress == 0) & (np.arange(A) != int(current))
        pooled = self.by_current_[int(current)] * open_
        if pooled.sum() > 0:
            return NextAction(pooled / pooled.sum(), "current")
        mask = open_ if open_.any() else np.ones(A, bool)
        return NextAction(mask / mask.sum(), "uniform")
