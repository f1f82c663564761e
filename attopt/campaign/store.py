"""The results folder of a campaign, one file per run, written as each run finishes.

Layout of ``DIR``::

    campaign.json            what was run (fingerprint, seed, kind, campaign and nominal files)
    runs/run_000017.json     one finished run: index, status, error, seeds, parameters, figures
    runs/run_000017.npz      its time histories (when the campaign records them)
    results.parquet/.csv     the table, one row per run     (written by CampaignResult.save)
    summary.json, plots/     statistics, requirement checks, plots

A run's files are written to a temporary name and renamed (``os.replace``, atomic on POSIX and
Windows), the JSON last, so a run counts as done exactly when its JSON exists: a campaign killed
at any instant leaves only complete runs and stray temporaries (removed on the next start). This
per-run store, not :func:`attopt.io.atomic_output_dir`'s whole-folder swap, is what makes a
campaign resumable.
"""
from __future__ import annotations

import json
import os
import re
from pathlib import Path

import numpy as np

from attopt.campaign.engine import RunStatus
from attopt.errors import SpecError
from attopt.io import atomic_file, jsonable

__all__ = ["RunStore"]

_RUN = re.compile(r"^run_(\d{6,})\.json$")


def _write_atomic(path: Path, write) -> None:
    with atomic_file(path) as tmp, open(tmp, "wb") as fh:
        write(fh)


def _json_bytes(data) -> bytes:
    return (json.dumps(jsonable(data), indent=1, allow_nan=False) + "\n").encode("utf-8")


class RunStore:
    """One campaign's results folder (see the module docstring)."""

    def __init__(self, root: Path):
        self.root = Path(root)
        self.runs_dir = self.root / "runs"

    # ---- opening ----------------------------------------------------------------------------
    @classmethod
    def open(cls, out_dir, campaign, *, force: bool = False) -> "RunStore":
        """Open (create, or resume) the folder for ``campaign``. A folder holding another
        campaign (different fingerprint), or files that are not a campaign's, is refused with a
        SpecError on ``--out`` unless ``force`` (then its runs are discarded)."""
        root = Path(out_dir)
        if root.exists() and not root.is_dir():
            raise SpecError(f"{str(root)!r} exists and is not a folder", field="--out")
        store = cls(root)
        meta_path = root / "campaign.json"
        if root.exists() and any(root.iterdir()):
            meta = None
            if meta_path.exists():
                try:
                    meta = json.loads(meta_path.read_text(encoding="utf-8"))
                except (OSError, ValueError):
                    meta = None
            same = isinstance(meta, dict) and meta.get("fingerprint") == campaign.fingerprint
            if not same and not force:
                what = ("holds a different campaign (another campaign file, nominal file, seed "
                        "or attopt version)" if meta else "is not empty and holds no campaign")
                raise SpecError(f"{str(root)!r} {what}; choose another --out, or --force to "
                                "discard it", field="--out")
            if not same:
                store._discard()
        try:
            store.runs_dir.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise SpecError(f"cannot create {str(root)!r}: {err.strerror}", field="--out") \
                from None
        for stray in store.runs_dir.glob(".*.tmp"):
            stray.unlink(missing_ok=True)
        meta = {"fingerprint": campaign.fingerprint, "name": campaign.name,
                "kind": campaign.kind, "seed": campaign.seed, "source": campaign.source,
                "nominal_source": campaign.nominal_source, "campaign": campaign.document,
                "nominal": campaign.nominal,
                "reproduce": "attopt campaign CAMPAIGN.yaml --run I --out DIR re-creates run I"}
        _write_atomic(meta_path, lambda fh: fh.write(_json_bytes(meta)))
        return store

    def _discard(self):
        """Empty the folder (``--force``): its entries are moved aside in one rename and then
        removed; symbolic links are removed, never followed."""
        import shutil
        import uuid
        old = self.root.absolute().parent / f".attopt-old-{uuid.uuid4().hex[:12]}"
        try:
            os.rename(self.root, old)
            self.root.mkdir()
        except OSError as err:
            raise SpecError(f"cannot discard {str(self.root)!r}: {err.strerror or err}",
                            field="--out") from None
        shutil.rmtree(old, ignore_errors=True)

    # ---- runs ------------------------------------------------------------------------------
    def json_path(self, index: int) -> Path:
        return self.runs_dir / f"run_{index:06d}.json"

    def done(self, n: int | None = None) -> set:
        """Indices of the finished runs (below ``n`` if given)."""
        out = set()
        for p in self.runs_dir.glob("run_*.json"):
            m = _RUN.match(p.name)
            if m and (n is None or int(m.group(1)) < n):
                out.add(int(m.group(1)))
        return out

    def count_failed(self, indices) -> int:
        return sum(1 for i in indices
                   if RunStatus(self.read(i)["status"]) is not RunStatus.OK)

    def write(self, rec) -> None:
        """Write one :class:`~attopt.campaign.engine.RunRecord` (histories first, JSON last)."""
        if rec.histories:
            arrays = {k: np.asarray(v) for k, v in rec.histories.items()}
            _write_atomic(self.runs_dir / f"run_{rec.index:06d}.npz",
                          lambda fh: np.savez(fh, **arrays))
        data = {"run": rec.index, "status": rec.status.value, "detail": rec.detail,
                "error_type": rec.error_type, "traceback": rec.traceback, "seed": rec.seed,
                "spawn_key": list(rec.spawn_key), "noise_seed": rec.noise_seed,
                "wall_s": rec.wall_s, "cpu_s": rec.cpu_s, "params": rec.params, "figures": rec.figures,
                "histories": sorted(rec.histories) if rec.histories else []}
        _write_atomic(self.json_path(rec.index), lambda fh: fh.write(_json_bytes(data)))

    def read(self, index: int) -> dict:
        """The JSON of run ``index`` (None values back to NaN in params and figures)."""
        d = json.loads(self.json_path(index).read_text(encoding="utf-8"))
        for k in ("params", "figures"):
            d[k] = {n: (float("nan") if v is None else v) for n, v in d[k].items()}
        return d

    def histories(self, index: int) -> dict | None:
        p = self.runs_dir / f"run_{index:06d}.npz"
        if not p.exists():
            return None
        with np.load(p) as z:
            return {k: z[k] for k in z.files}
