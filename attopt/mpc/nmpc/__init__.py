"""Nonlinear model-predictive attitude control over the symbolic :class:`~attopt.dynamics.plant.Plant`.

Modules: :mod:`.spec` (validated settings), :mod:`.schema` (YAML), :mod:`.reference`,
:mod:`.formulation` (symbolic OCP pieces), :mod:`.rti` (the real-time iteration, its exact maths),
:mod:`.qp` (QP engines / backends), :mod:`.nlp` (IPOPT / sqpmethod), :mod:`.fallback`,
:mod:`.result`, :mod:`.controller` (:class:`NMPC`), :mod:`.b2` (benchmark B2 plant and spec).
"""
from attopt.mpc.nmpc.controller import NMPC
from attopt.mpc.nmpc.qp import register_backend
from attopt.mpc.nmpc.reference import AttitudeReference, PointingReference, TrajectoryReference
from attopt.mpc.nmpc.result import Fallback, NMPCStep, StepStatus
from attopt.mpc.nmpc.spec import (FallbackLaw, KeepOutCone, NMPCSolver, NMPCSpec, NMPCWeights,
                                  QPBackend)

__all__ = ["NMPC", "NMPCSpec", "NMPCWeights", "NMPCSolver", "QPBackend", "KeepOutCone",
           "FallbackLaw", "AttitudeReference", "TrajectoryReference", "PointingReference",
           "NMPCStep", "StepStatus", "Fallback", "register_backend"]
