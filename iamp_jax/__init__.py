"""iamp-jax: intention-aware motion planning in JAX."""

import jax as _jax

from . import human as human
from . import kernels as kernels
from . import metrics as metrics
from . import planner as planner
from . import predict as predict
from . import robot as robot
from . import ros as ros
from . import sim as sim
from . import sweep as sweep
from . import task as task
from ._cache import enable_compilation_cache as enable_compilation_cache
from ._version import __version__ as __version__
from ._xla import PLANNING_XLA_FLAGS as PLANNING_XLA_FLAGS
from ._xla import tune_xla_for_planning as tune_xla_for_planning

plan = _jax.jit(planner.plan, static_argnames="config")
"""``planner.plan`` jitted with the config static: ``iamp.plan(problem, config=cfg)``."""

__all__ = [
    "kernels",
    "human",
    "task",
    "predict",
    "robot",
    "ros",
    "planner",
    "sim",
    "sweep",
    "plan",
    "metrics",
    "tune_xla_for_planning",
    "PLANNING_XLA_FLAGS",
    "enable_compilation_cache",
    "__version__",
]
