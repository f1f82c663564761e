"""PNG plots (and an opt-in animation) of a slew :class:`~attopt.mpc.slew.solution.Solution`.

``plot_solution(sol, out_dir) -> list[Path]`` creates ``out_dir`` if needed and writes:

* ``attitude.png`` -- quaternion components and the attitude error to the target (deg);
* ``rates.png`` -- body rates (deg/s) against their limits;
* ``inputs.png`` -- each actuator input divided by its limit, held per interval: one row per
  component (a heat map for blocks of more than 6, e.g. 12 thrusters), so saturated arcs sit on
  the +-1 lines and read at a glance;
* ``actuators.png`` (when the actuators have states) -- actuator states (wheel momenta, gimbal
  angles) and state-only constraints (e.g. the CMG singularity measure) on the dense trajectory
  against their bounds;
* ``sky.png`` -- the path of each constrained boresight (or of the body axes) on an equal-area
  Hammer all-sky map of ``N`` against the keep-out and keep-in cones drawn true to size
  (:mod:`attopt.plots.sky`);
* ``cones.png`` (when there are cones) -- the angle between each constrained boresight and its
  cone direction against time, with the limit (half-angle) line.

``animate_solution(sol, out_dir)`` writes ``animation.mp4`` (ffmpeg) or ``animation.gif``
(pillow), or returns ``None`` when neither writer exists.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from attopt.dynamics.quaternion import quat_angle, quat_error, quat_rotate_to_inertial
from attopt.plots import sky
from attopt.problem.spec import ConeKind
from attopt.plots._common import pyplot as _plt
from attopt.plots._common import save as _save

__all__ = ["plot_solution", "animate_solution", "cone_angles"]


def _unit_q(q):
    q = np.asarray(q, float)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def cone_angles(sol) -> tuple:
    """``(t_s, {cone name: angle_rad})``: the angle between each cone's body boresight, turned
    into ``N`` along the verification's dense trajectory, and the cone's direction in ``N``
    (rad) -- what ``cones.png`` draws against the half-angle."""
    ver = sol.verification
    xs = sol.problem.plant().x_layout.split(np.asarray(ver.x_fine))
    q = _unit_q(xs["q_BN"])
    out = {}
    for c in sol.problem.cones:
        b_N = quat_rotate_to_inertial(q, np.asarray(c.boresight_B, float))
        out[c.name] = np.arccos(np.clip(b_N @ np.asarray(c.direction_N, float), -1.0, 1.0))
    return np.asarray(ver.t_fine), out


def _boresights(problem):
    """Label -> body vector of each distinct constrained boresight (else the body axes)."""
    out = {}
    for c in problem.cones:
        out.setdefault(f"boresight {np.round(c.boresight_B, 3).tolist()}", tuple(c.boresight_B))
    return out or dict(sky.BODY_AXES)


def plot_solution(sol, out_dir) -> list:
    """Write the PNG plots listed in the module docstring into ``out_dir`` (created if
    missing); returns their paths.

    Time axes in s, rates in deg/s, inputs as a fraction of their limit, states in their
    blocks' SI units, the sky map in right ascension / declination of ``N`` (Hammer
    projection), cone angles in deg.
    """
    plt = _plt()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    problem = sol.problem
    plant = problem.plant()
    ver = sol.verification
    t, X = ver.t_fine, np.asarray(ver.x_fine)  # (K, n_x) in the plant layout
    xs = plant.x_layout.split(X)
    q = _unit_q(xs["q_BN"])
    w = xs["omega_B"]
    files = []

    fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for i, lab in enumerate(["q_x", "q_y", "q_z", "q_w"]):
        ax[0].plot(t, q[:, i], label=lab)
    ax[0].set_ylabel("q_BN (scalar last)")
    ax[0].legend(ncol=4, fontsize=8)
    q_f = problem.final.attitude.q_BN
    ax[1].plot(t, np.degrees(quat_angle(quat_error(q_f, q))), "k")
    ax[1].set_ylabel("error to target (deg)")
    ax[1].set_xlabel("time (s)")
    fig.suptitle(f"{problem.name}: attitude (t_f = {sol.final_time_s:.6g} s)")
    files.append(_save(fig, out / "attitude.png"))

    fig, ax = plt.subplots(figsize=(8, 4))
    for i, c in enumerate("xyz"):
        ax.plot(t, np.degrees(w[:, i]), color=f"C{i}", label=f"omega_{c}")
    rl = problem.rate_limit
    if rl is not None and rl.max_rad_s is not None:
        for i in range(3):
            lim = np.degrees(rl.max_rad_s[i])
            ax.axhline(lim, color=f"C{i}", ls="--", lw=0.8)
            ax.axhline(-lim, color=f"C{i}", ls="--", lw=0.8)
    if rl is not None and rl.max_norm_rad_s is not None:
        ax.plot(t, np.degrees(np.linalg.norm(w, axis=1)), "k:", label="|omega|")
        ax.axhline(np.degrees(rl.max_norm_rad_s), color="k", ls="--", lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("body rate in B (deg/s)")
    ax.legend(fontsize=8)
    ax.set_title(f"{problem.name}: body rates (dashed: limits)")
    files.append(_save(fig, out / "rates.png"))

    files.append(_plot_inputs(plt, sol, plant, out))
    files += _plot_actuators(plt, sol, plant, out, t, X)

    fig = plt.figure(figsize=(10, 5.6))
    ax = sky.sky_axes(fig, title=f"{problem.name}: boresight paths on the sky of N "
                                 "(Hammer equal-area; o start, s end)")
    for k, (label, b) in enumerate(_boresights(problem).items()):
        sky.draw_path(ax, quat_rotate_to_inertial(q, np.array(b)), label=label,
                      color=sky.PATH_COLORS[k % len(sky.PATH_COLORS)])
    for c in problem.cones:
        sky.draw_cone(ax, c.direction_N, c.half_angle_rad, keep_out=c.kind is ConeKind.KEEP_OUT,
                      label=f"{c.kind.value} '{c.name}' "
                            f"({np.degrees(c.half_angle_rad):.3g} deg)")
    fig.legend(*ax.get_legend_handles_labels(), fontsize=8, loc="lower center", ncol=3,
               frameon=False)
    fig.subplots_adjust(left=0.03, right=0.97, top=0.88, bottom=0.13)
    files.append(_save(fig, out / "sky.png", tight=False))

    if problem.cones:
        fig, ax = plt.subplots(figsize=(8, 4))
        _, angles = cone_angles(sol)
        for k, c in enumerate(problem.cones):
            ax.plot(t, np.degrees(angles[c.name]), color=f"C{k}", label=f"{c.kind.value} '{c.name}'")
            ax.axhline(np.degrees(c.half_angle_rad), color=f"C{k}", ls="--", lw=0.9)
            lo, hi = (0, np.degrees(c.half_angle_rad)) if c.kind is ConeKind.KEEP_OUT else \
                (np.degrees(c.half_angle_rad), 180)
            ax.axhspan(lo, hi, color="tab:red", alpha=0.08)
        ax.set_ylim(0, 180)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("boresight to cone direction (deg)")
        ax.legend(fontsize=8)
        ax.set_title(f"{problem.name}: cone angles (dashed: half-angle; shaded: forbidden)")
        files.append(_save(fig, out / "cones.png"))
    return files


def _plot_inputs(plt, sol, plant, out):
    """One row per input component (blocks of up to 6), or one heat map row for larger
    blocks (e.g. 12 thrusters), each input divided by its limit so saturation reads as +-1."""
    blocks = [b for b in plant.u_layout.blocks if b.name in sol.u]
    rows = [(b, i) for b in blocks for i in (range(b.size) if b.size <= 6 else [None])]
    heights = [2.2 if i is None else 1.0 for _, i in rows]
    fig, axes = plt.subplots(len(rows), 1, figsize=(8, 1.3 * sum(heights) + 0.8),
                             squeeze=False, sharex=True, gridspec_kw={"height_ratios": heights})
    tk = sol.t
    for ax, (b, i) in zip(axes[:, 0], rows):
        U = sol.u[b.name]
        lim = np.maximum(np.abs(b.lower), np.abs(b.upper))
        norm = bool(np.all(np.isfinite(lim) & (lim > 0)))
        Y = U / lim if norm else U
        one_sided = bool(np.all(np.asarray(b.lower) >= 0))
        if i is None:
            im = ax.pcolormesh(tk, np.arange(b.size + 1) + 0.5, Y.T, shading="flat",
                               cmap="viridis" if one_sided else "coolwarm",
                               vmin=0 if one_sided else -1, vmax=1)
            ax.set_ylabel(f"{b.name} #")
            fig.colorbar(im, ax=ax, label="fraction of limit" if norm else b.unit, pad=0.01)
            continue
        ax.step(tk[:-1], Y[:, i], where="post", color=f"C{i % 10}", lw=1.1)
        if norm:
            for v in ((0, 1) if one_sided else (-1, 1)):
                ax.axhline(v, color="k", ls="--", lw=0.7)
            ax.set_ylim((-0.08, 1.12) if one_sided else (-1.2, 1.2))
            ax.set_ylabel(f"{b.name}[{i + 1}]\n/ {lim[i]:.3g} {b.unit}", fontsize=8)
        else:
            ax.set_ylabel(f"{b.name}[{i + 1}] ({b.unit})", fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle(f"{sol.problem.name}: inputs as a fraction of their limits (dashed: limits)")
    return _save(fig, out / "inputs.png")


def _plot_actuators(plt, sol, plant, out, t, X):
    blocks = [b for b in plant.x_layout.blocks if b.name not in ("q_BN", "omega_B")]
    cons = [c for c in plant.constraints if not c.needs_inputs]
    if not blocks and not cons:
        return []
    n = len(blocks) + len(cons)
    fig, axes = plt.subplots(n, 1, figsize=(8, 3 * n), squeeze=False, sharex=True)
    for ax, b in zip(axes[:, 0], blocks):
        sl = plant.x_layout[b.name]
        for i in range(b.size):
            ax.plot(t, X[:, sl][:, i], color=f"C{i}", label=f"{b.name}[{i + 1}]")
            for lim in (b.lower[i], b.upper[i]):
                if np.isfinite(lim):
                    ax.axhline(lim, color=f"C{i}", ls="--", lw=0.8)
        ax.set_ylabel(f"{b.name} ({b.unit})")
        ax.legend(fontsize=8, ncol=min(b.size, 4))
    zeros = np.zeros(plant.n_u)
    for ax, c in zip(axes[len(blocks):, 0], cons):
        g = np.array([np.asarray(c.fn(x, zeros, ti)).ravel() for x, ti in zip(X, t)])
        for i in range(g.shape[1]):
            ax.plot(t, g[:, i], color=f"C{i}")
            for lim in (c.lower[i], c.upper[i]):
                if np.isfinite(lim):
                    ax.axhline(lim, color="r", ls="--", lw=0.8)
        ax.set_ylabel(f"{c.name} ({c.unit})")
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle(f"{sol.problem.name}: actuator states and constraints (dashed: limits)")
    return [_save(fig, out / "actuators.png")]


def animate_solution(sol, out_dir, *, frames: int = 80, fps: int = 15):
    """Write ``animation.mp4`` (ffmpeg) or ``animation.gif`` (pillow) of the manoeuvre into
    ``out_dir``: body axes / boresights over the Hammer sky map against the cones, with body
    rates (deg/s), inputs (fraction of limit) and actuator states beside it. Returns the path,
    or ``None`` (logged) when no animation writer is available."""
    problem = sol.problem
    plant = problem.plant()
    ver = sol.verification
    t, X = ver.t_fine, np.asarray(ver.x_fine)  # (K, n_x) in the plant layout
    xs = plant.x_layout.split(X)
    panels = [("body rate", np.degrees(xs["omega_B"]), "deg/s")]
    k_of = np.clip(np.searchsorted(sol.t, t, side="right") - 1, 0, len(sol.t) - 2)
    for b in plant.u_layout.blocks:
        lim = np.maximum(np.abs(b.lower), np.abs(b.upper))
        if b.name in sol.u and np.all(np.isfinite(lim) & (lim > 0)):
            panels.append((f"{b.name} / limit", sol.u[b.name][k_of] / lim, ""))
    for b in plant.x_layout.blocks:
        if b.name not in ("q_BN", "omega_B"):
            panels.append((b.name, xs[b.name], b.unit))
    cones = [(c.direction_N, c.half_angle_rad, c.kind is ConeKind.KEEP_OUT, c.name)
             for c in problem.cones]
    bores = dict(sky.BODY_AXES)
    axes = {tuple(np.round(v, 9)) for v in bores.values()}
    bores.update({lab: b for lab, b in _boresights(problem).items()
                  if problem.cones and tuple(np.round(b, 9)) not in axes})
    return sky.animate_attitude(Path(out_dir) / "animation", t, _unit_q(xs["q_BN"]),
                                boresights=bores, cones=cones, panels=panels[:4],
                                title=f"{problem.name} (t_f = {sol.final_time_s:.4g} s)",
                                frames=frames, fps=fps)


