"""Plots of a closed-loop run (:class:`attopt.simulation.loop.SimulationRun`).

Files: ``pointing.png`` (pointing error, log scale, with the requirement line and the settle
time), ``rates.png`` (body rates), ``actuators.png`` (each input block normalised to its limit,
one panel per block, and the actuator states against their limits), ``estimation.png``
(estimation error with the filter's 3-sigma, log scale), ``timing.png`` (controller step
times), ``sky.png`` (boresight +z_B and the body axes on the equal-area sky map, with the target
direction). :func:`animate_run` writes ``animation.mp4``/``.gif`` (``attopt simulate --animate``)
with :func:`attopt.plots.sky.animate_attitude`.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from attopt.plots._common import pyplot as _plt
from attopt.plots._common import save as _save

__all__ = ["plot_run", "animate_run"]

RAD2DEG = 180 / np.pi


def _keep_out(sc) -> list:
    """Keep-out cones (:class:`~attopt.mpc.nmpc.KeepOutCone`, unit vectors, rad) of the
    scenario's NMPC, from its parsed controller spec (``controller.nmpc``)."""
    if sc is None or sc.model.controller is None or not sc.model.controller.nmpc:
        return []
    from attopt.mpc.nmpc import NMPCSpec
    return list(NMPCSpec.from_dict(sc.model.controller.nmpc, sc.source).keep_out)


def _label(b) -> str:
    return "[" + ", ".join(f"{x:.3g}" for x in b) + "]"


def plot_run(run, out_dir) -> list:
    """Write the PNG files of the module docstring into ``out_dir`` (created if missing);
    returns their paths. Time in s, angles in deg, rates in deg/s, inputs normalised."""
    plt = _plt()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sc = run.extra.get("scenario")
    t = run.t_s
    files = []
    fig, ax = plt.subplots(figsize=(8, 4))
    if np.any(np.isfinite(run.err_point_rad)):
        ax.semilogy(t, np.maximum(run.err_point_rad * RAD2DEG, 1e-12), label="pointing error")
    if sc is not None and sc.requirement_rad is not None:
        ax.axhline(sc.requirement_rad * RAD2DEG, color="r", ls="--", label="requirement")
    if sc is not None and sc.settle_s > 0:
        ax.axvline(sc.settle_s, color="k", ls=":", label="settle_s")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("angle B to R (deg)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    files.append(_save(fig, out / "pointing.png"))

    fig, ax = plt.subplots(figsize=(8, 4))
    w = run.block("omega_B") * RAD2DEG
    for i, a in enumerate("xyz"):
        ax.plot(t, w[:, i], label=f"omega_{a}")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("body rate (deg/s)")
    ax.grid(True, alpha=0.3)
    ax.legend()
    files.append(_save(fig, out / "rates.png"))

    pl = run.plant
    blocks = list(pl.u_layout.blocks) + [b for b in pl.x_layout.blocks[2:]]
    if blocks:
        fig, axs = plt.subplots(len(blocks), 1, figsize=(8, 2.6 * len(blocks)), squeeze=False)
        for ax, b in zip(axs[:, 0], blocks):
            is_u = b in pl.u_layout.blocks
            v = run.input_block(b.name) if is_u else run.block(b.name)
            lim = np.maximum(np.abs(np.array(b.lower)), np.abs(np.array(b.upper)))
            fin = np.isfinite(lim) & (lim > 0)
            norm = np.where(fin, lim, 1.0)
            for i in range(v.shape[1]):
                ax.plot(t, v[:, i] / norm[i], lw=0.8, label=f"{b.name}[{i + 1}]")
            if np.any(fin):
                for y in (-1, 1):
                    ax.axhline(y, color="r", ls="--", lw=0.8)
            ax.set_ylabel(f"{b.name} / limit" if np.any(fin) else f"{b.name} ({b.unit})")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7, ncol=4)
        axs[-1, 0].set_xlabel("t (s)")
        files.append(_save(fig, out / "actuators.png"))

    fig, ax = plt.subplots(figsize=(8, 4))
    ax.semilogy(t, np.maximum(run.err_est_rad * RAD2DEG, 1e-12), label="estimation error")
    s3 = 3 * np.linalg.norm(run.sigma_att_rad, axis=1) * RAD2DEG
    if np.any(s3 > 0):
        ax.semilogy(t, np.maximum(s3, 1e-12), "k--", label="3 sigma (norm)")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("deg")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    files.append(_save(fig, out / "estimation.png"))

    fig, ax = plt.subplots(figsize=(8, 4))
    for name, v in run.controller_time_s.items():
        if len(v):
            ax.hist(np.asarray(v) * 1e3, bins=50, alpha=0.6,
                    label=f"{name}: median {np.median(v) * 1e3:.3g} ms, p99 "
                          f"{np.percentile(v, 99) * 1e3:.3g} ms")
    ax.set_xlabel("controller step wall time (ms)")
    ax.set_ylabel("calls")
    ax.legend(fontsize=8)
    files.append(_save(fig, out / "timing.png"))

    from attopt.dynamics.quaternion import quat_rotate_to_inertial
    from attopt.plots.sky import BODY_AXES, draw_cone, draw_path, sky_axes
    fig = plt.figure(figsize=(9, 5))
    ax = sky_axes(fig, title="body axes and constrained boresights on the sky (N, equal-area)")
    q = run.block("q_BN")
    for (name, axis), col in zip(BODY_AXES.items(), ("C0", "C1", "C4")):
        draw_path(ax, quat_rotate_to_inertial(q, np.broadcast_to(axis, (len(q), 3))),
                  color=col, label=name)
    for i, c in enumerate(_keep_out(sc)):
        draw_cone(ax, c.direction_N, c.half_angle_rad, label=c.name or f"keep-out {i + 1}")
        draw_path(ax, quat_rotate_to_inertial(q, np.broadcast_to(c.boresight_B, (len(q), 3))),
                  color="C3", label=f"boresight {_label(c.boresight_B)}", markers=True)
    ax.legend(fontsize=8, loc="lower right")
    files.append(_save(fig, out / "sky.png"))
    return files


def animate_run(run, out_dir, *, frames: int = 80, fps: int = 15):
    """Write ``animation.mp4`` (ffmpeg) or ``animation.gif`` (pillow) of the run into
    ``out_dir`` with :func:`attopt.plots.sky.animate_attitude`: the body axes (and the NMPC's
    constrained boresights) over the equal-area sky map against its keep-out cones, beside the
    pointing error (deg), the body rate (deg/s), the first input block normalised to its limit
    and the wheel momenta or gimbal angles. Returns the path, or ``None`` (logged at WARNING)
    when no animation writer is available."""
    from attopt.plots import sky
    sc = run.extra.get("scenario")
    pl = run.plant
    panels = []
    if np.any(np.isfinite(run.err_point_rad)):
        panels.append(("pointing error", (run.err_point_rad * RAD2DEG)[:, None], "deg"))
    panels.append(("body rate", run.block("omega_B") * RAD2DEG, "deg/s"))
    for b in pl.u_layout.blocks[:1]:
        lim = np.maximum(np.abs(np.array(b.lower)), np.abs(np.array(b.upper)))
        if np.all(np.isfinite(lim) & (lim > 0)):
            panels.append((f"{b.name} / limit", run.input_block(b.name) / lim, ""))
    for b in pl.x_layout.blocks[2:3]:
        panels.append((b.name, run.block(b.name), b.unit))
    cones, bores = [], dict(sky.BODY_AXES)
    for i, c in enumerate(_keep_out(sc)):
        cones.append((np.asarray(c.direction_N, float), c.half_angle_rad, True,
                      c.name or f"keep-out {i + 1}"))
        bores.setdefault(f"boresight {_label(c.boresight_B)}", np.asarray(c.boresight_B))
    q = run.block("q_BN")
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    title = sc.name if sc is not None else "closed-loop run"
    return sky.animate_attitude(Path(out_dir) / "animation", run.t_s, q, boresights=bores,
                                cones=cones, panels=panels[:4], title=title, frames=frames,
                                fps=fps)
