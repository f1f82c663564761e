"""YAML schema of campaign files (pydantic, strict: unknown keys are refused), documented in
``docs/campaign-schema.md``.

A campaign file names a nominal file (a slew problem, an estimation scenario or a closed-loop
scenario), the dispersions applied to that file's raw YAML document by dotted path before the
normal loader validates it, the campaign seed, the requirements checked on the results and the
outputs. Keys carry their unit: a dispersion's ``sigma``/``low``/``high``/``half_width`` are in the
unit of the field they disperse (whose key says it: ``max_torque_Nm``), ``*_fraction`` keys are
relative to the nominal value, angles are ``rms_deg``/``rms_rad``, times ``onset_low_s``.
"""
from __future__ import annotations

import difflib
from typing import Annotated, Any, Dict, List, Literal, Optional, Union

from pydantic import Field, ValidationError, model_validator

from attopt.errors import SpecError
from attopt.schema_base import Magnitude, StrictModel, excerpt

__all__ = ["CampaignFile", "DISTRIBUTION_MODELS", "validate_campaign_dict"]

_ANY_MAGNITUDE = Magnitude(0.0, 1e300)


def _numbers(v, what="value"):
    """A number or a (nested) list of numbers, else ValueError."""
    if isinstance(v, bool) or not (isinstance(v, (int, float, list))):
        raise ValueError(f"{what} must be a number or a list of numbers, got {v!r}")
    if isinstance(v, list):
        if not v:
            raise ValueError(f"{what} must not be an empty list")
        for x in v:
            _numbers(x, what)
    return v


def _one_of(values: dict, where: str, required: bool = True):
    given = [k for k, v in values.items() if v is not None]
    if len(given) > 1:
        raise ValueError(f"give only one of {', '.join(values)} in {where}, "
                         f"not {' and '.join(given)}")
    if required and not given:
        raise ValueError(f"{where} needs one of: {', '.join(values)}")
    return given[0] if given else None


Numbers = Annotated[Any, Field(json_schema_extra={"magnitude": (0.0, 1e300)})]


class _Dist(StrictModel):
    @model_validator(mode="after")
    def _numeric_fields(self):
        for name in ("sigma", "sigma_fraction", "low", "high", "half_width",
                     "half_width_fraction", "moments_sigma_fraction", "moments_sigma_kg_m2",
                     "moments_half_width_fraction", "moments_half_width_kg_m2"):
            v = getattr(self, name, None)
            if v is not None:
                _numbers(v, name)
        return self


class NormalModel(_Dist):
    """Gaussian about the nominal value: ``sigma`` in the field's unit or ``sigma_fraction`` of
    the nominal (a number, or one per element of a list-valued field)."""

    type: Literal["normal"]
    sigma: Optional[Numbers] = None
    sigma_fraction: Optional[Numbers] = None

    @model_validator(mode="after")
    def _check(self):
        _one_of({"sigma": self.sigma, "sigma_fraction": self.sigma_fraction}, "normal")
        return self


class UniformModel(_Dist):
    """Uniform: between ``low`` and ``high`` (absolute, field unit), or within ``half_width``
    (field unit) or ``half_width_fraction`` (of the nominal) of the nominal value."""

    type: Literal["uniform"]
    low: Optional[Numbers] = None
    high: Optional[Numbers] = None
    half_width: Optional[Numbers] = None
    half_width_fraction: Optional[Numbers] = None

    @model_validator(mode="after")
    def _check(self):
        if (self.low is None) != (self.high is None):
            raise ValueError("uniform needs both low and high")
        _one_of({"low/high": self.low, "half_width": self.half_width,
                 "half_width_fraction": self.half_width_fraction}, "uniform")
        return self


class TruncatedNormalModel(_Dist):
    """Gaussian about the nominal (``sigma`` or ``sigma_fraction``) cut at ``low``/``high``
    (absolute, field unit) and/or at ``truncate_sigmas`` standard deviations."""

    type: Literal["truncated_normal"]
    sigma: Optional[Numbers] = None
    sigma_fraction: Optional[Numbers] = None
    low: Optional[Numbers] = None
    high: Optional[Numbers] = None
    truncate_sigmas: Optional[Annotated[float, Field(gt=0)]] = None

    @model_validator(mode="after")
    def _check(self):
        _one_of({"sigma": self.sigma, "sigma_fraction": self.sigma_fraction}, "truncated_normal")
        if self.low is None and self.high is None and self.truncate_sigmas is None:
            raise ValueError("truncated_normal needs low and/or high, or truncate_sigmas")
        return self


class UniformIntegerModel(StrictModel):
    """A whole number drawn uniformly from ``low`` to ``high`` inclusive (integer fields)."""

    type: Literal["uniform_integer"]
    low: int
    high: int

    @model_validator(mode="after")
    def _check(self):
        if self.high < self.low:
            raise ValueError(f"high ({self.high}) must not be below low ({self.low})")
        return self


class RandomRotationModel(StrictModel):
    """A random rotation of RMS angle ``rms_deg`` / ``rms_rad`` (rotation vector Gaussian with
    ``rms / sqrt(3)`` per axis) applied to an attitude (``{quaternion: ...}``, ``{axis, angle_*}``
    or a 4-list), a direction (3-list) or each of a list of directions (``common: true``: one
    rotation for all of them, e.g. a whole mounting)."""

    type: Literal["random_rotation"]
    rms_deg: Optional[Annotated[float, Field(ge=0, le=180)]] = None
    rms_rad: Optional[Annotated[float, Field(ge=0, le=3.15)]] = None
    common: bool = False

    @model_validator(mode="after")
    def _check(self):
        _one_of({"rms_deg": self.rms_deg, "rms_rad": self.rms_rad}, "random_rotation")
        return self


class InertiaModel(_Dist):
    """A physical inertia: principal moments dispersed (normal ``moments_sigma_*`` or uniform
    ``moments_half_width_*``, a number or one per moment) and principal axes turned by a random
    rotation of RMS ``axes_rms_deg``; draws breaking positivity or the triangle inequality are
    redrawn."""

    type: Literal["inertia"]
    moments_sigma_fraction: Optional[Numbers] = None
    moments_sigma_kg_m2: Optional[Numbers] = None
    moments_half_width_fraction: Optional[Numbers] = None
    moments_half_width_kg_m2: Optional[Numbers] = None
    truncate_sigmas: Optional[Annotated[float, Field(gt=0)]] = None
    axes_rms_deg: Optional[Annotated[float, Field(ge=0, le=180)]] = None
    axes_rms_rad: Optional[Annotated[float, Field(ge=0, le=3.15)]] = None

    @model_validator(mode="after")
    def _check(self):
        moments = _one_of({"moments_sigma_fraction": self.moments_sigma_fraction,
                           "moments_sigma_kg_m2": self.moments_sigma_kg_m2,
                           "moments_half_width_fraction": self.moments_half_width_fraction,
                           "moments_half_width_kg_m2": self.moments_half_width_kg_m2},
                          "inertia", required=False)
        axes = _one_of({"axes_rms_deg": self.axes_rms_deg, "axes_rms_rad": self.axes_rms_rad},
                       "inertia", required=False)
        if moments is None and axes is None:
            raise ValueError("inertia needs a moments_* dispersion and/or axes_rms_deg")
        if self.truncate_sigmas is not None and moments not in ("moments_sigma_fraction",
                                                                "moments_sigma_kg_m2"):
            raise ValueError("truncate_sigmas goes with moments_sigma_fraction or "
                             "moments_sigma_kg_m2")
        return self


class FailureModel(StrictModel):
    """Bernoulli failure with ``probability`` per candidate, three ways to write it:

    * ``items`` alone: the field (a list, e.g. ``actuators[0].failed``) gets the failed items;
    * ``set_to``: the field takes this value when failed (onset time, if any, written to
      ``onset_field``, a dotted path of the nominal file);
    * ``append``: a mapping appended to the field (a list, e.g. a closed-loop scenario's
      ``faults``) per failure; with ``items`` one Bernoulli per item, written under
      ``item_key``; the onset time under ``onset_key``.

    ``onset_low_s``/``onset_high_s``: a uniform random onset time (s)."""

    type: Literal["failure"]
    probability: Annotated[float, Field(ge=0, le=1)]
    items: Optional[List[int]] = None
    set_to: Optional[Annotated[Any, Field(json_schema_extra={"magnitude": (0.0, 1e300)})]] = None
    append: Optional[Annotated[Dict[str, Any],
                               Field(json_schema_extra={"magnitude": (0.0, 1e300)})]] = None
    item_key: str = "index"
    onset_key: str = "time_s"
    onset_low_s: Optional[Annotated[float, Field(ge=0)]] = None
    onset_high_s: Optional[Annotated[float, Field(ge=0)]] = None
    onset_field: Optional[str] = None

    @model_validator(mode="after")
    def _check(self):
        if self.append is None:
            _one_of({"items": self.items, "set_to": self.set_to}, "failure")
        elif self.set_to is not None:
            raise ValueError("give append or set_to, not both")
        if (self.onset_low_s is None) != (self.onset_high_s is None):
            raise ValueError("a random onset needs both onset_low_s and onset_high_s")
        if self.onset_low_s is not None and self.onset_high_s < self.onset_low_s:
            raise ValueError("onset_high_s must not be below onset_low_s")
        if self.append is not None:
            if self.onset_field is not None:
                raise ValueError("with append the onset goes into the appended mapping "
                                 "(onset_key), not onset_field")
        elif (self.onset_low_s is None) != (self.onset_field is None):
            raise ValueError("onset_low_s/onset_high_s and onset_field go together (the onset "
                             "time is written to onset_field)")
        if self.items is not None and self.onset_field is not None and len(self.items) != 1:
            raise ValueError("a random onset goes with one candidate item, set_to or append")
        if self.items is not None and len(set(self.items)) != len(self.items):
            raise ValueError("items must be distinct")
        return self


DISTRIBUTION_MODELS = {"normal": NormalModel, "uniform": UniformModel,
                       "truncated_normal": TruncatedNormalModel,
                       "uniform_integer": UniformIntegerModel,
                       "random_rotation": RandomRotationModel, "inertia": InertiaModel,
                       "failure": FailureModel}

Distribution = Annotated[Union[NormalModel, UniformModel, TruncatedNormalModel,
                               UniformIntegerModel, RandomRotationModel, InertiaModel,
                               FailureModel], Field(discriminator="type")]


class RequirementModel(StrictModel):
    """``figure`` <= ``max`` (or >= ``min``, in the figure's unit) for at least ``percentile`` %
    of the runs, shown at one-sided ``confidence``."""

    name: Optional[str] = None
    figure: str
    max: Optional[Annotated[float, _ANY_MAGNITUDE]] = None
    min: Optional[Annotated[float, _ANY_MAGNITUDE]] = None
    percentile: Annotated[float, Field(gt=0, lt=100)] = 99.73
    confidence: Annotated[float, Field(gt=0, lt=1)] = 0.9
    method: Literal["clopper_pearson", "wilson"] = "clopper_pearson"
    failed_runs: Literal["violate", "exclude"] = "violate"

    @model_validator(mode="after")
    def _check(self):
        _one_of({"max": self.max, "min": self.min}, "a requirement")
        return self


class SlewOptionsModel(StrictModel):
    """How a slew campaign evaluates each draw (see ``docs/campaign-schema.md``)."""

    mode: Literal["resolve", "open_loop", "eigenaxis"] = "resolve"


class OutputModel(StrictModel):
    """What the campaign writes besides the table and ``summary.json``."""

    histories: bool = True
    history_points: Annotated[int, Field(ge=2, le=100_000)] = 200
    plots: bool = True
    worst_runs: Annotated[int, Field(ge=1, le=1000)] = 5


class CampaignFile(StrictModel):
    """The top level of a campaign file."""

    name: str
    description: str = ""
    nominal: str
    kind: Literal["slew", "estimate", "simulate"]
    seed: Annotated[int, Field(ge=0)]
    runs: Annotated[int, Field(ge=1, le=10_000_000)] = 100
    reseed: bool = True
    flight_software: Optional[Literal["nominal", "drawn"]] = None
    overrides: Annotated[Dict[str, Any], Field(json_schema_extra={"magnitude": (0.0, 1e300)})] = {}
    dispersions: Dict[str, Distribution] = {}
    requirements: List[RequirementModel] = []
    slew: Optional[SlewOptionsModel] = None
    output: OutputModel = OutputModel()


# ---- errors ---------------------------------------------------------------------------------

def _loc_field(loc) -> str:
    parts = list(loc)
    # a dispersion's discriminator tag sits after its path: dispersions.<path>.<tag>.<key>
    if len(parts) >= 3 and parts[0] == "dispersions" and parts[2] in DISTRIBUTION_MODELS:
        del parts[2]
    out = ""
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else ("." if out else "") + str(p)
    return out


def _model_at(loc):
    """The pydantic model class whose key ``loc[-1]`` is (for 'did you mean')."""
    parts = list(loc[:-1])
    if parts and parts[0] == "dispersions":
        if len(parts) >= 3 and parts[2] in DISTRIBUTION_MODELS:
            return DISTRIBUTION_MODELS[parts[2]]
        return None
    cls = CampaignFile
    for p in parts:
        if isinstance(p, int):
            continue
        f = cls.model_fields.get(p)
        if f is None:
            return None
        ann = f.annotation
        for cand in (RequirementModel, SlewOptionsModel, OutputModel):
            if cand is ann or cand in getattr(ann, "__args__", ()):
                cls = cand
                break
        else:
            return None
    return cls


def _message(e) -> str:
    loc = tuple(e["loc"])
    if e["type"] == "extra_forbidden":
        cls = _model_at(loc)
        allowed = list(cls.model_fields) if cls else []
        key = str(loc[-1])
        unit = [a for a in allowed if a.startswith(f"{key}_")]
        if unit:
            return (f"'{key}' has no unit; write one of {', '.join(repr(k) for k in unit)}")
        near = difflib.get_close_matches(key, allowed, n=1, cutoff=0.6)
        hint = f"; did you mean '{near[0]}'?" if near else ""
        return f"unknown key '{key}'{hint} (allowed: {', '.join(allowed)})"
    if e["type"] == "missing":
        return f"required key '{loc[-1]}' is missing"
    if e["type"] == "union_tag_invalid":
        got = e.get("input")
        tag = got.get("type") if isinstance(got, dict) else got
        return (f"unknown distribution type {excerpt(tag)}; expected one of: "
                f"{', '.join(DISTRIBUTION_MODELS)}")
    if e["type"] == "union_tag_not_found":
        return f"a dispersion needs 'type' (one of: {', '.join(DISTRIBUTION_MODELS)})"
    text = e["msg"].removeprefix("Value error, ")
    return text if e["type"] in ("value_error", "attopt_number") else \
        f"{text} (got {excerpt(e.get('input'))})"


def validate_campaign_dict(data, source: str) -> CampaignFile:
    """Validate a parsed campaign document; every failure is ONE one-line :class:`SpecError`
    naming the file and the field (``dispersions.actuators[0].max_torque_Nm.sigma``)."""
    if not isinstance(data, dict):
        raise SpecError(f"the top level must be a mapping of keys, got {type(data).__name__}",
                        source=source)
    try:
        return CampaignFile.model_validate(data)
    except ValidationError as err:
        errs = err.errors()
        # a missing key that was misspelt shows twice; keep the suggestion
        misspelt = {str(e["loc"][-1]) for e in errs if e["type"] == "extra_forbidden"}
        lines = []
        for e in errs:
            if e["type"] == "missing" and any(
                    difflib.get_close_matches(str(e["loc"][-1]), list(misspelt), n=1,
                                              cutoff=0.6)):
                continue
            field = _loc_field(e["loc"][:-1] if e["type"] in ("extra_forbidden", "missing")
                               else e["loc"]) or "<top level>"
            lines.append((field, _message(e)))
        if len(lines) == 1:
            m = lines[0][1]
            raise SpecError(m if len(m) <= 200 else m[:197] + "...", field=lines[0][0],
                            source=source) from None
        # as the problem and scenario loaders: the first two, and how many more
        shown = "; ".join(f"field '{f}': {m if len(m) <= 120 else m[:117] + '...'}"
                          for f, m in lines[:2])
        more = f" (and {len(lines) - 2} more)" if len(lines) > 2 else ""
        raise SpecError(f"{len(lines)} problems: {shown}{more}", source=source) from None
