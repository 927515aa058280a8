"""Communication graph: Laplacian, the paper's ring (erratum E6), generators, validation."""

from __future__ import annotations

import numpy as np
import pytest

from uav_attitude_env import graph

# docs/spec.md §B.2: eq. (27) with its transpose applied (erratum E6), B = diag(1, 0, 0, 0) (A1).
SPEC_L = np.array([[1, 0, 0, -1], [-1, 1, 0, 0], [0, -1, 1, 0], [0, 0, -1, 1]], float)
SPEC_B = np.diag([1.0, 0, 0, 0])
SPEC_EIG = np.array([2.380, 1.219 + 0.914j, 1.219 - 0.914j, 0.181])
SPEC_INV = np.array([[1, 1, 1, 1], [1, 2, 1, 1], [1, 2, 2, 1], [1, 2, 2, 2]], float)


def _reachable(A, b):
    """Independent reachability: r ← r ∨ (A r > 0) iterated N times (edge j → i iff a_ij > 0)."""
    r = np.asarray(b) > 0
    for _ in range(len(r)):
        r = r | ((np.asarray(A) > 0).astype(float) @ r.astype(float) > 0)
    return r


def _check_valid(A, b):
    n = len(b)
    assert A.shape == (n, n) and b.shape == (n,)
    assert np.all(np.diag(A) == 0) and np.all(A >= 0) and np.all(b >= 0)
    L = graph.laplacian(A)
    np.testing.assert_allclose(L @ np.ones(n), 0.0, atol=1e-12)
    assert _reachable(A, b).all()
    # Spanning tree from the leader ⇔ L + B nonsingular M-matrix: Re λ > 0 (erratum E4)
    assert np.min(np.linalg.eigvals(L + np.diag(b)).real) > 1e-9
    graph.validate_graph(A, b)
    assert graph.unreachable_followers(A, b) == []


def test_laplacian_in_degree_and_rows_sum_to_zero():
    rng = np.random.default_rng(0)
    A = rng.uniform(0, 2, (6, 6)) * (rng.random((6, 6)) < 0.5)
    np.fill_diagonal(A, 0)
    L = graph.laplacian(A)
    np.testing.assert_allclose(L @ np.ones(6), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.diag(L), A.sum(axis=1))  # in-degree: row sums
    np.testing.assert_allclose(L - np.diag(np.diag(L)), -A)
    # batched
    Ls = graph.laplacian(np.stack([A, 2 * A]))
    np.testing.assert_allclose(Ls[1], 2 * L)


def test_paper_ring_matches_spec_erratum_6():
    A, b = graph.paper_ring()
    np.testing.assert_array_equal(graph.laplacian(A), SPEC_L)
    np.testing.assert_array_equal(np.diag(b), SPEC_B)
    # a14 = a21 = a32 = a43 = 1 (1-based): information flows 1→2→3→4→1
    assert A[0, 3] == A[1, 0] == A[2, 1] == A[3, 2] == 1.0 and A.sum() == 4
    M = graph.laplacian(A) + np.diag(b)
    eig = np.linalg.eigvals(M)
    for lam in SPEC_EIG:
        assert np.min(np.abs(eig - lam)) < 1e-3, (lam, eig)
    np.testing.assert_allclose(np.linalg.inv(M), SPEC_INV, atol=1e-12)
    _check_valid(A, b)
    # the generic ring generator gives the same graph for n = 4
    A4, b4 = graph.ring(4)
    np.testing.assert_array_equal(A4, A)
    np.testing.assert_array_equal(b4, b)


def test_jacobi_spectral_radius_of_paper_ring():
    A, b = graph.paper_ring()
    rho = graph.jacobi_spectral_radius(A, b)
    assert rho == pytest.approx(0.841, abs=5e-4)  # docs/spec.md §B.7 (J)
    # independent: ρ((D+B)⁻¹A) with D+B = diag(L+B)
    DB = np.diag(np.diag(SPEC_L + SPEC_B))
    assert rho == pytest.approx(np.max(np.abs(np.linalg.eigvals(np.linalg.solve(DB, A)))),
                                rel=1e-12)
    assert rho < 1.0


@pytest.mark.parametrize("gen", [graph.chain, graph.ring, graph.star])
@pytest.mark.parametrize("n", range(1, 11))
def test_generators_valid_and_reachable(gen, n):
    A, b = gen(n)
    _check_valid(A, b)


def test_generator_structure():
    A, b = graph.chain(5)
    assert all(A[i, i - 1] == 1 for i in range(1, 5)) and A.sum() == 4 and b.tolist() == [1, 0, 0, 0, 0]
    A, b = graph.star(5)
    assert A[1:, 0].tolist() == [1] * 4 and A.sum() == 4
    A, b = graph.ring(1)
    assert A.tolist() == [[0.0]] and b.tolist() == [1.0]


@pytest.mark.parametrize("n", range(1, 11))
def test_random_digraph_always_spanning(n):
    for seed in range(40):
        for ep, pp in ((0.0, 0.0), (0.3, 0.25), (1.0, 1.0)):
            A, b = graph.random_spanning_digraph(np.random.default_rng(seed), n, ep, pp)
            _check_valid(A, b)
            assert set(np.unique(A)) <= {0.0, 1.0}
            if ep == 0.0 and pp == 0.0:  # a pure spanning tree: exactly one parent each
                assert b.sum() == 1 and A.sum() == n - 1
                assert np.all(A.sum(axis=1) + b == 1)


def test_random_digraph_seeded_and_reproducible():
    g1 = graph.random_spanning_digraph(np.random.default_rng(7), 8)
    g2 = graph.random_spanning_digraph(np.random.default_rng(7), 8)
    np.testing.assert_array_equal(g1[0], g2[0])
    np.testing.assert_array_equal(g1[1], g2[1])
    graphs = {graph.random_spanning_digraph(np.random.default_rng(s), 8)[0].tobytes()
              for s in range(20)}
    assert len(graphs) > 15  # different seeds give different graphs


def test_unreachable_followers_are_named():
    A = np.zeros((4, 4))
    A[1, 0] = 1.0  # 0 → 1; followers 2 and 3 hear nobody
    A[3, 2] = 1.0  # 2 → 3 but 2 is not reached
    b = np.array([1.0, 0, 0, 0])
    assert graph.unreachable_followers(A, b) == [2, 3]
    with pytest.raises(ValueError, match="unreachable: follower_2, follower_3"):
        graph.validate_graph(A, b)
    # reversed edges: the leader pins 0, but 0 only *sends to nobody* and receives from 1
    A = np.zeros((2, 2))
    A[0, 1] = 1.0
    with pytest.raises(ValueError, match="follower_1"):
        graph.validate_graph(A, np.array([1.0, 0]))
    with pytest.raises(ValueError, match="follower_0"):
        graph.validate_graph(np.zeros((1, 1)), np.zeros(1))


@pytest.mark.parametrize(
    "A, b, match",
    [
        (np.array([[1.0, 0], [1, 0]]), np.array([1.0, 0]), "self-loop"),
        (np.array([[0.0, 0], [-1, 0]]), np.array([1.0, 0]), ">= 0"),
        (np.array([[0.0, 0], [np.nan, 0]]), np.array([1.0, 0]), "NaN"),
        (np.array([[0.0, 0], [np.inf, 0]]), np.array([1.0, 0]), "NaN or inf"),
        (np.array([[0.0, 0], [1, 0]]), np.array([np.nan, 0]), "pinning"),
        (np.array([[0.0, 0], [1, 0]]), np.array([-1.0, 1]), "pinning"),
        (np.zeros((2, 3)), np.array([1.0, 0]), "square"),
        (np.zeros(4), np.array([1.0, 0]), "square"),
        (np.array([[0.0, 0], [1, 0]]), np.array([1.0, 0, 0]), "pinning"),
    ],
)
def test_validate_graph_rejects_bad_input(A, b, match):
    with pytest.raises(ValueError, match=match):
        graph.validate_graph(A, b)


@pytest.mark.parametrize("gen", [graph.chain, graph.ring, graph.star])
@pytest.mark.parametrize("n", [0, -1, 2.5])
def test_generators_reject_bad_n(gen, n):
    with pytest.raises(ValueError, match="num_followers"):
        gen(n)


def test_random_digraph_rejects_bad_probabilities():
    with pytest.raises(ValueError, match="probabilities"):
        graph.random_spanning_digraph(np.random.default_rng(0), 4, edge_prob=1.5)
    with pytest.raises(ValueError, match="probabilities"):
        graph.random_spanning_digraph(np.random.default_rng(0), 4, pin_prob=-0.1)
    with pytest.raises(ValueError, match="num_followers"):
        graph.random_spanning_digraph(np.random.default_rng(0), 0)
