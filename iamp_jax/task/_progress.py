"""Progress states p (paper III.A): which actions have been completed so far."""

from __future__ import annotations

import numpy as np

__all__ = ["segments", "progress_states", "next_actions", "progress_key"]


def segments(labels) -> list[tuple[int, int, int]]:
    """Runs of equal labels as ``(label, start, stop)`` (stop exclusive)."""
    labels = np.asarray(labels)
    if labels.ndim != 1 or len(labels) == 0:
        raise ValueError(f"labels must be a non-empty 1-D sequence, got shape {labels.shape}.")
    cut = np.flatnonzero(np.diff(labels)) + 1
    starts = np.concatenate([[0], cut])
    stops = np.concatenate([cut, [len(labels)]])
    return [(int(labels[a]), int(a), int(b)) for a, b in zip(starts, stops)]


def progress_states(labels, n_actions: int) -> np.ndarray:
    """Progress state of every frame: counts of actions completed before its segment.

    An action is complete once its segment has ended (the label changed), so the current
    action is never part of the current progress state.

    Args:
      labels: (T,) int action labels.
      n_actions: number of human actions m^h.

    Returns:
      (T, n_actions) int counts (0/1 when every action is done at most once).
    """
    out = np.zeros((len(labels), n_actions), np.int64)
    done = np.zeros(n_actions, np.int64)
    for lab, a, b in segments(labels):
        if lab >= n_actions:
            raise ValueError(f"label {lab} >= n_actions={n_actions}.")
        out[a:b] = done
        done[lab] += 1
    return out


def next_actions(labels) -> np.ndarray:
    """Label of the segment after each frame's segment; -1 in the last segment."""
    labels = np.asarray(labels)
    out = np.full(len(labels), -1, np.int64)
    segs = segments(labels)
    for (_, a, b), nxt in zip(segs, segs[1:] + [(-1, 0, 0)]):
        out[a:b] = nxt[0]
    return out


def progress_key(progress) -> tuple[int, ...]:
    """Hashable key of one progress state (counts per action)."""
    return tuple(int(x) for x in np.asarray(progress).ravel())
