"""Run a closed-loop scenario, summarise it and write its results.

:func:`simulate` flies a :class:`~attopt.simulation.build.SimulationScenario`;
:func:`summarise` is the ``summary.json`` content; :func:`save_run` writes the folder through
:mod:`attopt.io` (all or nothing, the one output-folder rule)::

    history.csv / history.npz   truth state, estimate, errors, commands (named, unit-carrying)
    summary.json                pointing error after settle (RMS, max, percentiles), settle
                                time, estimation error, wheel momenta and saturation time,
                                actuator effort, controller step time median/p99/max,
                                fallbacks, faults injected
    *.png                       plots of :mod:`attopt.plots.simulation`
"""
from __future__ import annotations

import math

import numpy as np

from attopt.io import atomic_output_dir, write_histories, write_json
from attopt.simulation.build import SimulationScenario, make_loop
from attopt.simulation.loop import SimulationRun

__all__ = ["simulate", "summarise", "save_run", "settle_time"]

RAD2DEG = 180 / math.pi


def simulate(sc: SimulationScenario, *, progress: bool = False, solution=None) -> SimulationRun:
    """Fly ``sc`` (a tqdm progress bar with ``progress=True``); returns the run, with the
    scenario in ``run.extra['scenario']``."""
    loop = make_loop(sc, solution=solution)
    K = int(round(sc.duration_s / sc.dt_s))
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=K, unit="period", desc=sc.name, leave=False)
    try:
        run = loop.run(sc.duration_s, progress=None if bar is None else bar.update)
    finally:
        if bar is not None:
            bar.close()
    run.extra["scenario"] = sc
    return run


def settle_time(t, err, threshold) -> float | None:
    """First time (s) after which ``err`` stays at or below ``threshold`` to the end (None if
    it never settles)."""
    above = np.flatnonzero(~(np.asarray(err) <= threshold))
    if len(above) == 0:
        return float(t[0])
    if above[-1] == len(err) - 1:
        return None
    return float(t[above[-1] + 1])


def _stats_deg(e):
    e = np.asarray(e, dtype=float)
    e = e[np.isfinite(e)]
    if len(e) == 0:
        return None
    d = e * RAD2DEG
    return {"rms_deg": float(np.sqrt(np.mean(d ** 2))), "max_deg": float(d.max()),
            "p50_deg": float(np.percentile(d, 50)), "p95_deg": float(np.percentile(d, 95)),
            "p99_deg": float(np.percentile(d, 99))}


def summarise(run: SimulationRun) -> dict:
    """The ``summary.json`` content (units in the key names)."""
    sc = run.extra.get("scenario")
    pl = run.plant
    ok = run.t_s >= (sc.settle_s if sc else 0.0)
    req = sc.requirement_rad if sc else None
    s = {"scenario": sc.name if sc else None, "source": sc.source if sc else None,
         "status": "completed", "seed": sc.seed if sc else None,
         "duration_s": float(run.t_s[-1]), "loop_rate_hz": 1.0 / sc.dt_s if sc else None,
         "rk4_step_s": run.counters["rk4_step_s"],
         "settle_s": sc.settle_s if sc else 0.0,
         "controller": sc.model.controller.type if sc else None,
         "manoeuvre": sc.model.manoeuvre.type if sc else None,
         "navigation": sc.model.estimator.navigation if sc else None,
         "wall_time_s": run.wall_time_s,
         "simulated_s_per_wall_s": float(run.t_s[-1] / max(run.wall_time_s, 1e-12))}
    pe = {"after_settle": _stats_deg(run.err_point_rad[ok]),
          "final_deg": float(run.err_point_rad[-1] * RAD2DEG)
          if np.isfinite(run.err_point_rad[-1]) else None,
          "requirement_deg": None if req is None else req * RAD2DEG}
    if req is not None:
        pe["settle_time_s"] = settle_time(run.t_s, run.err_point_rad, req)
        pe["met_after_settle"] = bool(np.all(run.err_point_rad[ok] <= req))
    s["pointing_error"] = pe
    w = run.block("omega_B")
    s["rate"] = {"final_deg_s": float(np.linalg.norm(w[-1]) * RAD2DEG),
                 "max_deg_s": float(np.linalg.norm(w, axis=1).max() * RAD2DEG),
                 "settle_time_0p1_deg_s_s": settle_time(run.t_s, np.linalg.norm(w, axis=1),
                                                        math.radians(0.1))}
    s["estimation_error"] = {"after_settle": _stats_deg(run.err_est_rad[ok]),
                             "sigma_att_max_after_settle_deg":
                             float(np.max(run.sigma_att_rad[ok]) * RAD2DEG)}
    # the error angle against the filter's total attitude sigma sqrt(trace P_aa) (1 for a
    # consistent filter; the largest per-axis sigma above is not its scale)
    tr = np.sum(run.sigma_att_rad[ok] ** 2, axis=1)
    ee = run.err_est_rad[ok]
    if len(ee) and np.mean(tr) > 0 and np.all(np.isfinite(ee)):
        s["estimation_error"]["rms_over_total_sigma"] = float(np.sqrt(np.mean(ee ** 2)
                                                                      / np.mean(tr)))
    acts = {}
    dt = np.diff(run.t_s, append=run.t_s[-1])
    for b in pl.u_layout.blocks:
        u = run.input_block(b.name)
        lim = np.maximum(np.abs(np.array(b.lower)), np.abs(np.array(b.upper)))
        acts[b.name] = {"unit": b.unit, "max_abs": np.abs(u).max(0).tolist(),
                        "limit": lim.tolist(),
                        "integral_abs": (np.abs(u) * dt[:, None]).sum(0).tolist(),
                        "integral_sq": (u ** 2 * dt[:, None]).sum(0).tolist()}
    s["actuator_effort"] = acts
    if "h_w" in pl.x_layout:
        h = run.block("h_w")
        hb = pl.x_layout.blocks[pl.x_layout.names.index("h_w")]
        hmax = np.array(hb.upper)
        near = np.abs(h) >= 0.99 * hmax
        s["wheel_momentum"] = {"max_abs_Nms": np.abs(h).max(0).tolist(),
                               "final_Nms": h[-1].tolist(), "limit_Nms": hmax.tolist(),
                               "time_at_limit_s": (near * dt[:, None]).sum(0).tolist(),
                               }
        A = _wheel_axes(sc) if sc else None
        if A is not None:
            s["wheel_momentum"]["max_array_momentum_B_Nms"] = float(
                np.linalg.norm(h @ A.T, axis=1).max())
    if "delta" in pl.x_layout and sc is not None:
        from attopt.actuators.cmg import CMGArraySpec
        cmg = next((a.spec for a in sc.problem.actuators if isinstance(a.spec, CMGArraySpec)),
                   None)
        if cmg is not None:
            m = np.array([cmg.singularity_measure(d) for d in run.block("delta")])
            s["cmg"] = {"min_singularity_measure": float(m.min()),
                        "time_of_min_s": float(run.t_s[int(np.argmin(m))]),
                        "final_gimbal_angles_rad": run.block("delta")[-1].tolist()}
    ct = {}
    for name, v in run.controller_time_s.items():
        if len(v):
            ct[name] = {"calls": int(len(v)), "median_s": float(np.median(v)),
                        "p99_s": float(np.percentile(v, 99)), "max_s": float(v.max())}
    s["controller_time"] = ct
    s["counters"] = run.counters
    s["faults"] = run.faults
    s["navigation_stats"] = run.extra.get("navigation", {})
    return s


def _wheel_axes(sc):
    from attopt.actuators.wheels import WheelArraySpec
    for a in sc.problem.actuators:
        if isinstance(a.spec, WheelArraySpec):
            return a.spec.axes_B
    return None


def histories(run: SimulationRun) -> dict:
    """The time-history columns (name -> (array, unit)) written to ``history.*``."""
    pl = run.plant
    cols = {"t_s": (run.t_s, "")}
    for b in pl.x_layout.blocks:
        cols[b.name] = (run.block(b.name), b.unit if b.unit != "-" else "")
    cols["q_est_BN"] = (run.q_est_BN, "")
    cols["omega_est_B"] = (run.omega_est_B, "rad/s")
    cols["sigma_att_B"] = (run.sigma_att_rad, "rad")
    cols["err_point"] = (run.err_point_rad, "rad")
    cols["err_est"] = (run.err_est_rad, "rad")
    cols["torque_cmd_B"] = (run.torque_cmd_B, "N m")
    for b in pl.u_layout.blocks:
        cols[f"u_{b.name}"] = (run.input_block(b.name), b.unit)
    return cols


def save_run(run: SimulationRun, out_dir, *, plots: bool = True, force: bool = False,
             animate: bool = False) -> dict:
    """Write ``run`` into the folder ``out_dir``, all or nothing (:mod:`attopt.io`'s rule: a
    non-empty folder is refused unless ``force``, then replaced atomically); returns the
    summary. Files: the module docstring's; ``animate=True`` (with ``plots``) adds
    ``animation.mp4``/``.gif`` (:func:`attopt.plots.simulation.animate_run`) when a writer
    exists. ``summary['plots']`` lists the image files written."""
    s = summarise(run)
    with atomic_output_dir(out_dir, force=force) as tmp:
        write_histories(tmp / "history", histories(run))
        if plots:
            from attopt.plots.simulation import animate_run, plot_run
            files = plot_run(run, tmp)
            if animate:
                anim = animate_run(run, tmp)
                s["animation"] = None if anim is None else anim.name
                files.append(anim)
            s["plots"] = sorted(f.name for f in files if f is not None)
        write_json(tmp / "summary.json", s)
    return s
