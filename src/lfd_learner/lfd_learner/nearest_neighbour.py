"""Exact 1-nearest-neighbour under a per-datapoint scaled distance (paper Eq. 2 and 9).

D_i = m_i * ||z - z_i||^2, with z the observation in range-normalised coordinates (so the squared
norm is (o - o_i)^T Sigma^-1 (o - o_i), Sigma the diagonal of squared ranges) and m_i >= 1.

Because m_i >= 1, the plain squared distance bounds D_i from below: once the k-th nearest point
by plain distance is farther than the best scaled candidate so far, no point beyond it can win.
The KD-tree is built once on the datapoints; changing m never rebuilds it.

Ties: among datapoints at exactly the same scaled distance, the one with the lowest index wins
(as numpy.argmin does over the whole memory).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

import numpy as np

# One query point at a time: OpenMP worker threads would only spin on the other core.
os.environ.setdefault("OMP_NUM_THREADS", "1")
from pykdtree.kdtree import KDTree

_FIRST_K = 4
# Relative slack for the difference between the tree's arithmetic and scaled_distances'.
_SLACK = 1e-9


def scaled_distances(z: np.ndarray, points: np.ndarray, m: np.ndarray) -> np.ndarray:
    """D = m * sum_k (point_k - z_k)^2 for each row of points, the squares summed in the order of
    k. This is Eq. 9; ScaledNearestNeighbour.query does the same operations in the same order
    on scalars, so both give the same bits."""
    diff = points - z
    total = diff[:, 0] * diff[:, 0]
    for k in range(1, diff.shape[1]):
        total = total + diff[:, k] * diff[:, k]
    return m * total


def brute_force_nearest(z: np.ndarray, points: np.ndarray, m: np.ndarray) -> tuple[int, float]:
    """(index, D) of the nearest datapoint, by computing D for every one."""
    distances = scaled_distances(z, points, m)
    index = int(np.argmin(distances))
    return index, float(distances[index])


class ScaledNearestNeighbour:
    """A KD-tree over fixed datapoints, queried exactly under any scaling m >= 1."""

    def __init__(self, points: np.ndarray) -> None:
        points = np.ascontiguousarray(points, dtype=np.float64)
        if points.ndim != 2 or len(points) == 0:
            raise ValueError(f"need a non-empty (n, dims) array of datapoints, got {points.shape}")
        self._tree = KDTree(points)
        self._points = points
        self._rows: list[list[float]] = points.tolist()

    def __len__(self) -> int:
        return len(self._rows)

    @property
    def points(self) -> np.ndarray:
        return self._points

    def query(self, z: np.ndarray, m: np.ndarray | Sequence[float],
              m_list: Sequence[float] | None = None) -> tuple[int, float]:
        """(index, D) of the datapoint with the smallest scaled distance to z.

        Args:
            z: the query, in the same coordinates as the datapoints.
            m: the scaling factor of every datapoint, each >= 1 (the memory keeps that
                invariant); pass an array: a list is converted whole whenever the search goes
                beyond the first few candidates.
            m_list: the same factors as a list, which the first, small search reads faster.
        """
        n = len(self._rows)
        query = np.asarray(z, dtype=np.float64).reshape(1, -1)
        k = min(_FIRST_K, n)
        while True:
            plain, indices = self._tree.query(query, k=k, sqr_dists=True)
            indices = indices.reshape(-1)
            if k == _FIRST_K:  # few candidates: scalars beat numpy's per-call cost
                best_index, best = self._nearest_of(indices.tolist(), query[0].tolist(),
                                                    m if m_list is None else m_list)
            else:
                indices = indices.astype(np.intp)
                distances = scaled_distances(query[0], self._points[indices], np.asarray(m)[indices])
                best = float(distances.min())
                best_index = int(indices[distances == best].min())
            if k == n or float(plain.reshape(-1)[-1]) * (1.0 - _SLACK) > best:
                return best_index, best
            k = min(4 * k, n)

    def query_k(self, z: np.ndarray, m: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """The k datapoints with the smallest scaled distances to z, nearest first (ties by the
        lowest index), and those distances: exact under m >= 1 as query() is.

        Args:
            z: the query, in the same coordinates as the datapoints.
            m: the scaling factor of every datapoint (an array), each >= 1.
            k: how many, at most the number of datapoints.
        """
        n = len(self._rows)
        k = min(k, n)
        query = np.asarray(z, dtype=np.float64).reshape(1, -1)
        candidates = min(n, max(_FIRST_K, 2 * k))
        while True:
            plain, indices = self._tree.query(query, k=candidates, sqr_dists=True)
            indices = indices.reshape(-1).astype(np.intp)
            distances = scaled_distances(query[0], self._points[indices], m[indices])
            order = np.lexsort((indices, distances))[:k]
            if candidates == n or float(plain.reshape(-1)[-1]) * (1.0 - _SLACK) > distances[order[-1]]:
                return indices[order], distances[order]
            candidates = min(4 * candidates, n)

    def _nearest_of(self, candidates: list[int], z: list[float],
                    m: np.ndarray | Sequence[float]) -> tuple[int, float]:
        """scaled_distances and its argmin with the tie rule, on scalars in the same order."""
        best_index, best = -1, math.inf
        for i in candidates:
            total = 0.0
            for p, q in zip(self._rows[i], z):  # noqa: B905 (strict costs 1 us a query)
                difference = p - q
                total += difference * difference
            distance = m[i] * total
            if distance < best or (distance == best and i < best_index):
                best_index, best = i, distance
        return best_index, best
