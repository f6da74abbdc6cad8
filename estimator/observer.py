"""The MRAS observer's matrices: A, b, A_L = A - b L^T and the Lyapunov matrix P (Eq. 18, 25).

Reading of the paper (Hong et al. 2021, Eq. 18): A = [[0, 1], [0, 0]]. The printed "1" in the
lower-right corner is a typo: with it, A - b L^T has purely imaginary eigenvalues for the paper's
L = [500, 1] and no positive-definite P exists.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: State matrix of z = [x, xdot] with the acceleration as input (Eq. 18, corrected).
A_MATRIX = np.array([[0.0, 1.0], [0.0, 0.0]])
#: Input vector b (Eq. 18).
B_VECTOR = np.array([0.0, 1.0])


def observer_matrix(observer_gain: Sequence[float]) -> np.ndarray:
    """A_L = A - b L^T for the gain L = [L1, L2] (Eq. 24)."""
    gain = np.asarray(observer_gain, dtype=float).reshape(2)
    return A_MATRIX - np.outer(B_VECTOR, gain)


def lyapunov_matrix(observer_gain: Sequence[float], q_diagonal: Sequence[float]) -> np.ndarray:
    """P solving A_L^T P + P A_L + Q = 0 (Eq. 25).

    python-control's ``lyap(A, Q)`` solves ``A X + X A^T + Q = 0``; Eq. 25 is that equation
    for ``A = A_L^T``, so A_L is passed transposed. (Passing A_L itself gives a P for the
    transposed system, which is the wrong matrix in the adaptive law.)

    Parameters
    ----------
    observer_gain
        L, with A - b L^T Hurwitz.
    q_diagonal
        Diagonal of the positive-definite Q.

    Returns
    -------
    numpy.ndarray
        The symmetric positive-definite 2 x 2 matrix P.
    """
    import control  # heavy import, only when a P is needed

    a_l = observer_matrix(observer_gain)
    q = np.diag(np.asarray(q_diagonal, dtype=float))
    p = np.asarray(control.lyap(a_l.T, q), dtype=float)
    return 0.5 * (p + p.T)  # symmetric to rounding; make it exactly so


def lyapunov_residual(p: np.ndarray, observer_gain: Sequence[float],
                      q_diagonal: Sequence[float]) -> float:
    """max |A_L^T P + P A_L + Q|, the residual of Eq. 25 (0 for the right P)."""
    a_l = observer_matrix(observer_gain)
    q = np.diag(np.asarray(q_diagonal, dtype=float))
    return float(np.max(np.abs(a_l.T @ p + p @ a_l + q)))


def pb_vector(observer_gain: Sequence[float], q_diagonal: Sequence[float]) -> np.ndarray:
    """P b: the adaptive law uses ztilde^T P b (Eq. 26)."""
    return lyapunov_matrix(observer_gain, q_diagonal) @ B_VECTOR
