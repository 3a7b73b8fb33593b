"""The Python API (SPEC section 8): load a design, then spectrum, margins, simulate, analyze.

Every function runs the same task of the registry (:data:`gtp.core.tasks.TASKS`) as the
``gtp`` command and the ``POST /v1/<task>`` route and returns the task's result itself (the
class the route documents in OpenAPI), so a notebook gets the answers the CLI prints:
``result.to_dict()`` is the command's JSON. A design is a :class:`Design` (from
:func:`load_design`), a design document as a dict, a path, or a numpy Laplacian (with ``axis`` and
``dimension``). A :class:`Design` keeps its spectrum and pairs once computed, so asking it for
margins after the spectrum does not recompute them.

To add a task's function (e.g. ``gtp.design``): a function like :func:`margins` whose body is
``return _run(DesignResult, "design", design, axis, dimension, **its_options)``, and its name
(and its result's) in ``_EXPORTS`` and ``__all__`` of ``gtp/__init__.py``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal, TypeVar

from gtp.core.design import AxisLike, Design, DesignLike, as_design, load_design
from gtp.core.requirements import check_design
from gtp.core.results import Result
from gtp.core.tasks import TASKS, run_task
from gtp.figures import plot as _plot
from gtp.results import (
    AnalysisResult,
    CheckResult,
    DelayResult,
    DesignResult,
    MarginsResult,
    ProbabilisticResult,
    SimulationResult,
    SpectrumResult,
)

__all__ = ["Design", "analyze", "check", "delay", "design", "load_design", "margins",
           "probabilistic", "simulate", "spectrum"]

_plot.register()  # plot() of every result: drawn by gtp.figures, a layer above the core

R = TypeVar("R", bound=Result)


def _options(task: str, **options: Any) -> dict[str, Any]:
    """A task's options validated as every front end validates them (None: not given)."""
    entry = TASKS[task]
    return entry.runner_options({o.name: o.validate(options[o.name], o.name)
                                 for o in entry.options if o.name in options})


def _run(result: type[R], task: str, design: DesignLike, axis: AxisLike | None,
         dimension: Literal[2, 3], **options: Any) -> R:
    """Run a registry task on any form of a design; its result, of the task's result class."""
    out = run_task(task, as_design(design, axis, dimension).context, **_options(task, **options))
    assert isinstance(out, result), f"task {task!r} returned {type(out).__name__}"
    return out


def spectrum(design: DesignLike, *, axis: AxisLike | None = None,
             dimension: Literal[2, 3] = 3) -> SpectrumResult:
    """Eigenvalues of -L, the feasible pairs with their critical gains, the rejected edges.

    Parameters
    ----------
    design : Design, dict, path or array
        A design (see :func:`load_design`) or a Laplacian L (n x n).
    axis : sequence of 3 floats, optional
        Rotation axis for a Laplacian (default [0, 0, 1]).
    dimension : {2, 3}
        Dimension for a Laplacian.

    Returns
    -------
    SpectrumResult
        ``eigenvalues`` (complex array), ``pairs`` (``mu_a``, ``mu_b``, ``theta_f``, ``g_f``,
        ``omega``, ``pattern``, ...), ``rejected``; ``to_dict()`` is ``gtp spectrum``'s JSON.

    Examples
    --------
    The paper's design (section 4):

    >>> import numpy as np, gtp
    >>> L = np.array([[1.5, -1, -0.5, 0, 0], [0, 1.5, -1.5, 0, 0], [0, 0, 1.5, -1.5, 0],
    ...               [-1, -1, 0, 2, 0], [0, 0, 0, -2, 2]])
    >>> s = gtp.spectrum(L, axis=[1, 2, 3])
    >>> s
    SpectrumResult(n=5, dimension=3, 2 feasible pair(s), 2 rejected edge(s))
    >>> p = s.pairs[0]
    >>> round(p.theta_f, 7), round(p.g_f, 7)
    (3.0772951, 2.2175282)
    >>> p.omega.round(7).tolist()
    [1.151784, -0.1427785]
    >>> s.to_dict()["pairs"][0]["mirror_of"]
    1
    """
    return _run(SpectrumResult, "spectrum", design, axis, dimension)


def margins(design: DesignLike, *, bound: float | Sequence[float] | None = None,
            pair: int | None = None, sweep: Sequence[float] | None = None,
            horizon: float | None = None, tolerance: float | None = None,
            axis: AxisLike | None = None,
            dimension: Literal[2, 3] = 3) -> MarginsResult:
    """Worst-case drift, certified bound, robustness margin and sensitivities (SPEC section 4).

    Parameters
    ----------
    design : Design, dict, path or array
        A design (see :func:`load_design`) or a Laplacian L (n x n).
    bound : float or sequence of floats, optional
        ``|dtheta_i| <= bound`` (rad), one value or one per agent; default
        ``uncertainty.bound`` of the document (0.01).
    pair : int, optional
        Index of the feasible pair; default the document's ``pair``.
    sweep : (eps_min, eps_max) or (eps_min, eps_max, k), optional
        Also alpha, beta and alpha_upper at k (default 9) log-spaced bounds: ``m.sweep``.
    horizon : float, optional
        The mission's duration T (s) the margin eps* is computed for; default
        ``uncertainty.horizon`` of the document (100 s).
    tolerance : float, optional
        How much the pattern's radius may change, tau: by a factor within [1/(1+tau), 1+tau];
        default ``uncertainty.tolerance`` (0.1).
    axis, dimension
        For a Laplacian, as in :func:`spectrum`.

    Returns
    -------
    MarginsResult
        ``worst_case`` (``alpha``, ``beta``, ``delta_theta``, ...), ``certified``
        (``alpha_upper``, ``gap``), ``margin`` (``bound``: eps*), ``sensitivity`` (n x 2 array);
        ``to_dict()`` is ``gtp margins``'s JSON.

    Examples
    --------
    >>> import numpy as np, gtp
    >>> L = np.array([[1.5, -1, -0.5, 0, 0], [0, 1.5, -1.5, 0, 0], [0, 0, 1.5, -1.5, 0],
    ...               [-1, -1, 0, 2, 0], [0, 0, 0, -2, 2]])
    >>> m = gtp.margins(L, axis=[1, 2, 3], bound=0.01)
    >>> round(m.worst_case.alpha, 6)
    0.012945
    >>> m.certified.alpha_upper >= m.worst_case.alpha
    True
    >>> m.sensitivity.shape
    (5, 2)
    >>> longer = gtp.margins(L, axis=[1, 2, 3], horizon=200.0, tolerance=0.1)
    >>> longer.margin.horizon, longer.margin.bound < m.margin.bound
    (200.0, True)
    """
    given = {k: v for k, v in (("horizon", horizon), ("tolerance", tolerance)) if v is not None}
    if given:
        design = as_design(design, axis, dimension).updated(uncertainty=given)
        axis, dimension = None, 3
    return _run(MarginsResult, "margins", design, axis, dimension, bound=_plain(bound), pair=pair,
                sweep=None if sweep is None else [float(x) for x in sweep])


def delay(design: DesignLike, *, bound: float | None = None, pair: int | None = None,
          sweep: Sequence[float] | None = None, model: str | None = None,
          nominal: float | None = None, horizon: float | None = None,
          tolerance: float | None = None, axis: AxisLike | None = None,
          dimension: Literal[2, 3] = 3) -> DelayResult:
    """Communication delay (SPEC section 10): growth, slopes, delay margin h*, curve, per-edge
    worst case and delay-aware gains.

    Parameters
    ----------
    design : Design, dict, path or array
        A design (see :func:`load_design`) or a Laplacian L (n x n).
    bound : float, optional
        Uniform delay h (s) at which the growth is reported; default ``delay.bound`` (1 ms).
    pair : int, optional
        Index of the feasible pair; default the document's ``pair``.
    sweep : (h_min, h_max) or (h_min, h_max, k), optional
        Also the growth at k (default 9) log-spaced delays: ``r.curve``.
    model : {"neighbours", "relative"}, optional
        The delay model; default ``delay.model`` (neighbours: own position at once, each
        neighbour heard late; relative: the whole relative measurement late).
    nominal : float, optional
        A known delay h0 (s): ``r.nominal`` holds the delay-aware critical gains for it.
    horizon, tolerance : float, optional
        The mission's T (s) and tau the margin h* is computed for; default the document's
        ``uncertainty.horizon`` and ``uncertainty.tolerance`` (100 s, 0.1).
    axis, dimension
        For a Laplacian, as in :func:`spectrum`.

    Returns
    -------
    DelayResult
        ``growth`` and ``mode`` at ``bound``, ``slope`` ([dRe s_a/dh, dRe s_b/dh]),
        ``margin.h_star`` (also ``r.h_star``), ``curve``, ``worst_case`` (with ``delay.edges``
        in the document), ``nominal``; ``plot()`` draws the growth against h with h* marked;
        ``to_dict()`` is ``gtp delay``'s JSON.

    Examples
    --------
    >>> import numpy as np, gtp
    >>> L = np.array([[1.5, -1, -0.5, 0, 0], [0, 1.5, -1.5, 0, 0], [0, 0, 1.5, -1.5, 0],
    ...               [-1, -1, 0, 2, 0], [0, 0, 0, -2, 2]])
    >>> r = gtp.delay(L, axis=[1, 2, 3], model="relative")
    >>> round(float(r.slope[0]), 4), round(r.h_star * 1e3, 4)
    (1.3266, 0.7213)
    >>> g = gtp.delay(L, axis=[1, 2, 3], model="relative", nominal=0.05).nominal
    >>> g.feasible, round(g.theta_f, 5)
    (True, 3.13054)
    """
    uncertainty = {k: v for k, v in (("horizon", horizon), ("tolerance", tolerance))
                   if v is not None}
    section = {k: v for k, v in (("model", model), ("nominal", nominal)) if v is not None}
    changes = {name: part for name, part in (("uncertainty", uncertainty), ("delay", section))
               if part}
    if changes:
        design = as_design(design, axis, dimension).updated(**changes)
        axis, dimension = None, 3
    return _run(DelayResult, "delay", design, axis, dimension, bound=bound, pair=pair,
                sweep=None if sweep is None else [float(x) for x in sweep])


def simulate(design: DesignLike, *, series: int | None = None,
             axis: AxisLike | None = None, dimension: Literal[2, 3] = 3,
             **simulation: Any) -> SimulationResult:
    """Simulate DOB, ISC, MRAC and fixed gains against the reference (SPEC section 5).

    Parameters
    ----------
    design : Design, dict, path or array
        A design (see :func:`load_design`; its ``simulation`` section sets the run) or a
        Laplacian L (n x n), simulated with the paper's defaults.
    series : int, optional
        Also return every agent's position at ``series + 1`` equally spaced times.
    axis, dimension
        For a Laplacian, as in :func:`spectrum`.
    **simulation
        Entries of the document's ``simulation`` section to change for this run (``t_sim``,
        ``dt``, ``controllers``, ``k_p``, ...: SPEC section 5), checked as the document is.

    Returns
    -------
    SimulationResult
        ``controllers`` (name -> metrics: ``kept``, ``relative_effort``, ``max_error``, ...),
        ``series`` (name -> array of shape (series + 1, n, dimension), and ``"t"``), ``info``;
        ``to_dict()`` is ``gtp simulate``'s JSON.

    Examples
    --------
    >>> import gtp
    >>> doc = {"graph": {"laplacian": [[1.5, -1, -0.5, 0, 0], [0, 1.5, -1.5, 0, 0],
    ...                                [0, 0, 1.5, -1.5, 0], [-1, -1, 0, 2, 0],
    ...                                [0, 0, 0, -2, 2]]},
    ...        "axis": [1, 2, 3], "simulation": {"t_sim": 1.0, "controllers": ["dob", "fixed"]}}
    >>> sim = gtp.simulate(doc, series=10)
    >>> sorted(sim.controllers)
    ['dob', 'fixed']
    >>> sim.controllers["dob"].kept
    True
    >>> sim.series["dob"].shape
    (11, 5, 3)
    >>> gtp.simulate(doc, t_sim=0.5, controllers=["isc"]).info.t_sim
    0.5
    """
    if simulation:
        design = as_design(design, axis, dimension).updated(simulation=simulation)
        axis, dimension = None, 3
    return _run(SimulationResult, "simulate", design, axis, dimension, series=series)


def analyze(design: DesignLike, *, series: int | None = None, plots: str | None = None,
            html: str | None = None, axis: AxisLike | None = None,
            dimension: Literal[2, 3] = 3) -> AnalysisResult:
    """Spectrum, margins and the simulated comparison in one result (``gtp analyze``).

    Parameters
    ----------
    design : Design, dict, path or array
        A design (see :func:`load_design`) or a Laplacian L (n x n).
    series : int, optional
        As in :func:`simulate`.
    plots : str, optional
        Also write the paper's figures as PNG files into this directory (needs matplotlib).
    html : str, optional
        Also write the interactive, self-contained HTML report to this path (needs plotly:
        ``pip install 'gtp[report]'``).
    axis, dimension
        For a Laplacian, as in :func:`spectrum`.

    Returns
    -------
    AnalysisResult
        ``spectrum``, ``margins`` and ``simulate`` (the results of those functions) and
        ``plots``; ``to_dict()`` is ``gtp analyze``'s JSON.

    Examples
    --------
    The paper's graph by its adjacency (agent i listens to agent j with weight a[i][j]):

    >>> import gtp
    >>> a = [[0, 1, 0.5, 0, 0], [0, 0, 1.5, 0, 0], [0, 0, 0, 1.5, 0], [1, 1, 0, 0, 0],
    ...      [0, 0, 0, 2, 0]]
    >>> a = gtp.analyze({"graph": {"adjacency": a}, "axis": [1, 2, 3],
    ...                  "simulation": {"t_sim": 1.0, "controllers": ["dob"]}})
    >>> len(a.spectrum.pairs), a.margins.pair, list(a.simulate.controllers)
    (2, 0, ['dob'])
    """
    if plots is None and html is None:
        return _run(AnalysisResult, "analyze", design, axis, dimension, series=series)
    from gtp.figures.analysis import analyze_with_files  # the figure modules: only when asked

    return analyze_with_files(as_design(design, axis, dimension).context,
                              **_options("analyze", series=series),
                              plots=plots, html=html)


def design(design: DesignLike, *, axis: AxisLike | None = None, dimension: Literal[2, 3] = 3,
           **synthesis: Any) -> DesignResult:
    """Edge weights that make the pattern most robust at the same time scale (``gtp design``:
    SPEC section 7).

    Parameters
    ----------
    design : Design, dict, path or array
        A design (see :func:`load_design`): its graph lists the allowed edges, its ``synthesis``
        section the goals; or a Laplacian L (n x n), whose nonzero entries are the edges.
    axis, dimension
        For a Laplacian, as in :func:`spectrum`.
    **synthesis
        Entries of the ``synthesis`` section to change for this run (``omega_slow``,
        ``settling``, ``ratio`` = (p, q), ``keep_sense``, ``omega_fast`` = {"min", "max"},
        ``weights`` = {"min", "max"}, ``fixed``, ``starts``, ``seed``), checked as the
        document is. By default the pattern keeps its character: the sense of the frequency
        ratio, and ``|omega_fast|`` within [0.5, 2] x the input's.

    Returns
    -------
    DesignResult
        ``design`` (the new document), ``after_design`` (it as a :class:`Design`, ready for
        :func:`margins`), ``before_design``, ``before`` and ``after`` (``pair``, ``omega``,
        ``ratio``, ``settling``, ``margin``, ``weights``), ``improvement``, ``status``,
        ``constraints``, ``changes`` (what the new weights change in the pattern, each with a
        ``summary``); ``to_dict()`` is ``gtp design``'s JSON.

    Examples
    --------
    >>> import gtp
    >>> a = [[0, 1, 0.5, 0, 0], [0, 0, 1.5, 0, 0], [0, 0, 0, 1.5, 0], [1, 1, 0, 0, 0],
    ...      [0, 0, 0, 2, 0]]
    >>> r = gtp.design({"graph": {"adjacency": a}, "axis": [1, 2, 3]}, seed=0)
    >>> r.status, r.improvement > 1.5, all(c.holds for c in r.constraints)
    ('optimal', True, True)
    >>> r.changes[0].summary  # the pattern keeps its character: the rotations' senses
    'frequency ratio -8.067 -> -4.033: same sense (the two rotations turn opposite ways)'

    >>> slow = [min(abs(p.omega)) for p in (r.before, r.after)]
    >>> round(float(slow[1] / slow[0]), 6)  # the time scale is kept
    1.0
    """
    if synthesis:
        design = as_design(design, axis, dimension).updated(synthesis=synthesis)
        axis, dimension = None, 3
    return _run(DesignResult, "design", design, axis, dimension)


def probabilistic(design: DesignLike, *, samples: int | None = None,
                  confidence: float | None = None, risk: float | None = None,
                  axis: AxisLike | None = None,
                  dimension: Literal[2, 3] = 3) -> ProbabilisticResult:
    """How likely the pattern is lost under random gain errors (SPEC section 11).

    Parameters
    ----------
    design : Design, dict, path or array
        A design (see :func:`load_design`) or a Laplacian L (n x n). The errors' spread is
        ``uncertainty.bound``, their law ``uncertainty.distribution`` (uniform or normal).
    samples : int, optional
        Number of seeded samples N; default ``probabilistic.samples`` of the document, or the
        Chernoff count for ``probabilistic.accuracy`` (0.02: 6623 samples).
    confidence : float, optional
        Confidence of the Clopper-Pearson intervals; default ``probabilistic.confidence`` (0.99).
    risk : float, optional
        eps_q is the largest eps whose upper bound is <= risk; default ``probabilistic.risk``
        (0.01).
    axis, dimension
        For a Laplacian, as in :func:`spectrum`.

    Returns
    -------
    ProbabilisticResult
        ``loss_probability`` (``estimate``, ``lower``, ``upper``) at the bound, ``curve`` (the
        degradation curve), ``eps_q`` beside the worst-case ``eps_star``; ``to_dict()`` is
        ``gtp probabilistic``'s JSON and ``plot()`` draws the curve.

    Examples
    --------
    >>> import gtp
    >>> p = gtp.probabilistic("examples/paper.json", samples=1000)  # doctest: +SKIP
    >>> p.eps_q >= p.eps_star  # doctest: +SKIP
    True
    """
    return _run(ProbabilisticResult, "probabilistic", design, axis, dimension, samples=samples,
                confidence=confidence, risk=risk)


def check(design: DesignLike, *, axis: AxisLike | None = None,
          dimension: Literal[2, 3] = 3) -> CheckResult:
    """Evaluate the design's ``requirements`` (``gtp check``: SPEC section 6).

    Parameters
    ----------
    design : Design, dict, path or array
        A design with a ``requirements`` section (see :func:`load_design`).
    axis, dimension
        For a Laplacian, as in :func:`spectrum` (it has no requirements: nothing to check).

    Returns
    -------
    CheckResult
        ``passed``, and ``checks``: per requirement what was measured against what is required
        (``detail`` is the line ``gtp check`` prints); ``to_dict()`` is the design's entry of
        ``gtp check``'s JSON.

    Examples
    --------
    >>> import gtp
    >>> a = [[0, 1, 0.5, 0, 0], [0, 0, 1.5, 0, 0], [0, 0, 0, 1.5, 0], [1, 1, 0, 0, 0],
    ...      [0, 0, 0, 2, 0]]
    >>> r = gtp.check({"graph": {"adjacency": a}, "requirements": {"min_feasible_pairs": 3}})
    >>> r
    CheckResult(passed=False, 0 of 1 requirement(s) hold)
    >>> r.checks[0].detail
    'min_feasible_pairs FAILS: measured 2 feasible pair(s), required >= 3'
    """
    d = as_design(design, axis, dimension)
    return check_design(d.document, d.source or "<design>")


def _plain(bound: float | Sequence[float] | None) -> float | list[float] | None:
    """A bound as the document spells it (numpy arrays and tuples become lists)."""
    if bound is None or isinstance(bound, int | float):
        return bound
    return [float(b) for b in bound]
