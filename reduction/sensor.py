"""The single-DOF model at the sensor (m = p = 1): the estimator's nominal model.

With the first mass-normalised mode phi_1 and its deflection phi_s at the sensor,
SEREP with m = p = 1 gives T = phi_1 / phi_s and

    k = lambda_1 / phi_s^2,   m = 1 / phi_s^2,   c = alpha lambda_1 / phi_s^2   (C = alpha K)

(the paper's Eq. 11), so f = sqrt(k / m) / (2 pi) is the first natural frequency of the full model.
"""

from __future__ import annotations

from fem import BeamModel, apply_pin, assemble_beam, solve_modes
from fem.rig import Rig
from reduction.errors import ReductionError
from reduction.model import ReducedModel
from reduction.serep import modal_serep


def reduce_at_sensor(
    rig: Rig,
    pin_position_m: float | None,
    model: BeamModel | None = None,
    sensor_position_m: float | None = None,
) -> ReducedModel:
    """Single-DOF SEREP model (k, m, c) at the sensor's translational DOF.

    Parameters
    ----------
    rig
        The rig; its mesh, pin stiffness and damping are used.
    pin_position_m
        Pin position from the clamp (None: no pin).
    model
        An already assembled beam of this rig, to avoid re-assembling in loops.
    sensor_position_m
        Override of the rig's sensor position. It may fall inside an element.

    Raises
    ------
    ReductionError
        The first mode has (almost) no deflection at the sensor, e.g. the pin sits on the sensor.
    """
    model = model or assemble_beam(rig)
    system = apply_pin(model, pin_position_m)
    modes = solve_modes(system, 1)
    sensor = rig.sensor.position_m if sensor_position_m is None else float(sensor_position_m)
    try:
        reduced = modal_serep(modes.eigenvalues, modes.free_shapes, model.probe_rows(sensor))
    except ReductionError:
        raise ReductionError(
            f"{rig.source}: the first mode has no deflection at the sensor (x = {sensor} m) with "
            f"the pin at {pin_position_m} m; a sensor on the pin or on a node of the mode cannot "
            "be a SEREP master"
        ) from None
    k = float(reduced.stiffness[0, 0])
    m = float(reduced.mass[0, 0])
    alpha = rig.damping.stiffness_proportional_s
    return ReducedModel(
        k_n_m=k,
        m_kg=m,
        c_ns_m=alpha * k,
        sensor_position_m=sensor,
        pin_position_m=pin_position_m,
        provenance={
            "method": "SEREP m=p=1 at the sensor translational DOF",
            "rig": rig.name,
            "rig_source": rig.source,
            "elements": model.basis.mesh.t.shape[1],
            "pin_stiffness_n_m": "rigid" if rig.pin.rigid else rig.pin.stiffness_n_m,
            "damping_alpha_s": alpha,
        },
    )
