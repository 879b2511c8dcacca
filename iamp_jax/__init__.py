"""iamp-jax: intention-aware motion planning in JAX."""

from . import human as human
from . import kernels as kernels
from . import metrics as metrics
from . import predict as predict
from . import robot as robot
from . import task as task
from ._version import __version__ as __version__

__all__ = ["kernels", "human", "task", "predict", "robot", "metrics", "__version__"]
