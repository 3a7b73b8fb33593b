"""One design's shared intermediate results, computed once per request or job item."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

from gtp.analysis.network import Network
from gtp.analysis.pattern import Pair, PairAnalysis, feasible_pairs
from gtp.analysis.spectrum import Spectrum, spectrum
from gtp.core.schemas.design import DesignDocument


@dataclass
class DesignContext:
    design: DesignDocument

    @property
    def network(self) -> Network:
        return self.design.network

    @cached_property
    def spectrum(self) -> Spectrum:
        return spectrum(self.network.laplacian)

    @cached_property
    def pairs(self) -> PairAnalysis:
        return feasible_pairs(self.spectrum)

    def pair(self, index: int | None = None) -> Pair:
        """The selected design (``design.pair`` unless overridden)."""
        return self.pairs.pair(self.design.pair if index is None else index)
