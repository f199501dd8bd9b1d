"""Graph Laplacians and neighbour queries of ``rps.utilities.graph`` (API v2 + v1 alias)."""

from __future__ import annotations

from typing import Any

import numpy as np

from robotarium_shim._sim.deprecation import warn_once

from .misc import RngLike, as_matrix, resolve_rng


def _order(name: str, n: Any) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        raise TypeError(f"{name} must be an int, got {n!r}")
    if n < 1:
        raise ValueError(f"{name} must be >= 1, got {n}")
    return int(n)


def _laplacian(adjacency: np.ndarray) -> np.ndarray:
    return np.diag(adjacency.sum(axis=1)) - adjacency


def completeGL(n: int) -> np.ndarray:
    """Laplacian of the complete graph on ``n`` nodes."""
    n = _order("n", n)
    return n * np.eye(n) - np.ones((n, n))


def cycleGL(n: int) -> np.ndarray:
    """Laplacian of the cycle 0-1-...-(n-1)-0 (a single edge for n = 2)."""
    n = _order("n", n)
    adj = np.zeros((n, n))
    if n > 1:
        i = np.arange(n)
        adj[i, (i + 1) % n] = 1.0
        adj[(i + 1) % n, i] = 1.0
    return _laplacian(adj)


def lineGL(n: int) -> np.ndarray:
    """Laplacian of the path 0-1-...-(n-1)."""
    n = _order("n", n)
    adj = np.zeros((n, n))
    i = np.arange(n - 1)
    adj[i, i + 1] = 1.0
    adj[i + 1, i] = 1.0
    return _laplacian(adj)


def _add_random_edges(adj: np.ndarray, count: int, gen: np.random.Generator) -> None:
    iu, ju = np.triu_indices(adj.shape[0], k=1)
    free = np.flatnonzero(adj[iu, ju] == 0)
    take = gen.choice(free, size=min(count, free.size), replace=False)
    adj[iu[take], ju[take]] = 1.0
    adj[ju[take], iu[take]] = 1.0


def random_connectedGL(v: int, e: int, rng: RngLike = None) -> np.ndarray:
    """Laplacian of a random connected graph on ``v`` nodes with ``max(e, v - 1)`` edges
    (capped at v(v-1)/2): a random spanning tree plus uniformly drawn extra edges."""
    v = _order("v", v)
    e = _order("e", e) if e != 0 else 0
    gen = resolve_rng(rng)
    adj = np.zeros((v, v))
    for i in range(1, v):  # each new node joins a random earlier node
        j = int(gen.integers(i))
        adj[i, j] = adj[j, i] = 1.0
    _add_random_edges(adj, max(e - (v - 1), 0), gen)
    return _laplacian(adj)


def randomGL(v: int, e: int, rng: RngLike = None) -> np.ndarray:
    """Laplacian of a graph on ``v`` nodes with ``min(e, v(v-1)/2)`` uniformly drawn edges."""
    v = _order("v", v)
    e = _order("e", e) if e != 0 else 0
    adj = np.zeros((v, v))
    _add_random_edges(adj, e, resolve_rng(rng))
    return _laplacian(adj)


def delta_disk_neighbors(poses: np.ndarray, agent: int, delta: float) -> np.ndarray:
    """Indices of the robots (other than ``agent``) within ``delta`` of robot ``agent``."""
    p = as_matrix("poses", poses, (2, 3))
    n = p.shape[1]
    if isinstance(agent, bool) or not isinstance(agent, (int, np.integer)) or not 0 <= agent < n:
        raise ValueError(f"agent must be an index in [0, {n}), got {agent!r}")
    if not np.isfinite(delta) or delta < 0:
        raise ValueError(f"delta must be a non-negative finite number, got {delta!r}")
    d = np.linalg.norm(p[:2] - p[:2, [agent]], axis=0)
    mask = d <= delta
    mask[agent] = False
    return np.flatnonzero(mask)


def topological_neighbors(L: np.ndarray, agent: int) -> np.ndarray:
    """Indices of the neighbours of ``agent`` in the graph of Laplacian ``L``."""
    lap = np.asarray(L, dtype=float)
    if lap.ndim != 2 or lap.shape[0] != lap.shape[1]:
        raise ValueError(f"L must be a square matrix, got shape {lap.shape}")
    n = lap.shape[0]
    if isinstance(agent, bool) or not isinstance(agent, (int, np.integer)) or not 0 <= agent < n:
        raise ValueError(f"agent must be an index in [0, {n}), got {agent!r}")
    row = lap[agent].copy()
    row[agent] = 0.0
    return np.flatnonzero(row != 0)


def cycle_GL(n: int) -> np.ndarray:
    """v1 name of :func:`cycleGL`."""
    warn_once("cycle_GL", "cycleGL")
    return cycleGL(n)
