"""Partial-order task specifications in the paper's notation (Table I "Task Order").

``"(0,1)->(2,3)"``: actions 0 and 1 in any order, then 2 and 3 in any order.
``"0->1->2->3"``: a fixed sequence. ``"random"``: every action, any order.
"""

from __future__ import annotations

import itertools
import re
from dataclasses import dataclass

import numpy as np

__all__ = ["TaskOrder"]


@dataclass(frozen=True)
class TaskOrder:
    """Sequential groups of actions; the actions inside a group may come in any order."""

    groups: tuple[tuple[int, ...], ...]

    def __post_init__(self):
        flat = [a for g in self.groups for a in g]
        if not flat:
            raise ValueError("a task order needs at least one action.")
        if len(set(flat)) != len(flat):
            raise ValueError(f"an action appears twice in the task order {self}.")
        if any(len(g) == 0 for g in self.groups):
            raise ValueError("empty group in task order.")

    @classmethod
    def parse(cls, spec: str, actions=None) -> TaskOrder:
        """Parse ``"(0,1)->(2,3)"``, ``"0->1->2->3"`` or ``"random"`` (needs ``actions``)."""
        text = spec.strip().replace(" ", "")
        if text.lower() == "random":
            if actions is None:
                raise ValueError("'random' needs the list of actions, e.g. actions=range(4).")
            return cls((tuple(int(a) for a in actions),))
        groups = []
        for part in text.split("->"):
            m = re.fullmatch(r"\((\d+(?:,\d+)*)\)|(\d+)", part)
            if m is None:
                raise ValueError(
                    f"cannot parse task order {spec!r} at {part!r}; use e.g. '(0,1)->(2,3)', "
                    "'0->1->2->3' or 'random'."
                )
            groups.append(tuple(int(x) for x in (m.group(1) or m.group(2)).split(",")))
        order = cls(tuple(groups))
        if actions is not None and set(order.actions) != set(int(a) for a in actions):
            raise ValueError(
                f"task order {spec!r} uses actions {sorted(order.actions)}, expected "
                f"{sorted(int(a) for a in actions)}."
            )
        return order

    @property
    def actions(self) -> tuple[int, ...]:
        return tuple(a for g in self.groups for a in g)

    def __str__(self) -> str:
        return "->".join(
            str(g[0]) if len(g) == 1 else "(" + ",".join(map(str, g)) + ")" for g in self.groups
        )

    def orders(self) -> list[tuple[int, ...]]:
        """Every total order the specification allows."""
        return [
            tuple(a for p in perm for a in p)
            for perm in itertools.product(*(itertools.permutations(g) for g in self.groups))
        ]

    def allowed_next(self, done) -> tuple[int, ...]:
        """Actions that may come next once the actions in ``done`` are complete."""
        done = set(done)
        for g in self.groups:
            rest = [a for a in g if a not in done]
            if rest:
                return tuple(rest)
        return ()

    def sample(
        self, rng: np.random.Generator, priority=None, strength: float = 0.0
    ) -> tuple[int, ...]:
        """Draw one allowed order.

        Args:
          rng: random generator.
          priority: optional {action: score} of a subject's personal preference.
          strength: how strongly the preference is followed (0: uniform; large: always the
            highest-priority allowed action). Choice probabilities are softmax(strength * score).
        """
        done: list[int] = []
        while True:
            options = self.allowed_next(done)
            if not options:
                return tuple(done)
            if priority is None or strength == 0.0:
                pick = options[rng.integers(len(options))]
            else:
                s = np.array([priority[a] for a in options], np.float64) * strength
                p = np.exp(s - s.max())
                pick = options[rng.choice(len(options), p=p / p.sum())]
            done.append(pick)
