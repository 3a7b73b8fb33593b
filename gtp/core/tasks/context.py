"""One design's shared intermediate results, computed once per request or job item."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from functools import cached_property
from typing import Any

from gtp.analysis.network import Network
from gtp.analysis.pattern import Pair, PairAnalysis, feasible_pairs
from gtp.analysis.spectrum import Spectrum, spectrum
from gtp.core.schemas.design import DesignDocument


def _in_process(function: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Any]:
    return map(function, items)


@dataclass
class DesignContext:
    """``chunk_map`` runs a task's independent chunks (``map(function, items)``, results in
    order): here by default; a Dask worker passes one that spreads them over the cluster."""

    design: DesignDocument
    chunk_map: Callable[[Callable[[Any], Any], Iterable[Any]], Iterable[Any]] = _in_process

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
