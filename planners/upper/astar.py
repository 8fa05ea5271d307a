"""A* over the lattice from row 0 to row Q (Sec. 3.1.3).

Heuristic: h(n) = c_min * (Q - row(n)), where c_min is the smallest finite edge cost per row
spanned. Every path from n to row Q spans exactly Q - row(n) rows and each edge costs at least
c_min times the rows it spans, so h is admissible and consistent. Ties in f are broken by
the deeper row first, then the lower node index, so the result never depends on insertion
order.
"""
from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np

from planners.types import PathStatus


@dataclass(frozen=True)
class SearchResult:
    """``nodes``: node indices from the start to a goal node ("ok"), empty with "no_path"."""

    status: PathStatus  # OK or NO_PATH
    nodes: tuple[int, ...]
    edges: tuple[int, ...]  # edge indices along the path
    cost: float
    expanded: int


def astar(row: np.ndarray, edges: np.ndarray, cost: np.ndarray, start: int, goal_row: int
          ) -> SearchResult:
    """Cheapest path from node ``start`` to any node in ``goal_row``; inf-cost edges are absent."""
    row = np.asarray(row)
    finite = np.isfinite(cost)
    if np.any(cost[finite] < 0):
        raise ValueError("astar: edge costs must be non-negative")
    span = row[edges[:, 1]] - row[edges[:, 0]] if len(edges) else np.zeros(0, dtype=int)
    if np.any(span <= 0):
        raise ValueError("astar: every edge must go to a later row")
    c_min = float(np.min(cost[finite] / span[finite])) if finite.any() else 0.0
    # out-edges by source node (CSR): one argsort instead of a Python loop over all edges
    keep = np.flatnonzero(finite)
    keep = keep[np.argsort(edges[keep, 0], kind="stable")]
    src = edges[keep, 0]
    first = np.searchsorted(src, np.arange(len(row) + 1)).tolist()
    dst_l, cost_l, k_l = edges[keep, 1].tolist(), cost[keep].tolist(), keep.tolist()
    rows: list[float] = row.tolist()

    def h(n: int) -> float:
        return c_min * (goal_row - rows[n])

    g = {start: 0.0}
    parent: dict[int, tuple[int, int]] = {}
    heap = [(h(start), -rows[start], start)]
    closed: set[int] = set()
    expanded = 0
    while heap:
        _, _, n = heapq.heappop(heap)
        if n in closed:
            continue
        closed.add(n)
        expanded += 1
        if rows[n] == goal_row:
            nodes, eds = [n], []
            while n in parent:
                n, k = parent[n]
                nodes.append(n)
                eds.append(k)
            return SearchResult(PathStatus.OK, tuple(reversed(nodes)), tuple(reversed(eds)), g[nodes[0]], expanded)
        gn = g[n]
        for j in range(first[n], first[n + 1]):
            b, k = dst_l[j], k_l[j]
            gb = gn + cost_l[j]
            if b not in g or gb < g[b] - 1e-12:
                g[b] = gb
                parent[b] = (n, k)
                heapq.heappush(heap, (gb + h(b), -rows[b], b))
    return SearchResult(PathStatus.NO_PATH, (), (), float("inf"), expanded)
