"""Human intention and motion prediction (paper IV).

Done so far: temporal coherence (eq. 1). The IVM (eq. 3), SPGP (eq. 2) and the eq. 4
mixture predictor follow.
"""

from ._coherence import NextAction as NextAction
from ._coherence import TemporalCoherence as TemporalCoherence

__all__ = ["TemporalCoherence", "NextAction"]
