"""The MEKF of :mod:`attopt.estimation.mekf` as C (``csrc/mekf.c``), driven from Python.

:class:`CMEKF` has the Python filter's interface (``propagate``, ``update_vector``,
``update_quaternion``, ``q_BN``, ``bias_B``, ``P``, ``stats``) and runs the C code through
:mod:`ctypes`, so the two implementations can be compared call by call. Errors of the C code
(status < 0) become the same exceptions as in Python (``SpecError`` for bad input,
``NonFiniteError`` when a step would go non-finite; the state is left unchanged).
"""
from __future__ import annotations

import ctypes

import numpy as np

from attopt.codegen.build import CSRC, compile_library
from attopt.errors import NonFiniteError, SpecError
from attopt.estimation.mekf import MEKFConfig, SensorStats, UpdateResult

__all__ = ["CMEKF", "mekf_gates", "STATUS_NAMES"]

#: C status code -> the Python filter's status string
STATUS_NAMES = {0: "accepted", 1: "rejected", 2: "missing", 3: "reset", 4: "accepted"}


def mekf_gates(config: MEKFConfig) -> tuple[float, float, float]:
    """Chi-square gates for 1, 2, 3 degrees of freedom, as the Python filter computes them."""
    from scipy.stats import chi2
    return tuple(float(chi2.ppf(config.gate_probability, d)) for d in (1, 2, 3))


def _types(real):
    class Config(ctypes.Structure):
        _fields_ = [("sigma_arw", real), ("sigma_rrw", real), ("sigma0_att", real),
                    ("gate", real * 3), ("gating", ctypes.c_int),
                    ("reset_after_rejections", ctypes.c_int), ("underweighting", real),
                    ("underweighting_ratio", real)]

    class Stats(ctypes.Structure):
        _fields_ = [(k, ctypes.c_int) for k in ("accepted", "rejected", "missing", "resets",
                                                "consecutive_rejected")]

    class State(ctypes.Structure):
        _fields_ = [("q", real * 4), ("bias", real * 3), ("P", real * 36),
                    ("last_gyro", real * 3), ("have_last_gyro", ctypes.c_int),
                    ("gyro_missing", ctypes.c_int), ("t_s", real)]

    return Config, Stats, State


_LIBS: dict = {}


def _lib(float32):
    if float32 not in _LIBS:
        so = compile_library([CSRC / "mekf.c"], name="mekf_f" if float32 else "mekf_d",
                             float32=float32)
        _LIBS[float32] = ctypes.CDLL(str(so))
    return _LIBS[float32]


class CMEKF:
    """The C MEKF with the Python filter's interface (see :class:`attopt.estimation.MEKF`).

    Parameters: ``config``, ``q0_BN`` (scalar last), ``bias0_B`` (rad/s), ``P0`` (6 x 6), and
    ``float32`` for the single-precision build.
    """

    def __init__(self, config: MEKFConfig, q0_BN, bias0_B=None, P0=None, *,
                 float32: bool = False):
        from attopt.estimation.mekf import MEKF
        ref = MEKF(config, q0_BN, bias0_B, P0)     # same validation as the Python filter
        self.config = config
        self._real = ctypes.c_float if float32 else ctypes.c_double
        self._np = np.float32 if float32 else np.float64
        self._lib = _lib(float32)
        Config, Stats, State = _types(self._real)
        self._Stats = Stats
        self._c = Config(sigma_arw=config.sigma_arw_rad_sqrt_s,
                         sigma_rrw=config.sigma_rrw_rad_s_sqrt_s,
                         sigma0_att=config.sigma0_att_rad,
                         gate=(self._real * 3)(*mekf_gates(config)), gating=int(config.gating),
                         reset_after_rejections=config.reset_after_rejections,
                         underweighting=config.underweighting,
                         underweighting_ratio=config.underweighting_ratio)
        self._s = State()
        self._s.q[:] = ref.q_BN.tolist()
        self._s.bias[:] = ref.bias_B.tolist()
        self._s.P[:] = ref.P.ravel().tolist()
        self._stats: dict[str, Stats] = {}
        self._arr3 = self._real * 3
        self._arr4 = self._real * 4
        self._arr9 = self._real * 9

    @property
    def q_BN(self) -> np.ndarray:
        return np.array(self._s.q[:])

    @property
    def bias_B(self) -> np.ndarray:
        return np.array(self._s.bias[:])

    @property
    def P(self) -> np.ndarray:
        return np.array(self._s.P[:]).reshape(6, 6)

    @property
    def gyro_missing(self) -> int:
        return int(self._s.gyro_missing)

    @property
    def t_s(self) -> float:
        return float(self._s.t_s)

    @property
    def stats(self) -> dict:
        return {k: SensorStats(v.accepted, v.rejected, v.missing, v.resets,
                               v.consecutive_rejected) for k, v in self._stats.items()}

    def _st(self, sensor):
        st = self._stats.get(sensor)
        if st is None:
            st = self._stats[sensor] = self._Stats()
        return st

    def _vec(self, v, n):
        if v is None:
            return None
        a = np.asarray(v, dtype=float).ravel()
        if a.size != n:
            from attopt.errors import DimensionError
            raise DimensionError(f"expected {n} components, got {a.size}")
        return (self._real * n)(*a.tolist())

    def _check(self, rc, what):
        if rc == -1:
            raise SpecError(f"{what}: invalid input (C status -1)", field=what)
        if rc == -2:
            raise NonFiniteError(f"{what}: the step would make the state non-finite; state left "
                                 "unchanged")
        return rc

    def propagate(self, omega_meas_B, dt_s: float) -> None:
        """Propagate over ``dt_s`` (s) with one gyro sample (rad/s, body; None/NaN: missing)."""
        w = self._vec(omega_meas_B, 3)
        self._check(self._lib.mekf_propagate(ctypes.byref(self._s), ctypes.byref(self._c), w,
                                             self._real(dt_s)), "dt_s")

    def update_vector(self, b_B, r_N, sigma_rad: float, *, sensor: str = "vector"):
        """Update with a measured direction (see the Python filter)."""
        nis = self._real(0.0)
        y = (self._real * 2)()
        rc = self._check(self._lib.mekf_update_vector(
            ctypes.byref(self._s), ctypes.byref(self._c), ctypes.byref(self._st(sensor)),
            self._vec(b_B, 3), self._vec(r_N, 3), self._real(sigma_rad), ctypes.byref(nis), y),
            "update_vector")
        return UpdateResult(STATUS_NAMES[rc], float(nis.value), np.array(y[:]))

    def update_quaternion(self, q_meas_BN, sigma_rad=None, *, R_B=None,
                          sensor: str = "star_tracker"):
        """Update with an attitude measurement, per-axis ``sigma_rad`` or full ``R_B``."""
        if R_B is None:
            if sigma_rad is None:
                raise SpecError("give sigma_rad or R_B", field="sigma_rad")
            s = np.broadcast_to(np.asarray(sigma_rad, float), (3,))
            R_B = np.diag(s * s)
        nis = self._real(0.0)
        y = (self._real * 3)()
        rc = self._check(self._lib.mekf_update_quaternion(
            ctypes.byref(self._s), ctypes.byref(self._c), ctypes.byref(self._st(sensor)),
            self._vec(q_meas_BN, 4), self._vec(R_B, 9), ctypes.byref(nis), y),
            "update_quaternion")
        return UpdateResult(STATUS_NAMES[rc], float(nis.value), np.array(y[:]))
