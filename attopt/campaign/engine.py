"""Run a campaign: one run (:func:`run_one`), and every run on local worker processes or on a
``dask.distributed`` cluster (:func:`execute`), resumable from its results folder.

* Local (default): ``concurrent.futures.ProcessPoolExecutor``, its workers forked from the
  calling process on Linux when it runs a single thread (they start in milliseconds, with the
  prepared campaign in memory), else from a ``forkserver`` whose server has attopt preloaded
  (:func:`_context`); with one worker the runs execute in the calling process. Nothing to
  start. Runs execute with BLAS at one thread (:func:`single_threaded_blas`), in the workers
  and in the calling process alike.
* Cluster: ``execute(..., scheduler="tcp://host:8786")`` submits the same function to a
  ``dask.distributed.Client``; the campaign is scattered once to every worker, each run is one
  task, and results come back to the client, which alone writes files (workers need attopt, not
  the results folder). Start a cluster with ``dask scheduler`` and, on each machine,
  ``dask worker tcp://host:8786 --nworkers auto --nthreads 1``.

Whatever runs where, run ``i`` is drawn from the campaign seed and ``i`` only
(:meth:`attopt.campaign.spec.Campaign.draw`), so the results are bit-identical for any number
of workers and any completion order. Each finished run is written at once, atomically
(:class:`attopt.campaign.store.RunStore`); a killed campaign loses only the runs in flight, and
running it again skips the runs already in the folder. A run that raises is recorded with its
index, seed and error; it does not stop the campaign.
"""
from __future__ import annotations

import concurrent.futures as cf
import contextlib
import enum
import gc
import logging
import multiprocessing
import os
import sys
import threading
import time
import traceback
from concurrent.futures import CancelledError
from dataclasses import dataclass
from pathlib import Path

from attopt.campaign.runners import evaluate, prepare
from attopt.errors import AttoptError, SpecError

__all__ = ["RunStatus", "RunRecord", "run_one", "execute", "default_workers", "WorkerLost",
           "single_threaded_blas"]

_log = logging.getLogger("attopt.campaign")


class WorkerLost(AttoptError, RuntimeError):
    """A local worker process died (killed, or crashed in native code), or the Dask cluster
    failed (scheduler gone, connection lost); the finished runs are saved and the campaign
    resumes when run again."""


class RunStatus(enum.Enum):
    """Outcome of one run; the record's ``detail`` says more (the error, for a failure)."""

    OK = "ok"
    FAILED = "failed"


@dataclass(frozen=True)
class RunRecord:
    """One finished run.

    Attributes
    ----------
    index : int
    status : RunStatus
    detail : str
        ``""`` or the one-line error (``SolverFailed: ...``).
    error_type : str or None
    traceback : str or None
        The last frames of the traceback of a failed run.
    params : dict
        Drawn parameters, column -> float (see :mod:`attopt.campaign.dispersions`).
    figures : dict
        Summary figures, name -> float (see :mod:`attopt.campaign.runners`).
    histories : dict or None
        Name -> 1-D array; ``t_s`` is the time axis (s).
    seed : int
        The campaign seed; with ``spawn_key`` it re-creates the run
        (``SeedSequence(seed, spawn_key=spawn_key)``).
    spawn_key : tuple
    noise_seed : int or None
        The scenario seed written into the drawn document.
    wall_s, cpu_s : float
        Wall-clock and CPU time (of its process) of the run (s); the only fields that differ
        between repetitions.
    """

    index: int
    status: RunStatus
    detail: str
    error_type: str | None
    traceback: str | None
    params: dict
    figures: dict
    histories: dict | None
    seed: int
    spawn_key: tuple
    noise_seed: int | None
    wall_s: float
    cpu_s: float = float("nan")

    @property
    def ok(self) -> bool:
        return self.status is RunStatus.OK


def _one_line(err: BaseException) -> str:
    text = " ".join(str(err).split())
    if len(text) > 2000:
        text = text[:1997] + "..."
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


def run_one(campaign, index: int) -> RunRecord:
    """Draw, validate and evaluate run ``index`` of ``campaign`` (prepared, see
    :func:`attopt.campaign.runners.prepare`). Never raises for a failing run: the error is
    recorded in the returned :class:`RunRecord`."""
    t0, c0 = time.perf_counter(), time.process_time()
    params, noise = {}, None
    try:
        draw = campaign.draw(index)
        params, noise = draw.params, draw.noise_seed
        out = evaluate(campaign, draw)
        return RunRecord(int(index), RunStatus.OK, "", None, None, params, out.figures,
                         out.histories, campaign.seed, (int(index),), noise,
                         time.perf_counter() - t0, time.process_time() - c0)
    except Exception as err:  # noqa: BLE001 - a failing run is data, recorded with its error
        tb = "".join(traceback.format_exception(type(err), err, err.__traceback__, limit=-6))
        return RunRecord(int(index), RunStatus.FAILED, _one_line(err), type(err).__name__, tb,
                         params, {}, None, campaign.seed, (int(index),), noise,
                         time.perf_counter() - t0, time.process_time() - c0)


# ---- local worker processes ------------------------------------------------------------------

_WORKER_CAMPAIGN = None


def single_threaded_blas():
    """BLAS / OpenMP thread pools limited to one thread (``threadpoolctl``), undone when used as
    a context manager; a no-op without threadpoolctl. A run is small-matrix work: with a
    multi-threaded OpenBLAS in each of K workers on K cores, the pools' threads compete for
    the cores (B2-size matrices; measured on the shipped closed-loop campaign, 2 workers on 2
    cores: CPU per run +11 % with OpenBLAS' default threads, +1 % with one)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - a dependency
        return contextlib.nullcontext()
    return threadpool_limits(limits=1)


def _init_worker(campaign):
    global _WORKER_CAMPAIGN
    _WORKER_CAMPAIGN = campaign
    single_threaded_blas()  # for the worker's lifetime


def _run_in_worker(index):
    return run_one(_WORKER_CAMPAIGN, index)


def default_workers() -> int:
    """The local cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


_PRELOAD = {"slew": ["attopt.problem.loader", "attopt.mpc.slew", "attopt.mpc.slew.guess",
                     "attopt.dynamics.integrators"],
            "estimate": ["attopt.scenario.loader", "attopt.scenario.run",
                         "attopt.scenario.output"],
            "simulate": ["attopt.scenario.loader", "attopt.simulation.build",
                         "attopt.simulation.run"]}


def _context(kind: str):
    """The start method of the local workers: ``fork`` on Linux when the calling process runs
    one thread (the workers start in milliseconds with everything imported and the prepared
    campaign already in memory; forking a process with other threads alive is unsafe, so then:)
    ``forkserver`` (POSIX) whose server imports the modules of a ``kind`` run once, so each
    worker forks from a warm interpreter; ``spawn`` elsewhere."""
    methods = multiprocessing.get_all_start_methods()
    if sys.platform.startswith("linux") and "fork" in methods and threading.active_count() == 1:
        return multiprocessing.get_context("fork")
    if "forkserver" in methods:
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(["attopt.campaign.engine"] + _PRELOAD.get(kind, []))
        return ctx
    return multiprocessing.get_context("spawn")  # pragma: no cover - Windows


def _local(campaign, todo, workers, on_record, on_started=lambda: None):
    """Run ``todo`` on ``workers`` local processes (in this one for 1); ``on_started()`` is
    called once the workers exist (the progress bar, whose monitor thread must not exist yet
    when the workers are forked)."""
    if workers == 1:
        on_started()
        with single_threaded_blas():     # as in a worker process
            for i in todo:
                on_record(run_one(campaign, i))
        return
    ctx = _context(campaign.kind)
    _log.info("%d local worker processes (start method %s)", workers, ctx.get_start_method())
    frozen = ctx.get_start_method() == "fork"
    if frozen:  # the inherited objects leave the collector: a worker's collections do not
        gc.freeze()  # write to every page it shares with this process (copy-on-write)
    try:
        pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                      initializer=_init_worker, initargs=(campaign,))
    except BaseException:
        if frozen:
            gc.unfreeze()
        raise
    clean = False
    try:
        pending = {}
        queue = iter(todo)
        window = 2 * workers
        for i in queue:
            pending[pool.submit(_run_in_worker, i)] = i
            if len(pending) >= window:
                break
        on_started()
        while pending:
            done, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
            for fut in done:
                i = pending.pop(fut)
                try:
                    rec = fut.result()
                except cf.process.BrokenProcessPool:
                    raise WorkerLost(f"a worker process died (killed, or crashed in native "
                                     f"code) while running run {i} or its neighbours; the "
                                     "finished runs are saved: run the same command again "
                                     "to resume, with --workers 1 to find the run") from None
                on_record(rec)
                nxt = next(queue, None)
                if nxt is not None:
                    pending[pool.submit(_run_in_worker, nxt)] = nxt
        clean = True
    finally:
        # interrupted: drop the queued runs, do not wait for the ones in flight
        pool.shutdown(wait=clean, cancel_futures=not clean)
        if frozen:
            gc.unfreeze()


# ---- dask.distributed --------------------------------------------------------------------------

def _connect(scheduler):
    """A ``distributed.Client`` on ``scheduler`` (before anything is written: an unusable
    ``--scheduler`` leaves no results folder)."""
    try:
        from distributed import Client
    except ImportError:
        raise SpecError("--scheduler needs dask.distributed, which is not installed: pip "
                        "install 'attopt[cluster]' (or run without --scheduler on the local "
                        "cores)", field="--scheduler") from None
    try:
        return Client(scheduler, timeout="20s")
    except (OSError, TimeoutError, ValueError) as err:
        raise SpecError(f"cannot connect to the Dask scheduler at {scheduler!r}: "
                        f"{' '.join(str(err).split())}", field="--scheduler") from None


_CLUSTER_LIMITED = False


def _run_on_cluster(campaign, index):
    """:func:`run_one` in a Dask worker, its BLAS pools limited to one thread (once per
    worker process; Dask's nanny sets the same through the environment where it starts the
    worker)."""
    global _CLUSTER_LIMITED
    if not _CLUSTER_LIMITED:
        single_threaded_blas()
        _CLUSTER_LIMITED = True
    return run_one(campaign, index)


def _dask(campaign, todo, client, on_record):
    from distributed import KilledWorker, as_completed
    threads = max(1, sum(client.nthreads().values()))
    camp = client.scatter(campaign, broadcast=True)
    queue = iter(todo)
    window = 4 * threads
    futures = {}
    for i in queue:
        futures[client.submit(_run_on_cluster, camp, i, pure=False,
                              key=f"attopt-run-{i}-{os.getpid()}-{time.time_ns()}")] = i
        if len(futures) >= window:
            break
    ac = as_completed(list(futures))
    for fut in ac:
        i = futures.pop(fut)
        try:
            rec = fut.result()
        except (OSError, TimeoutError, CancelledError) as err:
            # the cluster, not the run (scheduler gone, connection closed): not recorded,
            # so that running the command again resumes with these runs
            raise WorkerLost(f"the Dask cluster failed while running run {i} "
                             f"({_one_line(err)}); the finished runs are saved: run the "
                             "same command again to resume") from None
        except (KilledWorker, Exception) as err:  # noqa: BLE001 - run-specific: the run
            # kills its workers (KilledWorker) or its result cannot come back; recorded
            rec = RunRecord(i, RunStatus.FAILED, _one_line(err), type(err).__name__, None,
                            {}, {}, None, campaign.seed, (i,), None, float("nan"))
        on_record(rec)
        fut.release()
        nxt = next(queue, None)
        if nxt is not None:
            f2 = client.submit(_run_on_cluster, camp, nxt, pure=False,
                               key=f"attopt-run-{nxt}-{os.getpid()}-{time.time_ns()}")
            futures[f2] = nxt
            ac.add(f2)


# ---- the campaign ---------------------------------------------------------------------------

def _progress(total, initial, failures, enabled):
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        return None
    from attopt.io import isatty
    if not enabled or not isatty(sys.stderr):
        return None

    class _Bar(tqdm):
        monitor_interval = 0   # no monitor thread: the next campaign's workers can be forked

    bar = _Bar(total=total, initial=initial, unit="run", desc="campaign", dynamic_ncols=True)
    bar.set_postfix(failed=failures, refresh=False)
    return bar


def execute(campaign, out_dir, *, runs: int | None = None, workers: int | None = None,
            scheduler: str | None = None, progress: bool = True, force: bool = False,
            retry_failed: bool = False):
    """Run ``runs`` runs of ``campaign`` (default: the campaign's ``runs``) into ``out_dir``
    and write the table, ``summary.json`` and plots; returns the
    :class:`attopt.campaign.results.CampaignResult`.

    ``workers``: local processes (default: the cores available); ``scheduler``: address of a
    Dask scheduler (then ``workers`` is ignored). Runs already in ``out_dir`` (same campaign,
    checked by fingerprint) are skipped, failed ones too unless ``retry_failed`` (a run's
    failure is deterministic, but a lost worker or a full disk is not); ``force`` discards a
    folder of another campaign. Raises :class:`WorkerLost` if a local worker process dies.
    """
    from attopt.campaign.results import CampaignResult
    from attopt.campaign.store import RunStore
    n = campaign.runs if runs is None else runs
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise SpecError(f"the number of runs must be a whole number >= 1, got {n!r}",
                        field="--runs")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise SpecError(f"must be a whole number >= 1, got {workers!r}", field="--workers")
    client = _connect(scheduler) if scheduler is not None else None
    try:
        store = RunStore.open(out_dir, campaign, force=force)
    except BaseException:
        if client is not None:
            client.close()
        raise
    done = store.done(n)
    if retry_failed:
        done = {i for i in done if RunStatus(store.read(i)["status"]) is RunStatus.OK}
    todo = [i for i in range(n) if i not in done]
    failed0 = store.count_failed(done)
    bar = None
    log_every = 0
    failures = [failed0]
    finished = [0]
    t_start = time.perf_counter()

    def on_started():
        nonlocal bar, log_every
        bar = _progress(n, len(done), failed0, progress)
        # no terminal for the bar (a pipe, a batch job): progress lines on the attopt logger,
        # shown by `attopt campaign -v` (INFO), silent otherwise
        log_every = max(1, len(todo) // 20) if progress and bar is None else 0
        if log_every and todo:
            _log.info("campaign '%s': %d runs to do (%d already in %s)", campaign.name,
                      len(todo), len(done), out_dir)

    def on_record(rec):
        store.write(rec)
        finished[0] += 1
        if not rec.ok:
            failures[0] += 1
        if bar is not None:
            bar.update(1)
            bar.set_postfix(failed=failures[0], refresh=False)
        if log_every and (finished[0] % log_every == 0 or finished[0] == len(todo)):
            el = time.perf_counter() - t_start
            eta = el / finished[0] * (len(todo) - finished[0])
            _log.info("runs %d/%d done, %d failed, elapsed %.0f s, ETA %.0f s",
                      len(done) + finished[0], n, failures[0], el, eta)

    try:
        if todo:
            prepared = prepare(campaign)
            if client is not None:
                on_started()
                _dask(prepared, todo, client, on_record)
            else:
                _local(prepared, todo, min(workers or default_workers(), len(todo)),
                       on_record, on_started)
        else:
            on_started()
    finally:
        if bar is not None:
            bar.close()
        if client is not None:
            client.close()
    return CampaignResult.collect(campaign, store, n)


def reproduce(campaign, index: int, out_dir, *, force: bool = False):
    """Re-create run ``index`` alone into ``out_dir`` (atomically): ``input.yaml`` (the drawn
    file, which the nominal kind's own command runs as is), ``result.json`` and
    ``history.npz``; returns its :class:`RunRecord`, bit-identical to the campaign's.
    ``out_dir`` follows :mod:`attopt.io`'s rule (absent or empty, or replaced with ``force``)."""
    import yaml

    from attopt.campaign.store import RunStore
    from attopt.io import atomic_output_dir, prepare_output_dir
    prepare_output_dir(out_dir, force=force)         # before the run
    draw = campaign.draw(index)
    rec = run_one(prepare(campaign), index)
    with atomic_output_dir(out_dir, force=force) as tmp:
        header = (f"# run {index} of campaign '{campaign.name}' ({campaign.source}), seed "
                  f"{campaign.seed}, spawn_key ({index},)\n")
        (Path(tmp) / "input.yaml").write_text(
            header + yaml.safe_dump(draw.document, sort_keys=False), encoding="utf-8")
        store = RunStore(Path(tmp))
        store.runs_dir = Path(tmp)
        store.write(rec)
        (Path(tmp) / f"run_{index:06d}.json").replace(Path(tmp) / "result.json")
        h = Path(tmp) / f"run_{index:06d}.npz"
        if h.exists():
            h.replace(Path(tmp) / "history.npz")
    return rec
