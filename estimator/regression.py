"""The linear regression of the reduced single-DOF model: a = theta^T sigma(x, v) + kappa(x, v).

With the nominal model (k0, m0, c0), the reduced model's acceleration under free vibration is
``a = -(k/m) x - (c/m) v``. Following Hong et al. (2021, Eqs. 34-37) each unknown term gets a
parameter that multiplies its nominal value:

* stiffness: sigma_k = -(k0/m0) x,  theta_k = (k/m) / (k0/m0)
* damping:   sigma_c = -(c0/m0) v,  theta_c = (c/m) / (c0/m0)  (needs c0 > 0: with c0 = 0
  the term vanishes and damping cannot be estimated, a `SettingsError`)

A term that is not estimated is known (theta = 1) and goes into kappa. The unmeasured force r is
left out: it is the disturbance concurrent learning must survive.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from estimator.errors import SettingsError
from reduction.model import ReducedModel


@dataclass(frozen=True)
class Regression:
    """sigma = bx * x + bv * v (P-vectors) and kappa = kx * x + kv * v (scalars).

    Build it with `regression_for`. The linear form lets the compiled kernel evaluate the basis
    without any Python callback.
    """

    unknown: tuple[str, ...]
    k0_n_m: float
    m0_kg: float
    c0_ns_m: float
    bx: np.ndarray
    bv: np.ndarray
    kx: float
    kv: float

    @property
    def n_parameters(self) -> int:
        """P, the number of unknowns."""
        return len(self.unknown)

    def basis(self, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """sigma (N x P) and kappa (N) for displacement x and velocity v (vectorised)."""
        x = np.asarray(x, dtype=float)
        v = np.asarray(v, dtype=float)
        sigma = x[..., None] * self.bx + v[..., None] * self.bv
        kappa = self.kx * x + self.kv * v
        return sigma, kappa

    def frequency_hz(self, theta: np.ndarray) -> np.ndarray:
        """Estimated natural frequency f = sqrt(theta_k k0/m0) / (2 pi) for theta (... x P).

        A non-positive stiffness parameter has no real natural frequency; it gives NaN rather
        than 0 Hz so that it can never be mistaken for (and looked up as) a real frequency.
        When stiffness is not estimated, theta_k = 1 (the nominal frequency).
        """
        theta = np.asarray(theta, dtype=float)
        if "stiffness" in self.unknown:
            theta_k = theta[..., self.unknown.index("stiffness")]
        else:
            theta_k = np.ones(theta.shape[:-1])
        omega2 = theta_k * (self.k0_n_m / self.m0_kg)
        with np.errstate(invalid="ignore"):
            f = np.sqrt(np.where(omega2 > 0.0, omega2, np.nan)) / (2.0 * math.pi)
        return f

    def model_for(self, theta: Sequence[float]) -> ReducedModel:
        """The reduced model (k, m0, c) that theta describes (mass held at the nominal m0)."""

        theta = list(theta)
        tk = theta[self.unknown.index("stiffness")] if "stiffness" in self.unknown else 1.0
        tc = theta[self.unknown.index("damping")] if "damping" in self.unknown else 1.0
        return ReducedModel(tk * self.k0_n_m, self.m0_kg, tc * self.c0_ns_m,
                            provenance={"from": "theta", "theta": theta})


#: Why ``unknown = [..., "damping"]`` is refused with a nominal c0 = 0 (see `regression_for`).
DAMPING_NEEDS_C0 = (
    "[estimator] unknown: damping cannot be estimated when the nominal damping c0 is 0 (the "
    'basis term -(c0/m0) v vanishes); estimate unknown = ["stiffness"] or give a nominal '
    "c_ns_m > 0"
)


def damping_is_estimable(nominal: ReducedModel, unknown: Sequence[str]) -> bool:
    """False when damping is among ``unknown`` but the nominal c0 is 0 (its regressor is 0)."""
    return not ("damping" in tuple(unknown) and nominal.c_ns_m == 0.0)


def regression_for(nominal: ReducedModel, unknown: Sequence[str]) -> Regression:
    """The regression for a nominal model and a list of unknowns (see the module docstring).

    Parameters
    ----------
    nominal : ReducedModel
        The nominal single-DOF model (k0, m0, c0).
    unknown : sequence of str
        ``"stiffness"`` and/or ``"damping"``, in the order of theta.

    Returns
    -------
    Regression
        The basis a = theta^T sigma + kappa, with sigma = bx x + bv v and kappa = kx x + kv v.

    Raises
    ------
    SettingsError
        Damping is unknown but the nominal damping c0 is 0: its basis term -(c0/m0) v is
        identically zero, so theta_c would never be excited (the history stack could never
        reach full rank). Estimate stiffness only, or give a non-zero nominal c0.
    """
    unknown = tuple(unknown)
    if not damping_is_estimable(nominal, unknown):
        raise SettingsError(f"estimator settings: {DAMPING_NEEDS_C0}")
    k_over_m = nominal.k_n_m / nominal.m_kg
    c_over_m = nominal.c_ns_m / nominal.m_kg
    p = len(unknown)
    bx = np.zeros(p)
    bv = np.zeros(p)
    kx = -k_over_m
    kv = -c_over_m
    for i, name in enumerate(unknown):
        if name == "stiffness":
            bx[i] = -k_over_m
            kx = 0.0
        elif name == "damping":
            bv[i] = -c_over_m
            kv = 0.0
        else:
            raise ValueError(f"unknown parameter {name!r}")
    bx.setflags(write=False)
    bv.setflags(write=False)
    return Regression(unknown, nominal.k_n_m, nominal.m_kg, nominal.c_ns_m, bx, bv, kx, kv)
