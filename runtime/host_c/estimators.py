"""Former home of the generated C estimators' ctypes binding: the names now live in
``sbtwr.host_c.library`` (one binding for every generated C unit) and are re-exported here;
``CEstimatorLibrary`` is that ``CLibrary``."""

from __future__ import annotations

from .library import CEstimator, CLibrary, EstState, library, sources

#: The estimators are bound from the one library (``CLibrary.estimator``).
CEstimatorLibrary = CLibrary

__all__ = ["CEstimator", "CEstimatorLibrary", "EstState", "library", "sources"]
