"""Three-axis magnetometer (fluxgate / magnetoresistive), with the shared field model.

The field comes from the environment snapshot (``env.B_N``, computed by the same model the
magnetorquers use, :mod:`attopt.environment.magnetic_field`). Sensor frame ``S``: the three
sensing axes.

Measurement model (in ``S``, tesla)::

    B_S = (I + diag(scale_factor) + cross_coupling) A_SB_true A_BN B_N + bias_T + noise
    noise ~ N(0, sigma_T^2 I),   then quantised to lsb_T and limited to +-range_T

and the output is reported in ``B`` with the nominal mounting, ``value = A_SB^T B_S``. The
measurement is invalid when any axis saturates or the field is below ``min_field_T`` (direction
undefined).

"The notes": F. Bernelli Zazzera, "Spacecraft Attitude Dynamics and Control", course notes, part
2: attitude sensors and actuators, attitude determination (Politecnico di Milano), section
"Magnetic field sensor" (p. 17); see docs/references.md.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from attopt.dynamics.quaternion import quat_rotate_to_body
from attopt.sensors.base import (Measurement, MeasurementKind, Mounting, check_nonneg, check_positive, check_vector, prepare_inputs,
                                 quantise, readonly, saturate, check_scale_and_coupling)
from attopt.errors import SpecError

__all__ = ["Magnetometer"]


@dataclass(frozen=True, slots=True, eq=False)
class Magnetometer:
    """Three-axis magnetometer.

    Attributes
    ----------
    mounting : Mounting
        Sensor axes in ``B`` (nominal DCM and misalignment).
    sigma_T : float
        White-noise standard deviation per axis (T), e.g. 100e-9.
    bias_T : array (3,)
        Constant bias per sensor axis (T), e.g. residual spacecraft field.
    scale_factor : array (3,)
        Scale-factor errors per axis (dimensionless, 1e-3 = 1000 ppm).
    cross_coupling : array (3, 3)
        Non-orthogonality / cross-axis sensitivity (dimensionless, zero diagonal).
    lsb_T : float
        Quantisation step (T), 0 for none.
    range_T : float
        Full-scale range per axis (T); beyond it the axis saturates and the sample is invalid.
    min_field_T : float
        Below this field magnitude the direction is meaningless and the sample is invalid.
    rate_hz : float
        Sample rate (Hz).
    reference_field : object with ``field_N(r_N, t)``, optional
        On-board field model used for ``ref_N`` (e.g. a dipole while the environment's truth is
        the IGRF): the model error the notes warn about. None: the environment's own field.
    """

    mounting: Mounting = field(default_factory=Mounting)
    sigma_T: float = 100e-9
    bias_T: np.ndarray = (0.0, 0.0, 0.0)
    scale_factor: np.ndarray = (0.0, 0.0, 0.0)
    cross_coupling: np.ndarray = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    lsb_T: float = 0.0
    range_T: float = 100e-6
    min_field_T: float = 1e-7
    rate_hz: float = 10.0
    reference_field: object = None

    def __post_init__(self):
        if not isinstance(self.mounting, Mounting):
            raise SpecError("must be a Mounting", field="mounting")
        check_nonneg(self.sigma_T, "sigma_T")
        check_nonneg(self.lsb_T, "lsb_T")
        check_positive(self.range_T, "range_T")
        check_nonneg(self.min_field_T, "min_field_T")
        check_positive(self.rate_hz, "rate_hz")
        object.__setattr__(self, "bias_T", readonly(check_vector(self.bias_T, 3, "bias_T")))
        check_scale_and_coupling(self)
        if self.reference_field is not None and not callable(
                getattr(self.reference_field, "field_N", None)):
            raise SpecError("must provide field_N(r_N, t)", field="reference_field")

    @property
    def gain_matrix(self) -> np.ndarray:
        """``I + diag(scale_factor) + cross_coupling`` (in ``S``)."""
        return np.eye(3) + np.diag(self.scale_factor) + self.cross_coupling

    def measure(self, t_s, q_BN, omega_B, env, rng: np.random.Generator) -> Measurement:
        """Field measurement at time(s) ``t_s``.

        Returns
        -------
        Measurement
            ``kind=FIELD``; ``value``: measured field in ``B`` (T); ``u_B``: its direction;
            ``ref_N``: field direction in ``N`` of the reference model (``reference_field``,
            else the environment's); ``sigma_rad``: direction error 1-sigma,
            ``sigma_T / |B|``; ``aux["B_S"]``: raw output in ``S`` (T).
        """
        t, q, _ = prepare_inputs(t_s, q_BN, omega_B, env)
        B_B = quat_rotate_to_body(q, env.B_N)
        B_S = np.einsum("ij,...j->...i", self.gain_matrix @ self.mounting.A_SB_true, B_B)
        B_S = B_S + self.bias_T + self.sigma_T * rng.standard_normal(B_S.shape)
        B_S, sat = saturate(quantise(B_S, self.lsb_T), self.range_T)
        Bm = np.linalg.norm(env.B_N, axis=-1)
        valid = ~np.any(sat, axis=-1) & (Bm >= self.min_field_T)
        value = self.mounting.to_body(B_S)
        nv = np.linalg.norm(value, axis=-1, keepdims=True)
        u = value / np.where(nv > 0, nv, 1.0)
        B_ref = (env.B_N if self.reference_field is None
                 else np.asarray(self.reference_field.field_N(env.r_N, env.t), dtype=float))
        Br = np.linalg.norm(B_ref, axis=-1)
        valid = valid & (Br >= self.min_field_T)
        return Measurement(t=t, value=value, valid=valid, kind=MeasurementKind.FIELD, u_B=u,
                           ref_N=B_ref / np.where(Br > 0, Br, 1.0)[..., None],
                           sigma_rad=self.sigma_T / np.maximum(Bm, self.min_field_T),
                           aux={"B_S": B_S})
