"""Incremental nearest-neighbour index over a growing point set.

scipy's :class:`~scipy.spatial.cKDTree` is static, and a tree grows one node at
a time. The index keeps a KD-tree over the first ``m`` points and scans the
newer ones by brute force; when the unindexed tail grows past a fraction of
``m``, the KD-tree is rebuilt. With a tail bound of ``max(64, m/4)`` the
rebuild cost amortises to O(log N) per insertion and every query costs one
KD-tree query plus a scan of at most ``m/4`` rows in numpy.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


class IncrementalKDTree:
    """Nearest and radius queries over points added one at a time.

    Parameters
    ----------
    dim : int
        Point dimension.
    capacity : int
        Initial storage; it doubles as needed.
    """

    def __init__(self, dim: int, capacity: int = 1024) -> None:
        self.dim = dim
        self._points = np.empty((capacity, dim))
        self.size = 0
        self._tree: cKDTree | None = None
        self._indexed = 0

    @property
    def points(self) -> np.ndarray:
        """View of the stored points, shape (size, dim)."""
        return self._points[: self.size]

    def add(self, x: np.ndarray) -> int:
        """Append a point (shape (dim,)) and return its index."""
        if self.size == len(self._points):
            grown = np.empty((2 * len(self._points), self.dim))
            grown[: self.size] = self._points[: self.size]
            self._points = grown
        self._points[self.size] = x
        self.size += 1
        if self.size - self._indexed > max(64, self._indexed // 4):
            self._tree = cKDTree(self._points[: self.size].copy())
            self._indexed = self.size
        return self.size - 1

    def nearest(self, x: np.ndarray) -> int:
        """Index of the stored point nearest to ``x`` (Euclidean). Needs size >= 1."""
        best, best_d = -1, np.inf
        if self._tree is not None:
            best_d, best = self._tree.query(x)
        if self.size > self._indexed:
            tail = self._points[self._indexed : self.size]
            d2 = np.einsum("ij,ij->i", tail - x, tail - x)
            k = int(np.argmin(d2))
            if d2[k] < best_d * best_d:
                best = self._indexed + k
        return int(best)

    def within(self, x: np.ndarray, radius: float) -> np.ndarray:
        """Indices of the stored points within ``radius`` of ``x``, as an int array."""
        parts = []
        if self._tree is not None:
            parts.append(np.asarray(self._tree.query_ball_point(x, radius), dtype=int))
        if self.size > self._indexed:
            tail = self._points[self._indexed : self.size]
            d2 = np.einsum("ij,ij->i", tail - x, tail - x)
            parts.append(self._indexed + np.flatnonzero(d2 <= radius * radius))
        if not parts:
            return np.zeros(0, dtype=int)
        return np.concatenate(parts)
