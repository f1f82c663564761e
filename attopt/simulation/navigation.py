"""Navigation in the loop: perfect knowledge, or gyro + attitude sensors + MEKF.

:class:`TruthNavigation` returns the true state (and the true field in B for magnetic laws).
:class:`MEKFNavigation` flies the sensors of :mod:`attopt.sensors` sample by sample on the true
state: at every gyro sample the MEKF (:class:`attopt.estimation.mekf.MEKF`) is propagated with
the measured rate, then every sensor due at that instant updates it (a quaternion sensor with
its covariance, a direction sensor with its ``u_B``, ``ref_N``, ``sigma_rad``); invalid samples
and samples inside an outage window are missing measurements. The gyro is an integrating one
(its sample at ``t_k`` is the mean body rate over the preceding gyro period); the rate estimate
is the gyro sample minus the estimated bias. The magnetometer's last valid sample is the field
measurement handed to magnetic controllers.

Epochs: the filter's epoch is its last gyro sample. When the gyro is slower than the loop, the
estimate handed out at a loop tick between two gyro samples is the filter's state extrapolated
to the tick with the last bias-corrected rate and the slope ``a`` of the last two gyro samples
(each the mean rate over its interval), ``q(t) = q_k (x) exp((omega_k - b_k) tau + a c)``,
``tau = t - t_k``, ``c = tau^2/2 + tau dt/2``, and its attitude covariance likewise
(``P_aa - tau (P_ab + P_ba) + tau^2 P_bb`` plus the gyro's angle random walk over ``tau`` and
the slope's noise ``2 sigma_v^2 c^2 / dt^3``), so the estimate and its sigma refer to the control epoch
(handing out the state of the last gyro sample made the error, during a slew, ~90 times the
filter's sigma with a 2 Hz gyro in a 10 Hz loop; ``tests/test_simulation_scenarios.py``).

Faults: ``outages`` (sensor name -> list of ``(start_s, end_s)``) and ``bias_jumps`` (list of
``(t_s, delta_B rad/s)``, added to the gyro output from ``t_s`` on, i.e. a step in the true bias).
"""
from __future__ import annotations

import numpy as np

from attopt.dynamics.quaternion import quat_conj, quat_mul, quat_rotate_to_body
from attopt.sensors.base import rotvec_from_quat, small_rotation_quat
from attopt.simulation.controllers import Estimate

__all__ = ["TruthNavigation", "MEKFNavigation"]


def _actuator_states(plant, x):
    return {b.name: x[plant.x_layout[b.name]].copy() for b in plant.x_layout.blocks[2:]}


class TruthNavigation:
    """Perfect navigation: the estimate is the truth."""

    kind = "truth"

    def __init__(self, plant, environment=None):
        self.plant = plant
        self.environment = environment
        self.stats = {}

    def estimate(self, t_s, x, env_now) -> Estimate:
        xl = self.plant.x_layout
        q, w = x[xl["q_BN"]], x[xl["omega_B"]]
        B_N = None if env_now is None else env_now.B_N
        B = None if B_N is None else quat_rotate_to_body(q, np.asarray(B_N))
        return Estimate(t_s, q.copy(), w.copy(), _actuator_states(self.plant, x), B, x.copy())

    def sigma_att_rad(self):
        return np.zeros(3)


class MEKFNavigation:
    """Gyro + sensors + MEKF (see the module docstring). ``sensors``: name -> sensor with
    ``measure(t, q, omega, env, rng)`` and ``rate_hz``; ``loop_rate_hz`` the loop's rate (every
    sensor rate must divide it; checked by the loader)."""

    kind = "mekf"

    def __init__(self, plant, gyro_spec, sensors: dict, mekf_config, q0_est, rng, *,
                 loop_rate_hz: float, outages=None, bias_jumps=()):
        from attopt.estimation.mekf import MEKF
        from attopt.sensors.gyro import Gyro
        self.plant = plant
        self.gyro = Gyro(gyro_spec, bias0_S=gyro_spec.bias0_rad_s)
        self.gyro_every = int(round(loop_rate_hz / gyro_spec.rate_hz))
        self.sensors = dict(sensors)
        self.every = {n: int(round(loop_rate_hz / s.rate_hz)) for n, s in self.sensors.items()}
        self.mekf = MEKF(mekf_config, q0_est)
        self.rng = rng
        self.outages = outages or {}
        self.bias_jumps = list(bias_jumps)
        self.dt_gyro = 1.0 / gyro_spec.rate_hz
        self._w = np.zeros(3)
        self._B = None
        self._tick = 0
        self._q_prev = None
        self._t_gyro = 0.0
        self._a = np.zeros(3)
        self._w_ok = False
        self._sigma = None
        self.stats = {n: {"samples": 0, "valid": 0, "in_outage": 0} for n in self.sensors}

    def _in_outage(self, name, t):
        return any(a <= t < b for a, b in self.outages.get(name, ()))

    def true_bias_B(self, t_s):
        b = self.gyro.bias_S
        b = np.zeros(3) if b is None else b
        for tj, d in self.bias_jumps:
            if t_s >= tj:
                b = b + d
        return b

    def estimate(self, t_s, x, env_now) -> Estimate:
        xl = self.plant.x_layout
        q, w = x[xl["q_BN"]], x[xl["omega_B"]]
        k = self._tick
        self._tick += 1
        self._sigma = None
        if k % self.gyro_every == 0:
            self._t_gyro = t_s
            # an integrating gyro: the sample at t_k is the mean body rate over
            # (t_k-1, t_k] (the attitude increment over the interval / dt), which is what the
            # MEKF's propagation assumes; the instantaneous rate at t_k would put the
            # angular acceleration times dt/2 into the bias estimate during a slew
            if self._q_prev is None:
                w_mean = w
            else:
                w_mean = rotvec_from_quat(quat_mul(quat_conj(self._q_prev), q)) / self.dt_gyro
            self._q_prev = q.copy()
            m = self.gyro.measure(t_s if t_s > 0 else 1e-9, q, w_mean, None, self.rng)
            wm = np.asarray(m.value, dtype=float)
            for tj, d in self.bias_jumps:
                if t_s >= tj:
                    wm = wm + d
            if k > 0:
                self.mekf.propagate(wm if bool(m.valid) else None, self.dt_gyro)
            if bool(m.valid):
                # slope of the measured rate between the last two samples (for the estimate
                # between gyro samples; noise 2 sigma_v^2 / dt^3 per axis)
                self._a = (wm - self._w) / self.dt_gyro if self._w_ok else np.zeros(3)
                self._w, self._w_ok = wm, True
            for name, s in self.sensors.items():
                if k % self.every[name]:
                    continue
                st = self.stats[name]
                st["samples"] += 1
                if self._in_outage(name, t_s):
                    st["in_outage"] += 1
                    continue
                meas = s.measure(t_s, q, w, env_now.snapshot(), self.rng)
                if not bool(np.all(meas.valid)):
                    continue
                st["valid"] += 1
                if getattr(meas, "cov_B", None) is not None and np.size(meas.value) == 4:
                    self.mekf.update_quaternion(np.asarray(meas.value), R_B=np.asarray(meas.cov_B),
                                                sensor=name)
                elif all(getattr(meas, k, None) is not None
                         for k in ("u_B", "ref_N", "sigma_rad")):
                    if name == "magnetometer":
                        self._B = np.asarray(meas.value, dtype=float)
                    self.mekf.update_vector(np.asarray(meas.u_B), np.asarray(meas.ref_N),
                                            float(np.max(meas.sigma_rad)), sensor=name)
                # scalar, binary and code outputs are counted, not filtered
        h = _actuator_states(self.plant, x)
        qe = self.mekf.q_BN
        we = self._w - self.mekf.bias_B
        tau = t_s - self._t_gyro
        if tau > 0:                     # between gyro samples: extrapolate to the loop epoch
            dt = self.dt_gyro
            c = tau * tau / 2 + tau * dt / 2      # the rate's slope acts over (t_k - dt/2, t]
            qe = quat_mul(qe, small_rotation_quat(we * tau + self._a * c))
            we = we + self._a * (tau + dt / 2)
            P = self.mekf.P
            sv2 = self.mekf.config.sigma_arw_rad_sqrt_s ** 2
            su2 = self.mekf.config.sigma_rrw_rad_s_sqrt_s ** 2
            Pa = (P[:3, :3] - tau * (P[:3, 3:] + P[3:, :3]) + tau ** 2 * P[3:, 3:]
                  + (sv2 * tau + su2 * tau ** 3 / 3 + 2 * sv2 / dt ** 3 * c * c) * np.eye(3))
            self._sigma = np.sqrt(np.diag(Pa))
        xe = x.copy()
        xe[xl["q_BN"]] = qe
        xe[xl["omega_B"]] = we
        return Estimate(t_s, qe, we, h, self._B, xe)

    def sigma_att_rad(self):
        """1-sigma attitude uncertainty per body axis (rad) at the epoch of the last estimate."""
        if self._sigma is not None:
            return self._sigma
        return np.asarray(self.mekf.sigma_att_rad)
