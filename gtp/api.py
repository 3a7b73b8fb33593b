"""The Python API (SPEC section 8): load a design, then spectrum, margins, simulate, analyze.

Every function runs the same task of the registry (:data:`gtp.core.tasks.TASKS`) as the
``gtp`` command and the ``POST /v1/<task>`` route, so a notebook gets the answers the CLI
prints: ``result.to_dict()`` is the command's JSON. A design is a :class:`Design` (from
:func:`load_design`), a design document as a dict, a path, or a numpy Laplacian (with ``axis`` and
``dimension``). A :class:`Design` keeps its spectrum and pairs once computed, so asking it for
margins after the spectrum does not recompute them.

To add a task's function (e.g. ``gtp.design``): a function like :func:`margins` whose body is
``return DesignResult(_run("design", design, axis, dimension, **its_options))``, its result
class in :mod:`gtp.results` (a :class:`gtp.results.Result` subclass naming the response model,
with annotations for the attributes worth typing and a ``figure`` for ``plot()``), and both
names in ``_EXPORTS`` and ``__all__`` of ``gtp/__init__.py``.
"""

from __future__ import annotations

import errno
import os
from collections.abc import Mapping, Sequence
from functools import cached_property
from html import escape
from typing import TYPE_CHECKING, Any, Literal, TypeAlias

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel

from gtp.analysis.network import Network
from gtp.core.loading import load_design as _load_path
from gtp.core.loading import validate_design
from gtp.core.schemas.design import DesignDocument
from gtp.core.tasks import TASKS, run_task
from gtp.core.tasks.context import DesignContext
from gtp.errors import InvalidDesign
from gtp.results import (
    AnalysisResult,
    CheckResult,
    DesignResult,
    MarginsResult,
    SimulationResult,
    SpectrumResult,
)

if TYPE_CHECKING:
    from control import StateSpace

AxisLike: TypeAlias = Sequence[float] | NDArray[np.float64]


class Design:
    """A validated design document (SPEC section 6) and its network.

    Attributes
    ----------
    document : DesignDocument
        The validated document (pydantic), defaults filled in.
    source : str or None
        The file it was read from, if any.
    """

    def __init__(self, document: DesignDocument, source: str | None = None) -> None:
        self.document = document
        self.source = source

    @cached_property
    def context(self) -> DesignContext:
        """The shared intermediate results (spectrum, pairs), computed once."""
        return DesignContext(self.document)

    @property
    def network(self) -> Network:
        return self.document.network

    @property
    def n(self) -> int:
        """Number of agents."""
        return self.network.n

    @property
    def dimension(self) -> int:
        return self.network.dimension

    @property
    def laplacian(self) -> NDArray[np.float64]:
        """L = D_in - A (a copy)."""
        return self.network.laplacian.copy()

    @property
    def axis(self) -> NDArray[np.float64]:
        """The unit rotation axis."""
        return self.network.axis.copy()

    @property
    def pair(self) -> int:
        """Index of the feasible pair the document selects."""
        return self.document.pair

    def updated(self, **sections: Any) -> Design:
        """A copy with some document sections changed, validated again.

        A mapping is merged into the section of that name (``simulation={"t_sim": 10.0}``
        keeps the section's other entries); ``graph`` and every other value replace it.
        """
        doc = self.to_dict()
        for name, value in sections.items():
            merge = isinstance(value, Mapping) and isinstance(doc.get(name), dict)
            doc[name] = {**doc[name], **value} if merge and name != "graph" else value
        return Design(validate_design(doc), self.source)

    def to_dict(self) -> dict[str, Any]:
        """The document as JSON (defaults filled in): what ``POST /v1/<task>`` accepts."""
        data: dict[str, Any] = self.document.model_dump(mode="json", by_alias=True,
                                                        exclude_none=True)
        return data

    @classmethod
    def from_laplacian(cls, laplacian: NDArray[np.float64] | Sequence[Sequence[float]], *,
                       axis: AxisLike | None = None, dimension: Literal[2, 3] = 3) -> Design:
        """A design made of a Laplacian alone (every other section at its default).

        Parameters
        ----------
        laplacian : array_like, shape (n, n)
            L = D_in - A: rows sum to 0, off-diagonal entries <= 0.
        axis : sequence of 3 floats, optional
            The rotation axis (default [0, 0, 1]; ignored in 2-D).
        dimension : {2, 3}
            The space the agents move in.

        Returns
        -------
        Design

        Raises
        ------
        gtp.InvalidDesign
            Naming ``laplacian`` (or the field) and the problem.

        Examples
        --------
        >>> import gtp
        >>> gtp.Design.from_laplacian([[1, -1, 0], [0, 1, -1], [-1, 0, 1]], axis=[1, 2, 3])
        Design(n=3, dimension=3, 3 edges, axis=[0.2673, 0.5345, 0.8018], pair=0)
        """
        try:
            lap = np.asarray(laplacian, dtype=np.float64)
        except (TypeError, ValueError):  # ragged rows, or not numbers
            raise InvalidDesign("laplacian", "must be a square matrix of numbers") from None
        if lap.ndim != 2:
            raise InvalidDesign("laplacian", f"must be a square matrix, got shape {lap.shape}")
        doc: dict[str, Any] = {"graph": {"laplacian": lap.tolist()}, "dimension": dimension}
        if axis is not None:
            doc["axis"] = [float(a) for a in axis]
        return cls(validate_design(doc))

    def system_matrix(self, delta_theta: float | AxisLike = 0.0, *,
                      pair: int | None = None) -> NDArray[np.float64]:
        """The closed loop's matrix ``A(theta_f + dtheta)`` (paper eq. 16, SPEC section 4).

        ``x' = A x`` with x the agents' stacked positions: agent i turns its neighbours'
        relative positions by ``theta_i = theta_f + dtheta_i`` and damps its own with
        ``g_i = Re(mu_a e^{i theta_i})``; block (i, j) is ``-g_i delta_ij I - L_ij R(theta_i)``.
        At ``dtheta = 0`` it has the four imaginary-axis eigenvalues of the pattern.

        Parameters
        ----------
        delta_theta : float or sequence of n floats
            The gain-angle errors (rad), one for every agent or one per agent.
        pair : int, optional
            The feasible pair whose (theta_f, mu_a) are used; default the document's ``pair``.

        Returns
        -------
        numpy.ndarray, shape (n * dimension, n * dimension)

        Raises
        ------
        gtp.InfeasibleRequest
            The design has no such feasible pair.
        gtp.InvalidDesign
            ``delta_theta`` is neither a number nor n numbers.

        Examples
        --------
        >>> import numpy as np, gtp
        >>> d = gtp.load_design("examples/paper.json")
        >>> a = d.system_matrix()
        >>> a.shape
        (15, 15)
        >>> lam = np.linalg.eigvals(a)
        >>> np.sort(np.abs(lam.imag[np.abs(lam.real) < 1e-9])).round(7).tolist()
        [0.1427785, 0.1427785, 1.151784, 1.151784]

        Every agent's angle 0.01 rad too large (the worst case's witness, nearly):

        >>> round(float(np.linalg.eigvals(d.system_matrix(0.01)).real.max()), 7)
        0.0129454
        """
        chosen = self.context.pair(pair)
        dtheta = np.asarray(delta_theta, dtype=np.float64)
        if dtheta.ndim == 0:
            dtheta = np.full(self.n, float(dtheta))
        if dtheta.shape != (self.n,) or not np.all(np.isfinite(dtheta)):
            raise InvalidDesign("delta_theta", f"must be one finite number or {self.n} "
                                               f"(one per agent), got shape {dtheta.shape}")
        return self.network.uncertain_system_matrix(chosen.mu_a, chosen.theta_f, dtheta)

    def state_space(self, delta_theta: float | AxisLike = 0.0, *,
                    pair: int | None = None) -> StateSpace:
        """:meth:`system_matrix` as a python-control ``StateSpace`` (``pip install
        'gtp[control]'``), for ``control.poles``, ``control.step_response``, ``control.lqr``, ...

        The inputs are a velocity added to each agent's coordinates (B = I), the outputs the
        positions (C = I, D = 0): ``x' = A(theta_f + dtheta) x + u``, ``y = x``.

        Parameters
        ----------
        delta_theta, pair
            As in :meth:`system_matrix`.

        Returns
        -------
        control.StateSpace
            With ``n * dimension`` states, inputs and outputs.

        Examples
        --------
        >>> import control, gtp
        >>> sys = gtp.load_design("examples/paper.json").state_space(0.01)
        >>> sys.nstates, sys.ninputs, sys.noutputs
        (15, 15, 15)
        >>> round(float(max(control.poles(sys).real)), 7)
        0.0129454
        """
        try:
            import control
        except ImportError:
            raise ImportError("state_space() needs python-control: "
                              "pip install 'gtp[control]'") from None
        a = self.system_matrix(delta_theta, pair=pair)
        eye = np.eye(a.shape[0])
        system: StateSpace = control.ss(a, eye, eye, np.zeros_like(a))
        return system

    def __repr__(self) -> str:
        edges = int(np.count_nonzero(self.network.laplacian - np.diag(np.diag(
            self.network.laplacian))))
        where = f", source={self.source!r}" if self.source else ""
        return (f"Design(n={self.n}, dimension={self.dimension}, {edges} edges, "
                f"axis={np.round(self.axis, 4).tolist()}, pair={self.pair}{where})")

    def _repr_html_(self) -> str:
        return f"<code>{escape(repr(self))}</code>"


DesignLike: TypeAlias = (Design | DesignDocument | Mapping[str, Any] | str | os.PathLike[str]
                         | NDArray[np.float64] | Sequence[Sequence[float]])


def load_design(source: str | os.PathLike[str] | Mapping[str, Any]) -> Design:
    """Read and validate a design document.

    Parameters
    ----------
    source : str, path-like or dict
        A JSON or YAML file (``"-"``: standard input), or the document itself.

    Returns
    -------
    Design
        The validated design.

    Raises
    ------
    FileNotFoundError
        ``source`` names a file that does not exist.
    gtp.InvalidDesign
        With the CLI's message, naming the field and the problem.

    Examples
    --------
    >>> import gtp
    >>> d = gtp.load_design({"graph": {"edges": [{"from": 0, "to": 1}, {"from": 1, "to": 2},
    ...                                          {"from": 2, "to": 0}], "n": 3}})
    >>> d
    Design(n=3, dimension=3, 3 edges, axis=[0.0, 0.0, 1.0], pair=0)
    >>> gtp.load_design({"graph": {"adjacency": [[0, 1, 0], [0, 0, 1], [1, 0, 0]]},
    ...                  "dimension": 4})
    Traceback (most recent call last):
    ...
    gtp.errors.InvalidDesign: dimension: Input should be 2 or 3
    """
    if isinstance(source, Mapping):
        return Design(validate_design(dict(source)))
    path = os.fspath(source)
    if path != "-" and not os.path.exists(path):
        raise FileNotFoundError(errno.ENOENT, "no such design file", path)
    return Design(_load_path(path), source=path)


def as_design(design: DesignLike, axis: AxisLike | None = None,
              dimension: Literal[2, 3] = 3) -> Design:
    """Any accepted form of a design as a :class:`Design`; ``axis`` and ``dimension`` describe
    a bare Laplacian (a document carries its own)."""
    if isinstance(design, Design | DesignDocument | Mapping | str | os.PathLike):
        if axis is not None or dimension != 3:
            raise TypeError("axis and dimension describe a bare Laplacian; "
                            "a design document carries its own")
        if isinstance(design, Design):
            return design
        if isinstance(design, DesignDocument):
            return Design(design)
        return load_design(design)
    return Design.from_laplacian(design, axis=axis, dimension=dimension)


def _run(task: str, design: DesignLike, axis: AxisLike | None,
         dimension: Literal[2, 3], **options: Any) -> BaseModel:
    """Run a registry task with its options validated as every front end validates them."""
    entry = TASKS[task]
    checked = entry.runner_options({o.name: o.validate(options[o.name], o.name)
                                    for o in entry.options if o.name in options})
    return run_task(task, as_design(design, axis, dimension).context, **checked)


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
    return SpectrumResult(_run("spectrum", design, axis, dimension))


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
    return MarginsResult(_run("margins", design, axis, dimension,
                              bound=_plain(bound), pair=pair,
                              sweep=None if sweep is None else [float(x) for x in sweep]))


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
    return SimulationResult(_run("simulate", design, axis, dimension, series=series))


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
    return AnalysisResult(_run("analyze", design, axis, dimension, series=series, plots=plots,
                               html=html))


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
        ``settling``, ``ratio`` = (p, q), ``weights`` = {"min", "max"}, ``fixed``, ``starts``,
        ``seed``), checked as the document is.

    Returns
    -------
    DesignResult
        ``design`` (the new :class:`Design`), ``before`` and ``after`` (``pair``, ``omega``,
        ``ratio``, ``settling``, ``margin``, ``weights``), ``improvement``, ``status``,
        ``constraints``; ``to_dict()`` is ``gtp design``'s JSON.

    Examples
    --------
    >>> import gtp
    >>> a = [[0, 1, 0.5, 0, 0], [0, 0, 1.5, 0, 0], [0, 0, 0, 1.5, 0], [1, 1, 0, 0, 0],
    ...      [0, 0, 0, 2, 0]]
    >>> r = gtp.design({"graph": {"adjacency": a}, "axis": [1, 2, 3]}, seed=0)
    >>> r.status, r.improvement > 3, all(c.holds for c in r.constraints)
    ('optimal', True, True)
    >>> slow = [min(abs(p.omega)) for p in (r.before, r.after)]
    >>> round(float(slow[1] / slow[0]), 6)  # the time scale is kept
    1.0
    """
    if synthesis:
        design = as_design(design, axis, dimension).updated(synthesis=synthesis)
        axis, dimension = None, 3
    return DesignResult(_run("design", design, axis, dimension))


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
    from gtp.core.requirements import check_design

    d = as_design(design, axis, dimension)
    return CheckResult(check_design(d.document, d.source or "<design>"))


def _plain(bound: float | Sequence[float] | None) -> float | list[float] | None:
    """A bound as the document spells it (numpy arrays and tuples become lists)."""
    if bound is None or isinstance(bound, int | float):
        return bound
    return [float(b) for b in bound]
