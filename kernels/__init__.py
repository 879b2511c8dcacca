"""Low-level pure-JAX kernels: alignment (DTW, GAK), FITC sparse GPs, Gaussian-sphere bounds
(eq. 11's volume bound, the eigen-aligned box, staircase and anchored grid bounds, and
the minima).

This package is a leaf: it imports only ``jax`` and ``numpy``. It is installed as
``iamp_jax.kernels`` (the source folder is ``kernels/``).
"""

from ._box import BoxFactors as BoxFactors
from ._box import body_collision_bound as body_collision_bound
from ._box import box_factors as box_factors
from ._box import log_box_bound_pairs as log_box_bound_pairs
from ._box import log_box_screen_pairs as log_box_screen_pairs
from ._box import sphere_box_bound as sphere_box_bound
from ._box import sphere_min_bound as sphere_min_bound
from ._box import sphere_staircase_bound as sphere_staircase_bound
from ._collision import METHODS as METHODS
from ._collision import CovFactors as CovFactors
from ._collision import collision_bound_matrix as collision_bound_matrix
from ._collision import cov_factors as cov_factors
from ._collision import isotropic_shortcut_bound as isotropic_shortcut_bound
from ._collision import log_bound_pairs as log_bound_pairs
from ._collision import max_collision_bound as max_collision_bound
from ._collision import mixture_collision_bound as mixture_collision_bound
from ._collision import sphere_collision_bound as sphere_collision_bound
from ._collision import sphere_x_max as sphere_x_max
from ._dtw import dtw as dtw
from ._dtw import dtw_matrix as dtw_matrix
from ._fitc import fitc_log_marginal_likelihood as fitc_log_marginal_likelihood
from ._fitc import fitc_predict as fitc_predict
from ._gak import gak as gak
from ._gak import gak_matrix as gak_matrix
from ._gak import gak_sigma as gak_sigma
from ._gak import log_gak_matrix as log_gak_matrix
from ._gak import log_gak_self as log_gak_self
from ._grid import GRID_CELLS as GRID_CELLS
from ._grid import log_grid_bound_pairs as log_grid_bound_pairs
from ._grid import sphere_grid_bound as sphere_grid_bound
from ._grid import sphere_grid_lower_bound as sphere_grid_lower_bound

__all__ = [
    "dtw",
    "dtw_matrix",
    "gak",
    "gak_matrix",
    "log_gak_matrix",
    "log_gak_self",
    "gak_sigma",
    "fitc_predict",
    "fitc_log_marginal_likelihood",
    "sphere_x_max",
    "sphere_collision_bound",
    "mixture_collision_bound",
    "collision_bound_matrix",
    "max_collision_bound",
    "isotropic_shortcut_bound",
    "log_bound_pairs",
    "cov_factors",
    "CovFactors",
    "sphere_box_bound",
    "sphere_staircase_bound",
    "sphere_min_bound",
    "sphere_grid_bound",
    "sphere_grid_lower_bound",
    "log_grid_bound_pairs",
    "GRID_CELLS",
    "body_collision_bound",
    "log_box_bound_pairs",
    "log_box_screen_pairs",
    "box_factors",
    "BoxFactors",
    "METHODS",
]
