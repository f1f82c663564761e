"""A validated Monte Carlo campaign and its draws.

:func:`load_campaign` reads a campaign file (schema: ``docs/campaign-schema.md``), reads the
nominal file it names (relative to the campaign file), applies the ``overrides``, checks every
dispersion against the nominal value and validates the nominal document through its own loader.

Seeds: run ``i`` depends on the campaign ``seed`` and ``i`` only. Its random streams are
``numpy.random.SeedSequence(seed, spawn_key=(i, k))``, the grandchildren of
``SeedSequence(seed).spawn(...)[i]``: ``k`` is a stable 32-bit number of the dispersion's path
(:func:`attopt.campaign.dispersions.stream_key`), and one more stream gives the run's own noise
seed (sensor noise of an estimation or closed-loop scenario, written to the document's ``seed``
when ``reseed`` is on). Hence a run drawn alone, or on any worker in any order, is bit-identical
to the same run inside the campaign, and adding a dispersion leaves the other draws unchanged.
"""
from __future__ import annotations

import copy
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from attopt.campaign import schema as S
from attopt.campaign.dispersions import Dispersion, has_int, stream_key
from attopt.campaign.paths import parse_path, set_path
from attopt.errors import SpecError
from attopt.problem.yaml_io import read_yaml

__all__ = ["Campaign", "Draw", "load_campaign", "campaign_from_dict", "run_seed_sequence",
           "NOISE_STREAM", "scenario_of_run"]

NOISE_STREAM = stream_key("<run noise seed>")
"""Stream number of a run's own noise seed (not a path: it cannot collide with a dispersion's
name, and a 32-bit collision of hashes is a 1 in 4e9 event checked at load)."""


def run_seed_sequence(seed: int, index: int) -> np.random.SeedSequence:
    """``SeedSequence(seed, spawn_key=(index,))`` = ``SeedSequence(seed).spawn(n)[index]``."""
    return np.random.SeedSequence(seed, spawn_key=(int(index),))


@dataclass(frozen=True)
class Draw:
    """One drawn run: its index, the dispersed raw document, the drawn parameters
    (``column -> float``) and the run's noise seed (None when not reseeded)."""

    index: int
    document: dict
    params: dict
    noise_seed: int | None
    spawn_key: tuple


@dataclass(frozen=True, eq=False)
class Campaign:
    """A validated campaign (see the module docstring).

    Attributes
    ----------
    name, description : str
    source : str
        The campaign file (or ``<dict>``).
    nominal_source : str
        The nominal file the dispersions apply to.
    kind : str
        ``slew``, ``estimate`` or ``simulate``.
    seed : int
    runs : int
        Default number of runs (``--runs`` overrides it).
    nominal : dict
        The raw nominal document with the overrides applied.
    dispersions : tuple of Dispersion
    requirements : tuple of RequirementModel
    slew_mode : str
        ``resolve``, ``open_loop`` or ``eigenaxis`` (slew campaigns).
    output : OutputModel
    reseed : bool
    reference : object
        Data every run shares, prepared once by :func:`attopt.campaign.runners.prepare`
        (the nominal optimal slew of an ``open_loop`` campaign).
    """

    name: str
    description: str
    source: str
    nominal_source: str
    kind: str
    seed: int
    runs: int
    nominal: dict
    dispersions: tuple
    requirements: tuple
    slew_mode: str
    output: object
    reseed: bool
    document: dict = field(repr=False, default_factory=dict)
    reference: object = field(repr=False, default=None)

    @property
    def fingerprint(self) -> str:
        """SHA-256 of everything that decides the runs' results (campaign document, nominal
        document after overrides, attopt version): a results folder written by another
        campaign is never resumed. The number of runs, the requirements and the plots are not
        part of it: they may change between a campaign and its continuation."""
        from attopt import __version__
        doc = {k: v for k, v in self.document.items()
               if k not in ("runs", "requirements", "description", "output")}
        out = self.output
        doc["output"] = {"histories": out.histories, "history_points": out.history_points}
        blob = json.dumps({"campaign": doc, "nominal": self.nominal,
                           "attopt": __version__}, sort_keys=True, default=str)
        return hashlib.sha256(blob.encode("utf-8")).hexdigest()

    def seed_sequence(self, index: int) -> np.random.SeedSequence:
        """The run's seed sequence (see the module docstring)."""
        return run_seed_sequence(self.seed, index)

    def draw(self, index: int) -> Draw:
        """Draw run ``index``: the dispersed document (not yet validated) and its parameters.
        A draw that cannot be made (an inertia too wide to be physical) is a SpecError."""
        if not isinstance(index, (int, np.integer)) or isinstance(index, bool) or index < 0:
            raise SpecError(f"a run index is a whole number >= 0, got {index!r}", field="--run")
        index = int(index)
        doc = copy.deepcopy(self.nominal)
        params = {}
        for d in self.dispersions:
            rng = np.random.default_rng(np.random.SeedSequence(self.seed,
                                                               spawn_key=(index, d.key)))
            for suffix, v in d.apply(doc, rng).items():
                params[d.path + suffix] = v
        noise = None
        if self.reseed and "seed" in doc:
            ss = np.random.SeedSequence(self.seed, spawn_key=(index, NOISE_STREAM))
            noise = int(ss.generate_state(1, np.uint32)[0])
            doc["seed"] = noise
        return Draw(index, doc, params, noise, (index,))


def _resolve(path: str, base: Path | None) -> Path:
    p = Path(path)
    if not p.is_absolute() and base is not None:
        p = base / p
    return p


def validate_nominal(kind: str, doc, source: str):
    """Build the nominal object of ``kind`` from a raw document through its own loader
    (SlewProblem, Scenario or closed-loop scenario); SpecError on failure."""
    if kind == "slew":
        from attopt.problem.loader import problem_from_dict
        return problem_from_dict(doc, source)
    if kind == "estimate":
        from attopt.scenario.loader import scenario_from_dict
        return scenario_from_dict(doc, source)
    from attopt.campaign.runners import simulation_loader
    return simulation_loader()(doc, source)


def _refuse_integer_field(kind, doc, d, nominal_source, source):
    """A continuous distribution on a whole-number nominal value: ask the nominal's own schema
    whether the field takes a real number (the value written as a float)."""
    if not isinstance(d.model, (S.NormalModel, S.UniformModel, S.TruncatedNormalModel)):
        return
    from attopt.campaign.paths import get_path
    value = get_path(doc, d.parts)
    if not has_int(value):
        return
    as_float = json.loads(json.dumps(value), parse_int=float)
    try:
        validate_nominal(kind, set_path(doc, d.parts, as_float), nominal_source)
    except SpecError as err:
        f = err.field or ""
        if f and (d.path.startswith(f) or f.startswith(d.path.split("[")[0])):
            raise SpecError(f"'{d.path}' is a whole-number field ({err.message}); disperse it "
                            "with type: uniform_integer", field=d.field, source=source) \
                from None


def campaign_from_dict(data, source: str = "<dict>", *, base_dir=None,
                       nominal_document: dict | None = None) -> Campaign:
    """Build a :class:`Campaign` from a parsed campaign document. The nominal file is read
    relative to ``base_dir`` (default: the campaign file's folder), unless
    ``nominal_document`` gives its parsed content directly."""
    m = S.validate_campaign_dict(data, source)
    base = Path(base_dir) if base_dir is not None else (
        Path(source).parent if source != "<dict>" else None)
    if nominal_document is None:
        nominal_path = _resolve(m.nominal, base)
        try:
            nominal_document = read_yaml(nominal_path)
        except SpecError as err:
            raise SpecError(f"cannot use the nominal file {str(nominal_path)!r}: {err}",
                            field="nominal", source=source) from None
        nominal_source = str(nominal_path)
    else:
        nominal_source = m.nominal
    if not isinstance(nominal_document, dict):
        raise SpecError("the nominal file's top level must be a mapping", field="nominal",
                        source=source)
    doc = copy.deepcopy(nominal_document)
    created = []
    for path, value in m.overrides.items():
        f = f"overrides.{path}"
        try:
            parts = parse_path(path, field=f)
            from attopt.campaign.paths import get_path
            parent = get_path(doc, parts[:-1], field=f)
            if isinstance(parent, dict) and parts[-1] not in parent:
                created.append((path, parts[-1]))
            doc = set_path(doc, parts, copy.deepcopy(value), field=f, create=True)
        except SpecError as err:
            raise err.located(source=source) from None
    if m.flight_software is not None and m.kind != "simulate":
        raise SpecError(f"flight_software goes with kind: simulate, not kind: {m.kind}",
                        field="flight_software", source=source)
    if m.kind == "simulate" and (m.flight_software or "nominal") == "nominal" \
            and "flight_software" not in doc:
        # the flight software knows the nominal spacecraft and actuators; the dispersions
        # below change the truth only (the scenario's flight_software section)
        doc["flight_software"] = {k: copy.deepcopy(doc[k]) for k in ("spacecraft", "actuators")
                                  if k in doc}
    disp = []
    keys = {NOISE_STREAM: "<run noise seed>"}
    for path, model in m.dispersions.items():
        d = Dispersion(path, model)
        try:
            d.parts
            d.check(doc)
        except SpecError as err:
            raise err.located(source=source) from None
        if d.key in keys:
            raise SpecError(f"the random streams of '{path}' and '{keys[d.key]}' collide (rename "
                            "one path, e.g. write a list index differently)",
                            field=f"dispersions.{path}", source=source)
        keys[d.key] = path
        disp.append(d)
    slew_mode = m.slew.mode if m.slew is not None else "resolve"
    if m.slew is not None and m.kind != "slew":
        raise SpecError(f"the slew section goes with kind: slew, not kind: {m.kind}",
                        field="slew", source=source)
    if m.reseed and m.kind != "slew" and "seed" not in doc:
        raise SpecError("reseed needs a top-level 'seed' in the nominal file (the run's noise "
                        "seed is written there); add one or set reseed: false",
                        field="reseed", source=source)
    try:
        validate_nominal(m.kind, doc, nominal_source)
    except SpecError as err:
        for path, key in created:           # an override that added a key the file refuses
            if f"'{key}'" in err.message:
                raise SpecError(f"the nominal file refuses it: {err.message}",
                                field=f"overrides.{path}", source=source) from None
        raise SpecError(f"the nominal file (after overrides) is invalid: {err}",
                        field="nominal", source=source) from None
    for d in disp:
        _refuse_integer_field(m.kind, doc, d, nominal_source, source)
        _check_every_failure_loads(m.kind, doc, d, nominal_source, source)
    return Campaign(name=m.name, description=m.description, source=source,
                    nominal_source=nominal_source, kind=m.kind, seed=m.seed, runs=m.runs,
                    nominal=doc, dispersions=tuple(disp), requirements=tuple(m.requirements),
                    slew_mode=slew_mode, output=m.output, reseed=m.reseed,
                    document=copy.deepcopy(data))


def _check_every_failure_loads(kind, doc, d: Dispersion, nominal_source, source):
    """Values a dispersion writes that the nominal's own loader has not seen -- a failure
    (``append``, ``set_to`` or ``items``, drawn with every candidate failed) and the two ends
    of a ``uniform_integer`` -- are validated now, so a campaign that passes ``check`` cannot
    fail on the first run that draws them."""
    m = d.model
    trials = []
    if isinstance(m, S.FailureModel):
        forced = Dispersion(d.path, m.model_copy(update={"probability": 1.0}))
        trial = copy.deepcopy(doc)
        forced.apply(trial, np.random.default_rng(0))
        key = "append" if m.append is not None else ("set_to" if m.set_to is not None
                                                      else "items")
        trials.append((trial, f"dispersions.{d.path}.{key}", "a drawn failure"))
    elif isinstance(m, S.UniformIntegerModel):
        for end in ("low", "high"):
            trials.append((set_path(doc, d.parts, getattr(m, end)),
                           f"dispersions.{d.path}.{end}", f"the drawn value {getattr(m, end)}"))
    for trial, where, what in trials:
        try:
            validate_nominal(kind, trial, nominal_source)
        except SpecError as err:
            why = err.message if len(err.message) <= 140 else err.message[:137] + "..."
            raise SpecError(f"{what} makes the nominal file invalid: {why}", field=where,
                            source=source) from None


def load_campaign(path) -> Campaign:
    """Read and validate a campaign file (YAML) and the nominal file it names."""
    path = Path(path)
    return campaign_from_dict(read_yaml(path), str(path))


def scenario_of_run(campaign_path, index, *, nominal=None):
    """The validated nominal-kind object (SlewProblem, Scenario or SimulationScenario) of run
    ``index`` of the campaign file ``campaign_path``, bit-identical to the campaign's run; for
    ``attopt simulate NOMINAL --campaign FILE --run I``. ``nominal``, when given, must be the
    campaign's nominal file (SpecError on ``--campaign`` otherwise)."""
    if campaign_path is None or index is None:
        raise SpecError("--campaign and --run go together", field="--campaign" if
                        campaign_path is None else "--run")
    c = load_campaign(campaign_path)
    if nominal is not None:
        try:
            same = Path(nominal).resolve().samefile(Path(c.nominal_source).resolve())
        except OSError:
            same = False
        if not same:
            raise SpecError(f"the campaign's nominal file is {c.nominal_source!r}, not "
                            f"{str(nominal)!r}", field="--campaign")
    draw = c.draw(index)
    return validate_nominal(c.kind, draw.document, f"{c.source} run {draw.index}")
