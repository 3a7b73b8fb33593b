"""Result of `gtp probabilistic` / `POST /v1/probabilistic` / `gtp.probabilistic` (SPEC section
11): ``gtp.ProbabilisticResult``."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from gtp.core.results import Result, short


class LossProbabilityOut(Result):
    estimate: float = Field(description="fraction of the samples that lose the pattern")
    lower: float = Field(description="Clopper-Pearson lower bound at the confidence")
    upper: float = Field(description="Clopper-Pearson upper bound at the confidence")


class CurvePointOut(Result):
    eps: float = Field(description="uniform spread eps of every agent's error (rad)")
    estimate: float = Field(description="loss probability estimated at eps")
    lower: float = Field(description="Clopper-Pearson lower bound")
    upper: float = Field(description="Clopper-Pearson upper bound")


class ProbabilisticResponse(Result):
    # gtp.ProbabilisticResult: the loss probability under random gain errors at the bound, the
    # degradation curve and the probabilistic margin eps_q beside the worst-case eps*.
    title = "ProbabilisticResult"

    pair: int = Field(description="index of the feasible pair analysed")
    bound: float | list[float] = Field(
        description="uncertainty.bound as given (rad): the spread the loss probability is at")
    distribution: Literal["uniform", "normal"] = Field(
        description="errors uniform on [-eps, eps] or normal with standard deviation eps")
    samples: int = Field(description="number of seeded samples N")
    confidence: float = Field(description="confidence c of every interval")
    seed: int = Field(description="seed of the samples (same seed, same answer)")
    loss_probability: LossProbabilityOut = Field(
        description="probability that some mode grows, or a critical mode decays, faster than "
                    "ln(1 + tau) / T at the bound")
    risk: float = Field(description="risk q that eps_q is defined by")
    eps_q: float | None = Field(
        description="probabilistic margin: the largest eps whose upper confidence bound is <= "
                    "risk (rad); null when no eps evaluated qualifies (too few samples for the "
                    "risk, or lost below eps*/2)")
    eps_star: float = Field(description="worst-case attained margin eps* (rad), as `margins`")
    curve: list[CurvePointOut] = Field(
        description="degradation curve: the loss probability against eps (log grid around "
                    "eps*, the same unit samples scaled by eps)")

    def __repr__(self) -> str:
        loss = self.loss_probability
        return (f"ProbabilisticResult(pair={self.pair}, bound={short(self.bound)}, "
                f"samples={self.samples}, loss_probability={loss.estimate:.5g} "
                f"[{loss.lower:.5g}, {loss.upper:.5g}], eps_q={short(self.eps_q)}, "
                f"eps_star={self.eps_star:.5g})")
