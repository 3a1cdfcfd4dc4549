"""Discretisations of corpus postures into symbols: exact, clustered (threshold or k), hand-made library."""

from __future__ import annotations

from chaoperform.corpus.discretise.base import Discretiser, Symbols
from chaoperform.corpus.discretise.cluster import Cluster
from chaoperform.corpus.discretise.exact import Exact
from chaoperform.corpus.discretise.library import Library

__all__ = ["Cluster", "Discretiser", "Exact", "Library", "Symbols"]
