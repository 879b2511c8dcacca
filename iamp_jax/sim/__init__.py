"""Closed-loop simulation: the MuJoCo scene, the simulated person, the replanning loop and
the named scenarios of the paper's Tables I and II (paper V, VII)."""

from ._loop import Dwell as Dwell
from ._loop import Episode as Episode
from ._loop import LoopConfig as LoopConfig
from ._loop import Move as Move
from ._loop import MoveQuery as MoveQuery
from ._loop import Phase as Phase
from ._loop import run_episode as run_episode
from ._loop import warm_up as warm_up
from ._metrics import TOP_FRACTION as TOP_FRACTION
from ._metrics import EpisodeMetrics as EpisodeMetrics
from ._metrics import PairedRatio as PairedRatio
from ._person import BEHAVIOURS as BEHAVIOURS
from ._person import KinectSensor as KinectSensor
from ._person import SimulatedPerson as SimulatedPerson
from ._records import Check as Check
from ._records import Delivery as Delivery
from ._records import Failure as Failure
from ._records import Fetch as Fetch
from ._records import HandPlot as HandPlot
from ._records import HandRecord as HandRecord
from ._records import HandScore as HandScore
from ._records import PlanOutcome as PlanOutcome
from ._records import StepRecord as StepRecord
from ._render import OffscreenUnavailable as OffscreenUnavailable
from ._render import SceneRenderer as SceneRenderer
from ._render import check_offscreen as check_offscreen
from ._render import offscreen_backend as offscreen_backend
from ._render import write_gif as write_gif
from ._reproduce import PAIRED as PAIRED
from ._reproduce import PAIRS as PAIRS
from ._reproduce import ReproduceConfig as ReproduceConfig
from ._reproduce import arm_loop as arm_loop
from ._reproduce import format_table as format_table
from ._reproduce import paired_ratios as paired_ratios
from ._reproduce import policy_chooser as policy_chooser
from ._reproduce import reproduce as reproduce
from ._reproduce import run_scenario as run_scenario
from ._reproduce import summarize as summarize
from ._reproduce import table_row as table_row
from ._reproduce import train_policy as train_policy
from ._reproduce import train_predictor as train_predictor
from ._scenarios import SCENARIOS as SCENARIOS
from ._scenarios import TABLE1 as TABLE1
from ._scenarios import TABLE2 as TABLE2
from ._scenarios import Scenario as Scenario
from ._scenarios import scenario as scenario
from ._scene import FETCH_BASE as FETCH_BASE
from ._scene import Contacts as Contacts
from ._scene import Distance as Distance
from ._scene import Scene as Scene
from ._scene import Table as Table
from ._track import Track as Track
from ._workspace import ROBOTS as ROBOTS
from ._workspace import Workspace as Workspace
from ._workspace import build_scene as build_scene
from ._workspace import workspace as workspace

__all__: list[str] = [
    "workspace",
    "Workspace",
    "build_scene",
    "ROBOTS",
    "SimulatedPerson",
    "KinectSensor",
    "BEHAVIOURS",
    "LoopConfig",
    "Episode",
    "Move",
    "Dwell",
    "Phase",
    "MoveQuery",
    "StepRecord",
    "Fetch",
    "Delivery",
    "PlanOutcome",
    "Check",
    "Failure",
    "HandRecord",
    "HandScore",
    "HandPlot",
    "EpisodeMetrics",
    "PairedRatio",
    "TOP_FRACTION",
    "run_episode",
    "warm_up",
    "Track",
    "Scenario",
    "TABLE1",
    "TABLE2",
    "SCENARIOS",
    "scenario",
    "ReproduceConfig",
    "arm_loop",
    "reproduce",
    "run_scenario",
    "train_predictor",
    "train_policy",
    "format_table",
    "policy_chooser",
    "summarize",
    "table_row",
    "paired_ratios",
    "PAIRED",
    "PAIRS",
    "Scene",
    "Table",
    "Contacts",
    "Distance",
    "FETCH_BASE",
    "SceneRenderer",
    "write_gif",
    "offscreen_backend",
    "check_offscreen",
    "OffscreenUnavailable",
]
