"""Observer matrices and the Lyapunov equation A_L^T P + P A_L + Q = 0 (Eq. 25)."""

from __future__ import annotations

import numpy as np
import pytest

from estimator.observer import (
    A_MATRIX,
    B_VECTOR,
    lyapunov_matrix,
    lyapunov_residual,
    observer_matrix,
)


@pytest.mark.parametrize(("gain", "q"), [((500.0, 1.0), (1.0, 1.0)), ((100.0, 5.0), (1.0, 1.0)),
                                         ((3.0, 0.2), (2.0, 7.0))])
def test_lyapunov_residual_and_positive_definite(gain, q):
    p = lyapunov_matrix(gain, q)
    scale = max(1.0, float(np.max(np.abs(p))))
    assert lyapunov_residual(p, gain, q) < 1e-10 * scale * max(gain)
    assert np.allclose(p, p.T)
    assert np.all(np.linalg.eigvalsh(p) > 0.0)


def test_untransposed_call_is_the_wrong_matrix():
    # control.lyap(A, Q) solves A X + X A^T + Q = 0: feeding A_L (not A_L^T) gives another P,
    # which does not satisfy Eq. 25. This is the trap the implementation avoids.
    import control

    gain, q = (500.0, 1.0), (1.0, 1.0)
    wrong = np.asarray(control.lyap(observer_matrix(gain), np.diag(q)))
    assert lyapunov_residual(wrong, gain, q) > 1.0


def test_paper_a_matrix_typo_is_not_hurwitz():
    # Eq. 18 as printed has a 1 in the lower-right corner: A - b L^T is then not Hurwitz for the
    # paper's L = [500, 1] (purely imaginary eigenvalues), so no P exists.
    printed = np.array([[0.0, 1.0], [0.0, 1.0]])
    eig = np.linalg.eigvals(printed - np.outer(B_VECTOR, [500.0, 1.0]))
    assert np.all(np.abs(eig.real) < 1e-12)
    eig_ok = np.linalg.eigvals(A_MATRIX - np.outer(B_VECTOR, [500.0, 1.0]))
    assert np.all(eig_ok.real < 0.0)
