"""iamp-jax: intention-aware motion planning in JAX."""

from . import kernels as kernels
from ._version import __version__ as __version__

__all__ = ["kernels", "__version__"]
