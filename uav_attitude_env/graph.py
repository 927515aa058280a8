"""Directed communication graph of the followers and the leader pinning.

Conventions (errata E1, 2, 6):

* ``A = [a_ij]``, ``a_ii = 0``, ``a_ij > 0`` ⇔ follower *i* receives from follower *j*.
* ``L = D − A`` with ``D = diag(Σ_j a_ij)`` the in-degree, so ``L·1 = 0``.
* ``b_i > 0`` ⇔ follower *i* receives from the leader; ``B = diag(b)``.
* Assumption 1 of the paper: the augmented graph has a directed spanning tree rooted at
  the leader, i.e. every follower is reachable from the leader. Then ``L + B`` is a
  nonsingular M-matrix (all eigenvalues have positive real part).

Followers are indexed from 0 here and named ``follower_<i>`` at the API boundary.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "MAX_WEIGHT",
    "laplacian",
    "validate_graph",
    "unreachable_followers",
    "paper_ring",
    "chain",
    "ring",
    "star",
    "random_spanning_digraph",
    "jacobi_spectral_radius",
    "GRAPH_FAMILIES",
    "TRAIN_GRAPH_FAMILIES",
    "TEST_GRAPH_FAMILIES",
    "family_graph",
]


def laplacian(adjacency: ArrayLike) -> NDArray[np.float64]:
    """``L = D − A`` with ``D`` the in-degree (row sums), shape ``(..., N, N)``."""
    A = np.asarray(adjacency, dtype=np.float64)
    return np.einsum("...ij->...i", A)[..., :, None] * np.eye(A.shape[-1]) - A


def unreachable_followers(adjacency: ArrayLike, pinning: ArrayLike) -> list[int]:
    """Indices of followers with no directed path from the leader."""
    A = np.asarray(adjacency, dtype=np.float64)
    b = np.asarray(pinning, dtype=np.float64)
    reached = b > 0
    frontier = list(np.flatnonzero(reached))
    while frontier:
        j = frontier.pop()
        # followers i that receive from j
        for i in np.flatnonzero((A[:, j] > 0) & ~reached):
            reached[i] = True
            frontier.append(i)
    return [int(i) for i in np.flatnonzero(~reached)]


#: largest edge or pinning weight a scenario may declare (the paper's are 1; a weight enters
#: the observation bound and the consensus gains linearly, so 1e3 keeps them in float32)
MAX_WEIGHT = 1e3


def validate_graph(adjacency: ArrayLike, pinning: ArrayLike, field: str = "adjacency") -> None:
    """Raise ``ValueError`` naming the problem if ``(A, b)`` is not a valid leader graph.

    Checks shape ``(N, N)`` and ``(N,)``, finiteness, weights in [0, :data:`MAX_WEIGHT`],
    zero diagonal,
    and that every follower is reachable from the leader (Assumption 1).
    """
    A = np.asarray(adjacency, dtype=np.float64)
    b = np.asarray(pinning, dtype=np.float64)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"{field}: expected a square (N, N) matrix, got shape {A.shape}")
    n = A.shape[0]
    if b.shape != (n,):
        raise ValueError(f"pinning: expected shape ({n},) to match adjacency, got {b.shape}")
    if not np.all(np.isfinite(A)):
        raise ValueError(f"{field}: contains NaN or inf")
    if not np.all(np.isfinite(b)):
        raise ValueError("pinning: contains NaN or inf")
    if np.any(A < 0):
        raise ValueError(f"{field}: edge weights must be >= 0")
    if np.any(b < 0):
        raise ValueError("pinning: weights must be >= 0")
    if np.any(A > MAX_WEIGHT) or np.any(b > MAX_WEIGHT):
        raise ValueError(f"{field}/pinning: weights must be <= {MAX_WEIGHT:g}, got "
                         f"{max(float(A.max(initial=0)), float(b.max(initial=0))):g}")
    if np.any(np.diag(A) != 0):
        raise ValueError(f"{field}: self-loops are not allowed (diagonal must be zero)")
    bad = unreachable_followers(A, b)
    if bad:
        names = ", ".join(f"follower_{i}" for i in bad)
        raise ValueError(
            f"{field}/pinning: no directed spanning tree from the leader "
            f"(paper Assumption 1); unreachable: {names}"
        )


def paper_ring() -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Eq. (27) with its transpose applied and ``b = (1, 0, 0, 0)`` (erratum E6, A1).

    ``a_14 = a_21 = a_32 = a_43 = 1`` (1-based): information flows 1→2→3→4→1.
    """
    L = np.array([[1, -1, 0, 0], [0, 1, -1, 0], [0, 0, 1, -1], [-1, 0, 0, 1]], float).T
    A = np.diag(np.diag(L)) - L
    return A, np.array([1.0, 0.0, 0.0, 0.0])


def ring(n: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Directed ring 0→1→…→n−1→0, leader pins follower 0. ``paper_ring()`` for n = 4."""
    _check_n(n)
    A = np.zeros((n, n))
    if n > 1:
        for i in range(n):
            A[i, (i - 1) % n] = 1.0
    b = np.zeros(n)
    b[0] = 1.0
    return A, b


def chain(n: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Directed chain leader→0→1→…→n−1."""
    _check_n(n)
    A = np.zeros((n, n))
    for i in range(1, n):
        A[i, i - 1] = 1.0
    b = np.zeros(n)
    b[0] = 1.0
    return A, b


def star(n: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Follower 0 is pinned and every other follower receives from it."""
    _check_n(n)
    A = np.zeros((n, n))
    A[1:, 0] = 1.0
    b = np.zeros(n)
    b[0] = 1.0
    return A, b


def random_spanning_digraph(
    rng: np.random.Generator, n: int, edge_prob: float = 0.3, pin_prob: float = 0.25
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Seeded random digraph that always contains a spanning tree rooted at the leader.

    A random tree is grown first (each new follower receives from a random earlier one,
    in a random order), then extra edges appear with probability ``edge_prob`` and extra
    leader pins with probability ``pin_prob``. Weights are 1.
    """
    _check_n(n)
    if not (0.0 <= edge_prob <= 1.0 and 0.0 <= pin_prob <= 1.0):
        raise ValueError("random_spanning_digraph: probabilities must lie in [0, 1]")
    order = rng.permutation(n)
    A = np.zeros((n, n))
    b = np.zeros(n)
    b[order[0]] = 1.0
    for k in range(1, n):
        A[order[k], order[rng.integers(0, k)]] = 1.0
    extra = rng.random((n, n)) < edge_prob
    np.fill_diagonal(extra, False)
    A[extra] = 1.0
    b[rng.random(n) < pin_prob] = 1.0
    return A, b


def jacobi_spectral_radius(adjacency: ArrayLike, pinning: ArrayLike) -> float:
    """``ρ((D + B)⁻¹ A)``: the neighbour-only iteration of law (J) converges iff < 1."""
    A = np.asarray(adjacency, dtype=np.float64)
    db = A.sum(axis=1) + np.asarray(pinning, dtype=np.float64)
    return float(np.max(np.abs(np.linalg.eigvals(A / db[:, None]))))


# --------------------------------------------------------------------------------------
# Graph families for graph generalisation (docs/evaluation.md, suite v2)
# --------------------------------------------------------------------------------------


def _tree(rng: np.random.Generator, n: int) -> NDArray[np.float64]:
    """Random directed tree rooted at follower 0: follower i > 0 receives from a uniformly
    drawn j < i."""
    A = np.zeros((n, n))
    for i in range(1, n):
        A[i, rng.integers(0, i)] = 1.0
    return A


def _family(name: str, n: int, rng: np.random.Generator
            ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    b = np.zeros(n)
    b[0] = 1.0
    if name == "chain":
        return chain(n)
    if name == "star":
        return star(n)
    if name == "tree":
        return _tree(rng, n), b
    if name == "random":
        return random_spanning_digraph(rng, n, 0.3, 0.0)
    if name == "cycle":  # the directed ring with half-weight edges
        A, b = ring(n)
        return 0.5 * A, b
    if name == "weighted-tree":
        A = _tree(rng, n)
        return A * rng.uniform(0.2, 2.0, (n, n)), b
    if name == "dense":  # a chain plus in-edges up to in-degree 3 from random followers
        A, b = chain(n)
        for i in range(n):
            others = [j for j in range(n) if j != i and A[i, j] == 0]
            want = min(3, n - 1) - int((A[i] > 0).sum())
            if want > 0:
                A[i, rng.choice(others, size=want, replace=False)] = 1.0
        return A, b
    raise ValueError(f"graph family {name!r} unknown; families are {sorted(GRAPH_FAMILIES)}")


#: Families used for training (unit weights, in-degree ≤ 1 except ``random``).
TRAIN_GRAPH_FAMILIES = ("chain", "star", "tree", "random")
#: Held-out families (graph generalisation is scored on these only): a directed cycle
#: with 0.5 weights, trees with weights in [0.2, 2], and in-degree-3 graphs.
TEST_GRAPH_FAMILIES = ("cycle", "weighted-tree", "dense")
GRAPH_FAMILIES = TRAIN_GRAPH_FAMILIES + TEST_GRAPH_FAMILIES


def family_graph(name: str, n: int, seed: int = 0
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The graph of family ``name`` with ``n`` followers, drawn with ``seed`` (the
    deterministic families ignore it). Follower 0 is pinned; every graph has a spanning
    tree from the leader.

    ==================  ==============================================================
    ``chain``           leader → 0 → 1 → … → n−1, unit weights
    ``star``            0 pinned, every other follower receives from 0
    ``tree``            i > 0 receives from a uniformly drawn j < i
    ``random``          :func:`random_spanning_digraph` (edge probability 0.3), its root pinned
    ``cycle``           directed ring 0 → 1 → … → n−1 → 0, weights 0.5 (held out)
    ``weighted-tree``   ``tree`` with weights U(0.2, 2) (held out)
    ``dense``           ``chain`` plus random in-edges up to in-degree 3 (held out)
    ==================  ==============================================================
    """
    _check_n(n)
    A, b = _family(str(name), int(n), np.random.default_rng(int(seed)))
    bad = unreachable_followers(A, b)
    if bad:  # pragma: no cover - every family contains a spanning tree by construction
        raise AssertionError(f"family_graph({name!r}): followers {bad} unreachable")
    return A, b


def _check_n(n: int) -> None:
    if int(n) != n or n < 1:
        raise ValueError(f"num_followers must be an integer >= 1, got {n}")
