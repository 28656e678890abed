"""State estimation shared by the model-based controllers (``estimator.py`` says what it does and assumes).

``StateEstimator`` (one absorber), ``EstimatorParams`` (the nominal sensors and valve it is tuned for).
"""

from .estimator import EST_NAMES, StateEstimator
from .params import EstimatorParams

__all__ = ["EST_NAMES", "EstimatorParams", "StateEstimator"]
