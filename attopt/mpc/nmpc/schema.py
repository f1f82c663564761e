"""YAML schema of NMPC controller files (pydantic, strict), documented in ``docs/nmpc-schema.md``.

Keys carry their unit (``dt_s``, ``max_rate_deg_s`` / ``max_rate_rad_s``, ``half_angle_deg``,
``rate_gain_1_s``); unknown keys are refused with a suggestion, and every error is a
:class:`~attopt.errors.SpecError` naming the file and the key path
(:func:`attopt.problem.loader.validate_file_model`).
"""
from __future__ import annotations

import math
from typing import Annotated, Dict, List, Literal, Optional, Union

from pydantic import ConfigDict, Field, model_validator

from attopt.errors import SpecError
from attopt.schema_base import StrictModel

__all__ = ["NMPCFile", "spec_from_dict"]

Vec3 = Annotated[List[float], Field(min_length=3, max_length=3)]
PosFloat = Annotated[float, Field(gt=0)]
PosVec3 = Annotated[List[PosFloat], Field(min_length=3, max_length=3)]


class _Strict(StrictModel):
    """The project's strict base: unknown keys refused, every number finite and in range."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


class HorizonModel(_Strict):
    """``horizon``: N intervals of ``dt_s`` seconds, RK4 substeps per interval."""

    intervals: int = Field(20, ge=1)
    dt_s: float = Field(0.5, gt=0)
    rk4_substeps: int = Field(1, ge=1)


WeightValue = Union[float, List[float]]


class WeightsModel(_Strict):
    """``weights`` on squared SI residuals (see ``NMPCSpec``)."""

    attitude: float = Field(100.0, ge=0)
    rate: float = Field(10.0, ge=0)
    input: float = Field(1.0, ge=0)
    terminal_attitude: float = Field(1000.0, ge=0)
    terminal_rate: float = Field(100.0, ge=0)
    states: Dict[str, WeightValue] = {}
    terminal_states: Dict[str, WeightValue] = {}


class SolverModel(_Strict):
    """``solver``: method, QP backend, caps and tolerances."""

    type: Literal["rti", "sqp_gauss_newton", "sqp_exact", "sqpmethod_gauss_newton",
                  "ipopt"] = "rti"
    qp_backend: Literal["auto", "c", "daqp", "qpsolvers", "hpipm", "osqp"] = "auto"
    max_iterations: int = Field(50, ge=1)
    tolerance: float = Field(1e-8, gt=0)
    qp_max_iterations: int = Field(1000, ge=1)
    compiled: bool = True


class KeepOutModel(_Strict):
    """One soft keep-out cone (boresight in B, direction in N)."""

    boresight_B: Vec3 = Field(min_length=3, max_length=3)
    direction_N: Vec3 = Field(min_length=3, max_length=3)
    half_angle_deg: float = Field(gt=0, lt=180)
    margin_deg: float = Field(0.0, ge=0)
    name: Optional[str] = None


class ConstraintsModel(_Strict):
    """``constraints`` beyond the plant's own bounds."""

    max_rate_deg_s: Optional[Union[PosFloat, PosVec3]] = None
    max_rate_rad_s: Optional[Union[PosFloat, PosVec3]] = None
    keep_out: List[KeepOutModel] = []
    cmg_min_singularity: Optional[float] = Field(None, ge=0)

    @model_validator(mode="after")
    def _one_rate(self):
        if self.max_rate_deg_s is not None and self.max_rate_rad_s is not None:
            raise ValueError("give only one of max_rate_deg_s, max_rate_rad_s")
        return self


class SoftModel(_Strict):
    """``soft_constraints``: exact L1 penalty and the small quadratic term on the slacks."""

    penalty: float = Field(1e4, gt=0)
    quadratic: float = Field(1e-2, gt=0)


class FallbackModel(_Strict):
    """``fallback``: the safe rate-damping law and the shifted-plan budget."""

    rate_gain_1_s: float = Field(0.2, gt=0)
    max_shifted_steps: int = Field(5, ge=0)


class NMPCFile(_Strict):
    """An NMPC controller file (``docs/nmpc-schema.md``)."""

    name: Optional[str] = None
    description: Optional[str] = None
    horizon: HorizonModel = HorizonModel()
    weights: WeightsModel = WeightsModel()
    solver: SolverModel = SolverModel()
    constraints: ConstraintsModel = ConstraintsModel()
    soft_constraints: SoftModel = SoftModel()
    fallback: FallbackModel = FallbackModel()
    quaternion_tolerance: float = Field(1e-3, gt=0)


def _rate(c: ConstraintsModel):
    if c.max_rate_deg_s is not None:
        v = c.max_rate_deg_s
        return [math.radians(x) for x in v] if isinstance(v, list) else math.radians(v)
    return c.max_rate_rad_s


def spec_from_dict(data, source: str = "<dict>"):
    """:class:`~attopt.mpc.nmpc.spec.NMPCSpec` from a parsed controller file."""
    from attopt.mpc.nmpc.spec import (FallbackLaw, KeepOutCone, NMPCSolver, NMPCSpec,
                                      NMPCWeights, QPBackend)
    from attopt.problem.loader import validate_file_model
    m = validate_file_model(NMPCFile, data, source)
    w = m.weights
    cones = []
    for i, c in enumerate(m.constraints.keep_out):
        try:
            cones.append(KeepOutCone(c.boresight_B, c.direction_N,
                                     math.radians(c.half_angle_deg), math.radians(c.margin_deg),
                                     c.name or f"keep_out[{i}]"))
        except SpecError as err:  # named by the key the file wrote (degrees)
            f = (err.field or "").replace("_rad", "_deg")
            raise SpecError(err.message.replace("half angle", "half_angle_deg"),
                            field=f"constraints.keep_out[{i}].{f}" if f else
                            f"constraints.keep_out[{i}]", source=source) from None
    cones = tuple(cones)
    try:
        return NMPCSpec(
            horizon_intervals=m.horizon.intervals, dt_s=m.horizon.dt_s,
            rk4_substeps=m.horizon.rk4_substeps,
            weights=NMPCWeights(w.attitude, w.rate, w.input, w.terminal_attitude,
                                w.terminal_rate, dict(w.states), dict(w.terminal_states)),
            solver=NMPCSolver(m.solver.type), qp_backend=QPBackend(m.solver.qp_backend),
            max_iterations=m.solver.max_iterations, tolerance=m.solver.tolerance,
            qp_max_iterations=m.solver.qp_max_iterations,
            soft_penalty=m.soft_constraints.penalty, soft_quadratic=m.soft_constraints.quadratic,
            max_rate_rad_s=_rate(m.constraints), keep_out=cones,
            cmg_min_singularity=m.constraints.cmg_min_singularity,
            fallback=FallbackLaw(m.fallback.rate_gain_1_s, m.fallback.max_shifted_steps),
            quaternion_tolerance=m.quaternion_tolerance, compiled=m.solver.compiled)
    except SpecError as err:
        if err.field == "max_rate_rad_s":   # the key the file wrote
            key = "max_rate_deg_s" if m.constraints.max_rate_deg_s is not None else err.field
            raise SpecError(err.message, field=f"constraints.{key}", source=source) from None
        raise err.located(source=source) from None
