"""Human intention and motion prediction (paper IV).

Temporal coherence (eq. 1), the import vector machine (eq. 3) or a calibrated k-NN DTW
in its place, the SPGP (eq. 2) and their eq. 4 mixture, ``IntentionPredictor``.
"""

from ._baselines import constant_velocity as constant_velocity
from ._baselines import damped_velocity as damped_velocity
from ._baselines import hold_still as hold_still
from ._baselines import line_fit as line_fit
from ._baselines import one_nn_dtw as one_nn_dtw
from ._coherence import NextAction as NextAction
from ._coherence import TemporalCoherence as TemporalCoherence
from ._evaluate import evaluate as evaluate
from ._evaluate import format_evaluation as format_evaluation
from ._ivm import IVM as IVM
from ._ivm import IVMParams as IVMParams
from ._ivm import ivm_import_norms as ivm_import_norms
from ._ivm import ivm_predict_proba as ivm_predict_proba
from ._ivm import now_vectors as now_vectors
from ._knn import DTWKNN as DTWKNN
from ._knn import DTWKNNParams as DTWKNNParams
from ._knn import knn_predict_proba as knn_predict_proba
from ._prediction import HumanPrediction as HumanPrediction
from ._predictor import IntentionPredictor as IntentionPredictor
from ._predictor import PredictorConfig as PredictorConfig
from ._spgp import SPGP as SPGP
from ._spgp import SPGPParams as SPGPParams
from ._spgp import spgp_predict as spgp_predict
from ._spgp import spgp_pseudo_sq as spgp_pseudo_sq

__all__ = [
    "TemporalCoherence",
    "NextAction",
    "IVM",
    "IVMParams",
    "ivm_predict_proba",
    "ivm_import_norms",
    "now_vectors",
    "DTWKNN",
    "DTWKNNParams",
    "knn_predict_proba",
    "SPGP",
    "SPGPParams",
    "spgp_predict",
    "spgp_pseudo_sq",
    "IntentionPredictor",
    "PredictorConfig",
    "HumanPrediction",
    "evaluate",
    "format_evaluation",
    "one_nn_dtw",
    "constant_velocity",
    "hold_still",
    "damped_velocity",
    "line_fit",
]
