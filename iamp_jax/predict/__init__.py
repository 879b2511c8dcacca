"""Human intention and motion prediction (paper IV).

Done so far: temporal coherence (eq. 1) and the import vector machine (eq. 3). SPGP (eq. 2)
and the eq. 4 mixture predictor follow.
"""

from ._coherence import NextAction as NextAction
from ._coherence import TemporalCoherence as TemporalCoherence
from ._ivm import IVM as IVM
from ._ivm import IVMParams as IVMParams
from ._ivm import ivm_predict_proba as ivm_predict_proba

__all__ = ["TemporalCoherence", "NextAction", "IVM", "IVMParams", "ivm_predict_proba"]
