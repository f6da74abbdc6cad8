"""Accurate solves with the ill-conditioned beam stiffness matrix.

The condition number of a clamped-beam K grows as (L/h)^4 (about 3e10 at 200 elements), and plain
float64 solves leave relative errors of 1e-9 (SuperLU) to 5e-8 (banded Cholesky) in eigenvalue
estimates built from them (measured against an 80-bit reference). One step of mixed-precision
iterative refinement, with the residual ``b - K y`` evaluated in extended precision (numpy's
longdouble), removes that error at the cost of one banded product (Wilkinson; see Higham,
*Accuracy and Stability of Numerical Algorithms*, ch. 12).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp


class RefinedSolver:
    """Banded Cholesky solves of ``K y = b`` with one optional step of mixed-precision refinement.

    Parameters
    ----------
    matrix
        Sparse symmetric positive definite matrix (a clamped beam's K, with or without pin). Its
        band is narrow (half-bandwidth 3 for Hermite elements, a few more with an eliminated
        rigid pin), so LAPACK's banded Cholesky handles many right-hand sides fast, and the
        extended-precision residual costs one vectorised product per stored diagonal.

    Raises
    ------
    numpy.linalg.LinAlgError
        The matrix is not positive definite.
    """

    def __init__(self, matrix: sp.spmatrix) -> None:
        csr = sp.csr_matrix(matrix)
        self._n = csr.shape[0]
        coo = csr.tocoo()
        offsets = np.unique(coo.col - coo.row)
        bandwidth = int(offsets.max(initial=0))
        upper = np.zeros((bandwidth + 1, self._n))
        self._diagonals = []
        for d in offsets:
            values = csr.diagonal(int(d))
            self._diagonals.append((int(d), np.asarray(values, dtype=np.longdouble)))
            if d >= 0:
                upper[bandwidth - d, d:] = values
        self._factor = sla.cholesky_banded(upper, lower=False)

    def residual(self, rhs: np.ndarray, y: np.ndarray) -> np.ndarray:
        """``rhs - K y`` computed in extended precision, rounded to float64."""
        r = np.asarray(rhs, dtype=np.longdouble).copy()
        y_ext = np.asarray(y, dtype=np.longdouble)
        shape = (-1,) + (1,) * (y_ext.ndim - 1)
        for d, values in self._diagonals:
            v = values.reshape(shape)
            if d >= 0:
                r[: self._n - d] -= v * y_ext[d:]
            else:
                r[-d:] -= v * y_ext[: self._n + d]
        return np.asarray(r, dtype=float)

    def solve(self, rhs: np.ndarray, refine: bool = True) -> np.ndarray:
        """Solve ``K y = rhs`` (rhs: vector or n x k block), refined once unless `refine` is off."""
        y = self._plain(np.asarray(rhs, dtype=float))
        if refine:
            y = y + self._plain(self.residual(rhs, y))
        return y

    def _plain(self, rhs: np.ndarray) -> np.ndarray:
        return sla.cho_solve_banded((self._factor, False), rhs, check_finite=False)
