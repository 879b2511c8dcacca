"""Named scenarios: every row of the paper's Table I and Table II (VII.A, VII.B).

Each row fixes the arrangement (Fig. 4), the task order exactly as printed, the confidence
level, the robot and the person's behaviour, and carries the paper's figures for the
side-by-side table. Table II's rows ran on a real Fetch next to a real person; here they
run in simulation with the Fetch arm model and a simulated person who waves their arms
while waiting ("waving arms") or reaches across the robot's delivery path on purpose
("moving cans", paper VII.B's blocking person).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..human import synthetic
from ..task import TaskOrder

__all__ = ["Scenario", "TABLE1", "TABLE2", "scenario", "SCENARIOS"]


@dataclass(frozen=True)
class Scenario:
    """One row of Table I or II."""

    name: str
    group: str
    """The table's scenario group ("Different Arrangements", ...)."""
    arrangement: str
    order: str
    """Task order in the paper's notation; "random" is every action in any order."""
    delta: float
    robot: str = "iiwa14"
    behaviour: str = "normal"
    paper: dict = field(default_factory=dict, compare=False, hash=False)
    """The paper's figures: predict_ms, mhd_cm (None where it printed none),
    smooth_nopred, smooth_pred."""

    @property
    def task_order(self) -> TaskOrder:
        """The row's order over the arrangement's object ids."""
        return TaskOrder.parse(self.order, actions=synthetic.ARRANGEMENTS[self.arrangement])

    @property
    def task(self) -> synthetic.TableTaskConfig:
        """The synthetic task of the row (arrangement and order)."""
        return synthetic.TableTaskConfig(arrangement=self.arrangement, order=str(self.task_order))


def _paper(predict_ms, mhd_cm, smooth_nopred, smooth_pred):
    return dict(
        predict_ms=predict_ms, mhd_cm=mhd_cm, smooth_nopred=smooth_nopred, smooth_pred=smooth_pred
    )


_ARR, _TC, _CL = "Different Arrangements", "Temporal Coherence", "Confidence Level"

TABLE1 = (
    Scenario("1x4", _ARR, "1x4", "(0,1)->(2,3)", 0.95, paper=_paper(52.0, 6.7, 2.96, 1.08)),
    Scenario("2x2", _ARR, "2x2", "(1,5)->(2,6)", 0.95, paper=_paper(72.4, 6.2, 5.78, 1.04)),
    Scenario(
        "2x4", _ARR, "2x4", "(0,4)->(1,5)->(2,6)->(3,7)", 0.95, paper=_paper(169, 10.4, 4.82, 1.15)
    ),
    Scenario("sequential", _TC, "1x4", "0->1->2->3", 0.95, paper=_paper(52.1, 4.3, 1.79, 0.65)),
    Scenario("random", _TC, "1x4", "random", 0.95, paper=_paper(105, 8.2, 5.49, 1.21)),
    Scenario("(0,2)->(1,3)", _TC, "1x4", "(0,2)->(1,3)", 0.95, paper=_paper(51.7, 6.8, 3.21, 1.0)),
    Scenario("delta 0.90", _CL, "1x4", "0->(1,2)->3", 0.90, paper=_paper(47.2, 7.9, 2.90, 1.17)),
    Scenario("delta 0.95", _CL, "1x4", "0->(1,2)->3", 0.95, paper=_paper(50.7, None, 3.12, 1.28)),
    Scenario("delta 0.99", _CL, "1x4", "0->(1,2)->3", 0.99, paper=_paper(155, None, 3.76, 1.40)),
)
"""Table I: the simulated KUKA iiwa benchmark."""

TABLE2 = (
    Scenario(
        "waving arms",
        "Fetch",
        "1x4",
        "(0,1)->(2,3)",
        0.95,
        robot="fetch",
        behaviour="waving",
        paper=_paper(20.9, 5.0, 4.88, 0.91),
    ),  # fmt: skip
    Scenario(
        "moving cans",
        "Fetch",
        "1x4",
        "(0,1)->(2,3)",
        0.95,
        robot="fetch",
        behaviour="blocking",
        paper=_paper(51.7, 7.3, 5.13, 1.04),
    ),  # fmt: skip
)
"""Table II: the Fetch arm next to a person (simulated here)."""

SCENARIOS = {s.name: s for s in TABLE1 + TABLE2}


def scenario(name: str) -> Scenario:
    """The named row (``SCENARIOS``), e.g. ``scenario("2x4")``."""
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; choose from {sorted(SCENARIOS)}.")
    return SCENARIOS[name]
