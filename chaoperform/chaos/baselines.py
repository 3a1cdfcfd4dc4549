"""Baselines a variation is judged against: random shuffle and block shuffle of the same keyframes.

Both rearrange the piece itself (keyframes 0..N-1, repeated when the variation is longer than N),
so they use exactly the variation's material and length.
"""

from __future__ import annotations

import numpy as np


def _piece(n: int, length: int) -> np.ndarray:
    return np.arange(length, dtype=np.int64) % n


def random_shuffle(n: int, length: int, seed: int | None = None) -> np.ndarray:
    """A uniformly random permutation of the piece."""
    return np.random.default_rng(seed).permutation(_piece(n, length))


def block_shuffle(n: int, length: int, block: int = 8, seed: int | None = None) -> np.ndarray:
    """The piece cut into consecutive blocks of ``block`` keyframes, blocks in random order."""
    if block < 1:
        raise ValueError(f"block must be >= 1, got {block}")
    piece = _piece(n, length)
    blocks = [piece[i:i + block] for i in range(0, length, block)]
    order = np.random.default_rng(seed).permutation(len(blocks))
    return np.concatenate([blocks[i] for i in order]) if blocks else piece
