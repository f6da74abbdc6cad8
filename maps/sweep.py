"""Fast sweep of the first mode over pin positions: one factorisation for every position.

The pin is a low-rank change of one assembled, pin-free model. With K the clamped beam's
stiffness (symmetric positive definite thanks to the clamp) and g_a the probe row of w(a):

* rigid pin: the constrained problem ``K u = lambda M u + g mu, g^T u = 0``. Inverse iteration
  solves ``K y = M u`` and projects with the bordered-system (Schur complement) formula
  ``y <- y - z (g^T y) / (g^T z)``, ``z = K^-1 g``;
* spring pin: ``(K + k_p g g^T) y = M u`` by Sherman-Morrison,
  ``y <- y - z k_p (g^T y) / (1 + k_p g^T z)``.

So K is factorised once (banded Cholesky, `fem.linalg.RefinedSolver`) and all positions
iterate together as the columns of one block: each iteration is one multi-right-hand-side banded
solve. The convergence factor per iteration is lambda_1 / lambda_2 (about 1/36 for a pinned
cantilever). The eigenvalue estimate ``(u^T M u) / (u^T M y)`` uses only mass products, so it has
none of the cancellation of ``u^T K u`` (cond(K) eps) and is second-order accurate in the vector.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fem import BeamModel, check_pin_position, check_rigid_pin_element
from fem.linalg import RefinedSolver
from maps.errors import MapError


@dataclass(frozen=True)
class FirstModeSweep:
    """First mode of the pinned beam at each pin position, and the single-DOF SEREP model.

    Attributes
    ----------
    pin_position_m
        Pin positions (m), as requested.
    eigenvalue
        lambda_1 = omega_1^2 ((rad/s)^2).
    sensor_deflection
        ``|phi_1(s)|`` of the mass-normalised mode at the sensor; NaN where the pin sits on it.
    damping_alpha_s
        The rig's stiffness-proportional damping alpha (s): c = alpha k at every position.
    iterations
        Inverse iterations used (all positions iterate together).
    """

    pin_position_m: np.ndarray
    eigenvalue: np.ndarray
    sensor_deflection: np.ndarray
    damping_alpha_s: float
    iterations: int

    @property
    def frequency_hz(self) -> np.ndarray:
        """Undamped first-mode frequency sqrt(lambda_1) / (2 pi) in Hz."""
        return np.sqrt(self.eigenvalue) / (2.0 * np.pi)

    @property
    def m_kg(self) -> np.ndarray:
        """Single-DOF SEREP mass 1 / phi_1(s)^2 (paper Eq. 11)."""
        return 1.0 / self.sensor_deflection**2

    @property
    def k_n_m(self) -> np.ndarray:
        """Single-DOF SEREP stiffness lambda_1 / phi_1(s)^2."""
        return self.eigenvalue * self.m_kg

    @property
    def c_ns_m(self) -> np.ndarray:
        """Single-DOF damping alpha k (stiffness-proportional damping)."""
        return self.damping_alpha_s * self.k_n_m


def sweep_first_mode(
    model: BeamModel,
    pin_positions_m: np.ndarray,
    pin_stiffness_n_m: float | None = None,
    sensor_position_m: float | None = None,
    tolerance: float = 1e-8,
    max_iterations: int = 60,
    extra_iterations: int = 3,
    progress: Callable[[int, int, str], None] | None = None,
) -> FirstModeSweep:
    """First eigenpair of the pinned beam for many pin positions at once.

    Parameters
    ----------
    model
        The assembled pin-free beam (`fem.assemble_beam`).
    pin_positions_m
        Pin positions in (0, L].
    pin_stiffness_n_m
        Pin stiffness (default: the rig's; `math.inf` = rigid).
    sensor_position_m
        Where the single-DOF model is taken (default: the rig's sensor).
    tolerance
        Iterate with plain solves until every eigenvalue estimate changes by less than this,
        relatively, then `extra_iterations` more, the last with refined solves
        (`fem.linalg.RefinedSolver`). Measured: eigenvalues within ~1e-11 of an 80-bit
        reference, mode shapes (hence k and m) within ~1e-9.
    max_iterations
        Most plain inverse iterations before the sweep gives up (`MapError`).
    extra_iterations
        Iterations after the tolerance is met (the last one refined).
    progress
        Optional callback ``(done_iterations, max_iterations, label)``.

    Raises
    ------
    MapError
        No convergence. A pin on the sensor is not an error: there the sensor deflection, and
        the single-DOF k, m, c, are NaN.
    """
    rig = model.rig
    positions = np.atleast_1d(np.asarray(pin_positions_m, dtype=float))
    k_pin = rig.pin.stiffness_n_m if pin_stiffness_n_m is None else float(pin_stiffness_n_m)
    rigid = math.isinf(k_pin)
    for a in positions:
        check_pin_position(rig, float(a))
        if rigid:
            check_rigid_pin_element(model, float(a))

    solver = RefinedSolver(model.stiffness)

    pins = model.probe_rows(positions).T.tocsc()  # n x N, column i = g_i
    z = solver.solve(pins.toarray())  # K^-1 g_i, column by column
    gz = np.asarray(pins.multiply(z).sum(axis=0)).ravel()
    denominator = gz if rigid else 1.0 / k_pin + gz

    def pinned_solve(rhs: np.ndarray, refine: bool) -> np.ndarray:
        y = solver.solve(rhs, refine)
        gy = np.asarray(pins.multiply(y).sum(axis=0)).ravel()
        return y - z * (gy / denominator)

    mass = model.mass
    # Start: the pinned static deflection under self-weight, a smooth shape close to mode 1.
    weight = np.asarray(mass @ np.ones(model.dof_count))[:, np.newaxis]
    u = pinned_solve(np.repeat(weight, positions.size, axis=1), refine=False)
    previous = np.full(positions.size, np.inf)
    converged_at = None
    for iteration in range(1, max_iterations + 1):
        refine = converged_at is not None and iteration == converged_at + extra_iterations
        mu = np.asarray(mass @ u)
        y = pinned_solve(mu, refine=refine)
        eigenvalue = np.einsum("ij,ij->j", u, mu) / np.einsum("ij,ij->j", y, mu)
        u = y / np.sqrt(np.einsum("ij,ij->j", y, np.asarray(mass @ y)))
        if refine:
            if progress:
                progress(max_iterations, max_iterations, "inverse iteration")
            break
        if progress:
            progress(iteration, max_iterations, "inverse iteration")
        change = np.max(np.abs(eigenvalue - previous) / np.abs(eigenvalue))
        if converged_at is None and change <= tolerance:
            # lambda is converged, the vector only to about sqrt(tolerance): a few more steps
            # shrink its error by lambda_1 / lambda_2 each, the last one with refined solves.
            converged_at = iteration
        previous = eigenvalue
    else:
        raise MapError(
            f"{rig.source}: the first-mode sweep did not converge in {max_iterations} iterations "
            f"(largest relative change of lambda_1 in the last one: {change:.2e}): is the clamp "
            "or the pin so soft that the beam nearly moves as a rigid body?"
        )
    sensor = rig.sensor.position_m if sensor_position_m is None else float(sensor_position_m)
    phi_s = np.abs(np.asarray(model.probe_rows(sensor) @ u).ravel())
    # A pin on the sensor: mode 1 has no deflection there, so the single-DOF model does not exist.
    phi_s[phi_s <= 1e-8 * np.max(np.abs(u), axis=0)] = np.nan
    return FirstModeSweep(
        pin_position_m=positions,
        eigenvalue=eigenvalue,
        sensor_deflection=phi_s,
        damping_alpha_s=rig.damping.stiffness_proportional_s,
        iterations=iteration,
    )
