"""A design as the Python API holds it: the validated document, its network and its shared
intermediate results (spectrum, pairs), computed once; and every accepted form of a design
(a :class:`Design`, a document as a dict, a path, a numpy Laplacian) turned into one."""

from __future__ import annotations

import errno
import os
from collections.abc import Mapping, Sequence
from functools import cached_property
from html import escape
from typing import TYPE_CHECKING, Any, Literal, TypeAlias

import numpy as np
from numpy.typing import NDArray

from gtp.analysis.network import Network
from gtp.core.loading import load_design as _load_path
from gtp.core.loading import validate_design
from gtp.core.schemas.design import DesignDocument
from gtp.core.tasks.context import DesignContext
from gtp.errors import InvalidDesign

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
