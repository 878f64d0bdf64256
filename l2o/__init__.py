"""l2o: learned sampling-based model predictive control.

Interfaces live in :mod:`l2o.samplers`, :mod:`l2o.dynamics`, :mod:`l2o.costs`,
:mod:`l2o.updates`, :mod:`l2o.tasks` and :mod:`l2o.trainers`; components are found through
the entry-point registry (:mod:`l2o.registry`); :mod:`l2o.api` builds them from configs.
"""

from __future__ import annotations

__version__ = "0.1.0"

__all__ = ["__version__"]
