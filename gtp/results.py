"""The result types of the Python API, under the names :mod:`gtp` exports.

Each is the task's own result class (defined once, in :mod:`gtp.core.schemas`): the class the
REST route documents in OpenAPI (under its component name, e.g. ``SpectrumResponse``), the one
the CLI prints with ``to_dict()`` and the one the Python functions return. Fields are typed for
Python (``complex``, numpy arrays) and serialise to the JSON of SPEC section 6.
"""

from __future__ import annotations

from gtp.core.requirements import DesignReport as CheckResult
from gtp.core.schemas.delay import DelayResponse as DelayResult
from gtp.core.schemas.margins import MarginsResponse as MarginsResult
from gtp.core.schemas.probabilistic import ProbabilisticResponse as ProbabilisticResult
from gtp.core.schemas.simulation import AnalyzeResponse as AnalysisResult
from gtp.core.schemas.simulation import SimulateResponse as SimulationResult
from gtp.core.schemas.spectrum import SpectrumResponse as SpectrumResult
from gtp.core.schemas.synthesis import DesignResponse as DesignResult

__all__ = ["AnalysisResult", "CheckResult", "DelayResult", "DesignResult", "MarginsResult",
           "ProbabilisticResult", "SimulationResult", "SpectrumResult"]
