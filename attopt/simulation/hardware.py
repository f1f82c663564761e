"""Actuators as hardware: what happens between a command and the plant input.

Per actuator set (one plant part), in this order, once per loop period:

1. **delay** of ``delay_samples`` loop periods (a FIFO; zero until it fills);
2. **quantisation** of the command to ``lsb`` (its input unit, round to nearest);
3. **failure**: a failed actuator (``fail(index, t)``) delivers nothing from its failure time on
   (a failed wheel's motor torque is 0; its friction still acts);
4. **saturation**: the plant's input box bounds, and for wheels the motor's torque-speed line at
   the true wheel speed (:meth:`WheelArraySpec.saturate`) and the momentum limit (no torque
   that drives ``|h_w|`` further beyond ``max_momentum_Nms``);
5. **zero-order hold** over the period, or for thrusters on/off **modulation** at the truth
   sub-step resolution: ``pwm`` (:func:`attopt.actuators.thrusters.pwm_on_times` with the
   minimum impulse bit) or ``pwpf`` (the :class:`~attopt.actuators.thrusters.PWPFModulator`
   filter and Schmitt trigger, its state carried across periods).

The output is the plant input per truth sub-step (n_u x substeps).
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from attopt.errors import SpecError

__all__ = ["ActuatorHardware", "HardwareChain"]


@dataclass
class ActuatorHardware:
    """Hardware model of one actuator set (part ``name``, input block ``block``).

    Attributes
    ----------
    name, block : part name and its input-block name (``tau_w``, ``m``, ``F``, ...)
    spec : the actuator spec (``WheelArraySpec``, ``ThrusterArraySpec``, ...)
    lower, upper : input box bounds (input unit)
    delay_samples : command delay in loop periods (>= 0)
    lsb : quantisation step (input unit, 0 = none; scalar or per actuator)
    modulation : ``"none"`` | ``"pwm"`` | ``"pwpf"`` (thrusters only)
    pwpf : the PWPF modulator parameters (``modulation == "pwpf"``)
    failures : actuator index -> failure time (s)
    """

    name: str
    block: str
    spec: object
    lower: np.ndarray
    upper: np.ndarray
    delay_samples: int = 0
    lsb: object = 0.0
    modulation: str = "none"
    pwpf: object = None
    failures: dict = field(default_factory=dict)

    def __post_init__(self):
        if int(self.delay_samples) != self.delay_samples or self.delay_samples < 0:
            raise SpecError(f"must be an integer >= 0, got {self.delay_samples!r}",
                            field="delay_samples")
        if self.modulation not in ("none", "pwm", "pwpf"):
            raise SpecError(f"must be none, pwm or pwpf, got {self.modulation!r}",
                            field="modulation")
        n = len(self.lower)
        self._fifo = deque([np.zeros(n)] * int(self.delay_samples))
        self._pwpf_f = np.zeros(n)
        self._pwpf_y = np.zeros(n)
        self.n_saturated = 0

    def failed_mask(self, t_s: float) -> np.ndarray:
        """True for the actuators failed at ``t_s`` (s)."""
        m = np.zeros(len(self.lower), dtype=bool)
        for i, tf in self.failures.items():
            if t_s >= tf:
                m[i] = True
        return m

    def apply(self, cmd, t_s: float, x_part, omega_B, dt_s: float, substeps: int) -> np.ndarray:
        """Inputs per sub-step (n x substeps) for command ``cmd`` issued at ``t_s`` (s);
        ``x_part`` the part's true states (e.g. ``h_w``), ``omega_B`` the true body rate."""
        u = np.asarray(cmd, dtype=float).copy()
        if self.delay_samples:
            self._fifo.append(u)
            u = self._fifo.popleft()
        lsb = np.asarray(self.lsb, dtype=float)
        if np.any(lsb > 0):
            lsb_b = np.broadcast_to(lsb, u.shape)
            q = lsb_b > 0
            u[q] = np.round(u[q] / lsb_b[q]) * lsb_b[q]
        u[self.failed_mask(t_s)] = 0.0
        raw = u.copy()
        u = np.clip(u, self.lower, self.upper)
        if self.block == "tau_w" and x_part is not None:
            spec = self.spec
            u = spec.saturate(u, x_part, omega_B)
            hmax = spec.max_momentum_Nms
            u = np.where((x_part >= hmax) & (u > 0) | (x_part <= -hmax) & (u < 0), 0.0, u)
        if np.any(np.abs(u - raw) > 1e-12 * (1 + np.abs(raw))):
            self.n_saturated += 1
        if self.modulation == "none":
            return np.repeat(u[:, None], substeps, axis=1)
        fmax = np.asarray(self.upper, dtype=float)
        h = dt_s / substeps
        if self.modulation == "pwm":
            from attopt.actuators.thrusters import pwm_on_times
            # the spec's minimum pulse MIB / F_max (s, per thruster; a property), 0 without one
            tmin = getattr(self.spec, "min_on_time_s", 0.0)
            ton = pwm_on_times(u, fmax, dt_s, tmin)
            # on for the first round(t_on / h) sub-steps: impulse quantised to the sub-step
            k = np.round(ton / h).astype(int)
            return fmax[:, None] * (np.arange(substeps)[None, :] < k[:, None])
        # PWPF, exact filter discretisation per sub-step, state carried across periods
        p = self.pwpf
        a = np.exp(-h / p.Tm)
        r = np.where(fmax > 0, u / fmax, 0.0)
        out = np.zeros((len(u), substeps))
        f, y = self._pwpf_f, self._pwpf_y
        for j in range(substeps):
            f = a * f + (1 - a) * p.Km * (r - y)
            y = np.where((y == 0.0) & (f > p.u_on), 1.0, np.where((y == 1.0) & (f < p.u_off),
                                                                 0.0, y))
            out[:, j] = y * fmax
        self._pwpf_f, self._pwpf_y = f, y
        return out


class HardwareChain:
    """All actuator sets of a plant: commands by input block -> plant inputs per sub-step."""

    def __init__(self, plant, hardware: dict):
        self.plant = plant
        self.items = []
        for part in plant.parts:
            for b in part.inputs:
                hw = hardware.get(part.name)
                if hw is None:
                    hw = ActuatorHardware(part.name, b.name, None, np.array(b.lower),
                                          np.array(b.upper))
                self.items.append((b.name, part, hw))

    def apply(self, commands: dict, t_s, x, dt_s, substeps) -> np.ndarray:
        """Plant input matrix (n_u x substeps) for ``commands`` (block -> values)."""
        xl, ul = self.plant.x_layout, self.plant.u_layout
        U = np.zeros((self.plant.n_u, substeps))
        w = x[xl["omega_B"]]
        for block, part, hw in self.items:
            n = ul[block].stop - ul[block].start
            cmd = commands.get(block, np.zeros(n))
            xs = x[xl[part.states[0].name]] if part.states else None
            U[ul[block]] = hw.apply(cmd, t_s, xs, w, dt_s, substeps)
        return U
