"""Result of `gtp delay` / `POST /v1/delay` / `gtp.delay` (SPEC section 10): ``gtp.DelayResult``.

Every part says what it is in its field descriptions (they are also the OpenAPI document): the
growth and the margin are always computed; ``curve``, ``worst_case`` and ``nominal`` are null
unless asked for (``--sweep``, ``delay.edges``, ``delay.nominal``); a part that could not be
computed keeps its keys with null values and a ``reason``.
"""

from __future__ import annotations

from typing import Literal

from pydantic import ConfigDict, Field

from gtp.core.results import Result, short
from gtp.core.schemas.common import FloatArray

DelayMode = Literal["a", "b", "other"]


class DelayMarginOut(Result):
    h_star: float | None = Field(
        description="delay margin h* (s): the first uniform delay at which a mode's growth or "
                    "a critical root's decay, times the horizon, reaches ln(1 + tolerance); "
                    "null when it could not be computed (see `reason`)")
    horizon: float = Field(description="mission horizon T (s), from uncertainty.horizon")
    tolerance: float = Field(description="radius tolerance tau, from uncertainty.tolerance")
    rate_limit: float = Field(description="ln(1 + tolerance) / horizon (1/s)")
    at_least: bool = Field(False, description="no crossing below h_star = 100 s: the margin is "
                                              "at least that")
    reason: str | None = Field(None, description="why h_star is null")


class DelayPointOut(Result):
    h: float = Field(description="uniform delay (s)")
    growth: float = Field(description="largest real part of every characteristic root (1/s)")
    mode: DelayMode = Field(description="the mode of that root: a, b (the critical ones, "
                                        "followed from h = 0) or other")


class EdgeDelayOut(Result):
    source: int = Field(alias="from", description="agent whose position is sent")
    target: int = Field(alias="to", description="agent that receives it")
    h: float = Field(description="delay h_ij of this edge at the witness (s)")

    model_config = ConfigDict(populate_by_name=True, serialize_by_alias=True)


class DelayWorstCaseOut(Result):
    delays: list[EdgeDelayOut] | None = Field(
        description="witness: the per-edge delays, inside the box, at which the growth is "
                    "reached (null when it could not be computed)")
    growth: float | None = Field(
        description="largest real part of a critical root over 0 <= h_ij <= bound_ij (1/s), "
                    "the root recomputed at the witness by continuation along t * delays")
    mode: DelayMode | None = Field(None, description="critical mode reaching it")
    status: str = Field(description="solver status (IPOPT up to 20 agents, L-BFGS-B above)")
    reason: str | None = Field(None, description="why growth is null")


class DelayNominalOut(Result):
    h: float = Field(description="the nominal delay h0 (s), from delay.nominal")
    theta_f: float | None = Field(description="delay-aware critical angle theta_f(h0) (rad)")
    g_f: float | None = Field(description="delay-aware critical gain g_f(h0)")
    omega: FloatArray | None = Field(
        description="[omega_a, omega_b] (rad/s): the critical roots i omega_k at h0")
    feasible: bool = Field(description="both critical roots on the axis and every other root "
                                       "left of it")
    reason: str | None = Field(description="why not feasible (or not computed)")


class DelayResponse(Result):
    """``gtp.DelayResult``: growth, slopes and delay margin h* under communication delay, with
    the curve, the per-edge worst case and the delay-aware gains when asked for (``gtp delay``,
    ``POST /v1/delay``).

    Attributes
    ----------
    pair : int
    model : str
        ``"neighbours"`` (own position at once, neighbours heard late) or ``"relative"``.
    bound : float
        The uniform delay h (s) of ``growth``.
    growth : float
        Largest real part of every characteristic root at ``bound`` (1/s); ``mode`` reaches it
        (``"a"``, ``"b"`` or ``"other"``).
    slope : numpy.ndarray, shape (2,)
        ``[dRe s_a/dh, dRe s_b/dh]`` at h = 0 (1/s per s).
    margin : DelayMarginOut
        ``h_star`` (s, also ``r.h_star``), ``horizon``, ``tolerance``, ``rate_limit``,
        ``at_least``, ``reason``.
    curve : list of DelayPointOut or None
        ``h``, ``growth``, ``mode`` at log-spaced delays (with ``sweep``).
    worst_case : DelayWorstCaseOut or None
        ``growth``, ``delays`` (the witness per edge), ``mode``, ``status``, ``reason`` (with
        ``delay.edges``).
    nominal : DelayNominalOut or None
        ``h``, ``theta_f``, ``g_f``, ``omega`` (array), ``feasible``, ``reason`` (with
        ``delay.nominal``).
    """

    docstring_for_python = True
    title = "DelayResult"

    pair: int = Field(description="index of the feasible pair")
    model: Literal["neighbours", "relative"] = Field(description="delay model")
    bound: float = Field(description="uniform delay h (s) of `growth` (delay.bound or --bound)")
    growth: float = Field(description="largest real part of every characteristic root at "
                                      "`bound` (1/s): > 0 means the pattern grows")
    mode: DelayMode = Field(description="mode reaching it")
    slope: FloatArray = Field(
        description="[dRe s_a/dh, dRe s_b/dh] at h = 0 (1/s per s): the first-order growth of "
                    "the two critical roots per second of delay")
    margin: DelayMarginOut = Field(description="the delay margin h* for the mission's horizon "
                                               "and tolerance")
    curve: list[DelayPointOut] | None = Field(
        None, description="growth at K log-spaced delays (with --sweep / `sweep`)")
    worst_case: DelayWorstCaseOut | None = Field(
        None, description="worst case over per-edge delays (with delay.edges)")
    nominal: DelayNominalOut | None = Field(
        None, description="delay-aware critical gains (with delay.nominal)")

    @property
    def h_star(self) -> float | None:
        """The delay margin h* (s): ``margin.h_star``."""
        return self.margin.h_star

    def __repr__(self) -> str:
        return (f"DelayResult(pair={self.pair}, model={self.model!r}, bound={self.bound:.5g}, "
                f"growth={self.growth:.5g}, mode={self.mode!r}, slope={short(self.slope)}, "
                f"h_star={short(self.margin.h_star)})")
