"""Modal solve of the (pinned) beam: lowest natural frequencies and mass-normalised mode shapes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse.linalg as spla

from fem.beam import PinnedSystem
from fem.errors import RigError
from fem.linalg import RefinedSolver

_DENSE_LIMIT = 60  # below this many DOFs a dense solve is faster and always succeeds


@dataclass(frozen=True)
class Modes:
    """Lowest modes of a pinned system.

    Attributes
    ----------
    system
        The pinned system they belong to.
    eigenvalues
        omega_n^2 in (rad/s)^2, ascending.
    free_shapes
        Mode shapes on the model's free DOFs (n_free x count), mass-normalised: Phi^T M Phi = I.
    """

    system: PinnedSystem
    eigenvalues: np.ndarray
    free_shapes: np.ndarray

    @property
    def frequencies_hz(self) -> np.ndarray:
        """Undamped natural frequencies sqrt(lambda) / (2 pi)."""
        return np.sqrt(np.maximum(self.eigenvalues, 0.0)) / (2.0 * np.pi)

    @property
    def count(self) -> int:
        """Number of modes held."""
        return int(self.eigenvalues.size)

    def deflection_at(self, positions_m: np.ndarray | float) -> np.ndarray:
        """Mode-shape deflections w_i(x) at arbitrary points (n_points x count), in m per unit q."""
        rows = self.system.model.probe_rows(positions_m)
        return np.asarray(rows @ self.free_shapes)


def _polished_eigenvalues(k, m, q: np.ndarray) -> np.ndarray:
    """Eigenvalues ``(q^T M q) / (q^T M K^-1 M q)`` from refined solves.

    The Ritz values of shift-invert Lanczos carry the error of float64 solves with the
    ill-conditioned K (up to ~3e-8 relative at 200 elements, against an 80-bit reference); the
    Rayleigh quotient ``q^T K q / q^T M q`` loses as much to cancellation. This quotient of the
    inverse is stationary at every eigenvector (error second order in q's) and uses only mass
    products and one refined solve, so it is good to ~1e-11.
    """
    mq = np.asarray(m @ q)
    y = RefinedSolver(k).solve(mq)
    return np.einsum("ij,ij->j", q, mq) / np.einsum("ij,ij->j", y, mq)


def solve_modes(system: PinnedSystem, count: int = 3) -> Modes:
    """The lowest `count` modes of ``K phi = lambda M phi`` by sparse shift-invert Lanczos.

    Shift-invert about sigma = 0 is exact and robust here because the clamp makes K positive
    definite. Eigenvalues are then polished with one refined solve (see
    `_polished_eigenvalues`). Shapes are returned on the free DOFs, mass-normalised, with a
    deterministic sign (largest ``|deflection DOF|`` positive).

    Parameters
    ----------
    system : PinnedSystem
        The assembled beam with its pin (`apply_pin`).
    count : int, optional
        How many of the lowest modes (default 3).

    Returns
    -------
    Modes
        Their frequencies (Hz, ascending) and mass-normalised shapes.

    Raises
    ------
    RigError
        `count` is not a positive whole number or exceeds the number of DOFs.
    """
    k, m = system.stiffness, system.mass
    n = k.shape[0]
    if not isinstance(count, (int, np.integer)) or count < 1 or count >= n:
        raise RigError(f"mode count must be between 1 and {n - 1}, got {count!r}")
    if n <= _DENSE_LIMIT:
        values, vectors = sla.eigh(k.toarray(), m.toarray(), subset_by_index=[0, count - 1])
    else:
        values, vectors = spla.eigsh(k.tocsc(), k=count, M=m.tocsc(), sigma=0.0, which="LM")
    order = np.argsort(values)
    q = vectors[:, order]
    values = _polished_eigenvalues(k, m, q)
    modal_mass = np.einsum("ij,ij->j", q, np.asarray(m @ q))
    # Back to the model's free DOFs, normalised against the pinned mass matrix.
    shapes = np.asarray(system.transform @ q) / np.sqrt(modal_mass)
    signs = np.sign(shapes[np.argmax(np.abs(shapes), axis=0), np.arange(count)])
    shapes *= np.where(signs == 0, 1.0, signs)
    return Modes(system=system, eigenvalues=values, free_shapes=shapes)
