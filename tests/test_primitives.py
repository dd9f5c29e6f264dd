"""Control primitives (paper Section III-E): the bases, ``u = Psi w`` (eq. 10) and the projection (eq. 12)."""

from __future__ import annotations

import numpy as np
import pytest

from pinsts.errors import PinstsError
from pinsts.primitives import basis, bernstein, controls, fourier, project, psi, rbf


@pytest.mark.parametrize("kind", ["rbf", "bernstein", "fourier"])
@pytest.mark.parametrize("T, n_basis", [(100, 5), (100, 8), (51, 3), (1, 1)])
def test_basis_shape_and_rank(kind, T, n_basis):
    Phi = basis(kind, T, n_basis)
    assert Phi.shape == (T, n_basis)
    assert np.all(np.isfinite(Phi))
    assert np.linalg.matrix_rank(Phi) == min(T, n_basis)


def test_rbf_is_a_partition_of_unity_up_to_a_constant():
    """Gaussians of standard deviation 0.6 spacing: each peaks at 1 on its centre, and their sum is
    about 1.5 in the interior (flat to 1%) and about 1.25 at the two ends (half the neighbours)."""
    for n_basis in (5, 8):
        Phi = rbf(101, n_basis)
        assert np.all(Phi > 0) and np.all(Phi <= 1.0)
        centres = np.round(np.linspace(0, 100, n_basis)).astype(int)
        assert np.allclose(Phi[centres, np.arange(n_basis)], 1.0, atol=2e-3)
        total = Phi.sum(axis=1)
        assert 1.2 < total.min() and total.max() < 1.55
        interior = total[centres[1] : centres[-2] + 1]
        assert np.ptp(interior) < 0.01 * interior.mean()
        # each function is symmetric about its centre: the basis mirrored in time is the basis reversed
        assert np.allclose(Phi[::-1], Phi[:, ::-1], atol=1e-12)


def test_bernstein_sums_to_one_and_interpolates_the_end_points():
    for n_basis in (1, 3, 5, 8):
        Phi = bernstein(100, n_basis)
        assert np.all(Phi >= 0)
        assert np.allclose(Phi.sum(axis=1), 1.0, rtol=0, atol=1e-12)
        assert np.allclose(Phi[0], np.eye(n_basis)[0]) and np.allclose(Phi[-1], np.eye(n_basis)[-1])


def test_bernstein_by_hand_degree_two():
    t = np.linspace(0, 1, 7)
    expected = np.stack([(1 - t) ** 2, 2 * t * (1 - t), t**2], axis=1)
    assert np.allclose(bernstein(7, 3), expected, rtol=0, atol=1e-14)


@pytest.mark.parametrize("T, n_basis", [(100, 5), (100, 8), (64, 7)])
def test_fourier_is_orthogonal_on_its_grid(T, n_basis):
    """One period sampled without its end point: the discrete columns are orthogonal, the constant with
    norm^2 T and every cos/sin with norm^2 T/2."""
    Phi = fourier(T, n_basis)
    assert np.allclose(Phi[:, 0], 1.0)
    gram = Phi.T @ Phi / T
    expected = np.diag([1.0] + [0.5] * (n_basis - 1))
    assert np.allclose(gram, expected, rtol=0, atol=1e-12), np.round(gram, 3)


@pytest.mark.parametrize("bad", [("splines", 100, 5), ("rbf", 0, 5), ("rbf", 100, 0)])
def test_basis_rejects_bad_arguments(bad):
    with pytest.raises(PinstsError):
        basis(*bad)


@pytest.mark.parametrize("kind", ["rbf", "bernstein", "fourier"])
@pytest.mark.parametrize("nu", [1, 2, 7])
def test_controls_equal_dense_psi_times_w(kind, nu, rng):
    """eq. (10): u = Psi w with Psi = kron(Phi, I_nu); ``controls`` is the same product, reshaped (T, nu)."""
    T, n_basis = 40, 5
    Phi = basis(kind, T, n_basis)
    w = rng.normal(size=n_basis * nu)
    Psi = psi(Phi, nu)
    assert Psi.shape == (T * nu, n_basis * nu)
    U = controls(Phi, w)
    assert U.shape == (T, nu)
    assert np.allclose(U, (Psi @ w).reshape(T, nu), rtol=0, atol=1e-12)
    # weights are basis-major: basis k of channel c is w[k * nu + c]
    for k in range(n_basis):
        for c in range(nu):
            e = np.zeros(n_basis * nu)
            e[k * nu + c] = 1.0
            column = np.zeros((T, nu))
            column[:, c] = Phi[:, k]
            assert np.array_equal(controls(Phi, e), column)


@pytest.mark.parametrize("kind", ["rbf", "bernstein", "fourier"])
def test_project_recovers_weights_in_the_span(kind, rng):
    """eq. (12): w = Phi^+ Y returns the weights of any trajectory Y = Phi W in the span."""
    T, n_basis, n = 101, 5, 5
    Phi = basis(kind, T, n_basis)
    w = rng.normal(size=n_basis * n)
    Y = controls(Phi, w)
    assert np.allclose(project(Phi, Y), w, rtol=0, atol=1e-9)


def test_project_is_the_least_squares_fit(rng):
    """Off the span, the fit's residual is orthogonal to every basis function (normal equations), and
    equals the pseudo-inverse's."""
    T, n_basis = 101, 5
    Phi = rbf(T, n_basis)
    t = np.linspace(0, 1, T)
    Y = np.stack([np.sin(3 * t), t**3, rng.normal(size=T)], axis=1)
    w = project(Phi, Y)
    residual = Y - controls(Phi, w)
    assert np.allclose(Phi.T @ residual, 0.0, atol=1e-9)
    assert np.allclose(w, (np.linalg.pinv(Phi) @ Y).reshape(-1), atol=1e-9)
