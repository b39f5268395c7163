"""Trajectory Saliency Detector (TSD): training-free detection of precise and agile segments.

>>> import tsd
>>> sal = tsd.detect(positions, hz=20.0)          # doctest: +SKIP
>>> sal.precise[0], sal.agile[0]                  # doctest: +SKIP
"""

from .config import TSDConfig
from .convergence import ConvergenceCurves, agile_consensus_change, consensus_curves, convergence, entropy_change
from .detect import Saliency, detect

__all__ = ["detect", "TSDConfig", "Saliency", "convergence", "ConvergenceCurves", "consensus_curves",
           "agile_consensus_change", "entropy_change"]
