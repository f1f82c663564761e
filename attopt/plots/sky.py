"""The all-sky view shared by the slew plots and animations (and the closed-loop runs).

Directions in the inertial frame ``N`` are drawn on matplotlib's equal-area **Hammer**
projection (longitude = right ascension, latitude = declination of ``N``): areas are true, so
a cone of half-angle ``alpha`` covers the same map area wherever it is, and the poles, where
boresights often start, are not stretched as on a right-ascension/declination rectangle. Cone
boundaries are computed on the sphere (true size) and then projected.

:func:`animate_attitude` is the opt-in movie of any attitude history (a slew solution, a
closed-loop run): body axes and boresights moving over the sky map against the cones, with time
histories beside it (a moving cursor on each panel). It writes MP4 through matplotlib's
``ffmpeg`` writer when available, else GIF through ``pillow``, else returns ``None`` and logs
why.
"""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from attopt.dynamics.quaternion import quat_rotate_to_inertial
from attopt.plots._common import pyplot as _plt

__all__ = ["lon_lat", "cone_boundary", "sky_axes", "draw_path", "draw_cone",
           "animation_writer", "animate_attitude", "BODY_AXES"]

_log = logging.getLogger(__name__)

BODY_AXES = {"+x_B": (1.0, 0.0, 0.0), "+y_B": (0.0, 1.0, 0.0), "+z_B": (0.0, 0.0, 1.0)}

PATH_COLORS = ("C0", "C1", "C4", "C6", "C9", "C8", "C5", "C7")
"""Colours of the boresight paths (red and green are the keep-out and keep-in cones)."""


def lon_lat(v):
    """Right ascension and declination (rad) of direction(s) ``v`` (..., 3) in ``N``; the
    longitude is in (-pi, pi] as the Hammer axes expect."""
    v = np.asarray(v, float)
    v = v / np.linalg.norm(v, axis=-1, keepdims=True)
    return np.arctan2(v[..., 1], v[..., 0]), np.arcsin(np.clip(v[..., 2], -1.0, 1.0))


def cone_boundary(direction, half_angle_rad, n=361):
    """Unit vectors (n, 3) on the boundary of the cone of half-angle ``half_angle_rad`` (rad)
    about ``direction`` (any frame; the result is in the same frame)."""
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    a = np.array([1.0, 0, 0]) if abs(d[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = np.cross(d, a)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    phi = np.linspace(0, 2 * np.pi, n)
    return (np.cos(half_angle_rad) * d[None, :] + np.sin(half_angle_rad)
            * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2))


def _segments(lon, lat):
    """Split a path where it wraps around longitude +-pi, so lines do not cross the map."""
    jumps = np.where(np.abs(np.diff(lon)) > np.pi)[0] + 1
    return list(zip(np.split(lon, jumps), np.split(lat, jumps)))


def sky_axes(fig, pos=111, title=None):
    """A Hammer (equal-area) axes on ``fig`` with a labelled 30 deg grid."""
    ax = fig.add_subplot(pos, projection="hammer")
    ax.grid(alpha=0.35)
    ax.tick_params(labelsize=7)
    if title:
        ax.set_title(title, fontsize=9, pad=14)
    return ax


def draw_path(ax, v_N, *, color, label=None, markers=True, **kw):
    """Draw a path of unit vectors (m, 3) in ``N`` (o at the start, s at the end)."""
    lon, lat = lon_lat(v_N)
    lines = []
    for j, (lo, la) in enumerate(_segments(lon, lat)):
        lines += ax.plot(lo, la, color=color, label=label if j == 0 else None, **kw)
    if markers and len(lon):
        ax.plot(lon[0], lat[0], "o", color=color, ms=5)
        ax.plot(lon[-1], lat[-1], "s", color=color, ms=5)
    return lines


def draw_cone(ax, direction_N, half_angle_rad, *, keep_out=True, label=None):
    """Draw a cone boundary true to size (red, shaded inside, for keep-out; green dashed for
    keep-in) and its axis direction (x)."""
    b = cone_boundary(direction_N, half_angle_rad)
    lon, lat = lon_lat(b)
    segs = _segments(lon, lat)
    style = dict(color="tab:red", ls="-") if keep_out else dict(color="tab:green", ls="--")
    for j, (lo, la) in enumerate(segs):
        ax.plot(lo, la, lw=1.5, label=label if j == 0 else None, **style)
    if len(segs) == 1 and keep_out:           # a closed outline: shade the forbidden cap
        ax.fill(lon, lat, color="tab:red", alpha=0.15, lw=0)
    clon, clat = lon_lat(np.asarray(direction_N, float))
    ax.plot(clon, clat, "x", color=style["color"], ms=6)


def animation_writer():
    """``(writer name, file suffix)`` of the best available matplotlib animation writer
    (``("ffmpeg", ".mp4")`` or ``("pillow", ".gif")``), or ``None`` when neither exists."""
    from matplotlib import animation
    if animation.writers.is_available("ffmpeg"):
        return "ffmpeg", ".mp4"
    if animation.writers.is_available("pillow"):
        return "pillow", ".gif"
    return None


def animate_attitude(path_stem, t, q_BN, *, boresights=None, cones=(), panels=(), title="",
                     frames: int = 80, fps: int = 15):
    """Write a movie of an attitude history; returns the file path, or ``None`` (logged at
    WARNING) when no writer (ffmpeg, pillow) is available.

    Parameters
    ----------
    path_stem : path without suffix (``.mp4`` or ``.gif`` is added).
    t : (m,) times (s); q_BN : (m, 4) scalar-last attitude of B relative to N.
    boresights : dict label -> body vector (default: the body axes).
    cones : iterable of ``(direction_N, half_angle_rad, keep_out: bool, label)``.
    panels : iterable of ``(label, values (m, k), unit)`` plotted against ``t`` beside the
        sky map with a moving time cursor (rates, inputs, actuator states...).
    frames, fps : number of frames (sampled uniformly in time) and frames per second.
    """
    plt = _plt()
    from matplotlib import animation
    w = animation_writer()
    if w is None:
        _log.warning("no animation written: neither the ffmpeg nor the pillow matplotlib "
                     "writer is available (install ffmpeg or pillow)")
        return None
    writer_name, suffix = w
    t = np.asarray(t, float)
    q = np.asarray(q_BN, float)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    bores = dict(boresights or BODY_AXES)
    paths = {k: quat_rotate_to_inertial(q, np.asarray(b, float)) for k, b in bores.items()}
    panels = list(panels)
    fig = plt.figure(figsize=(11, 5.5))
    n = max(len(panels), 1)
    ax_sky = fig.add_axes([0.02, 0.1, 0.55, 0.8], projection="hammer")
    ax_sky.grid(alpha=0.35)
    ax_sky.tick_params(labelsize=7)
    for d, a, keep_out, label in cones:
        draw_cone(ax_sky, d, a, keep_out=keep_out, label=label)
    trails, heads = {}, {}
    for i, (k, p) in enumerate(paths.items()):
        col = PATH_COLORS[i % len(PATH_COLORS)]
        draw_path(ax_sky, p, color=col, alpha=0.25, markers=False)
        trails[k], = ax_sky.plot([], [], color=col, lw=1.8, label=k)
        heads[k], = ax_sky.plot([], [], "o", color=col, ms=7)
    ax_sky.legend(fontsize=7, loc="lower left", bbox_to_anchor=(0.0, -0.12), ncol=3)
    clock = fig.text(0.02, 0.94, "", fontsize=11)
    fig.text(0.02, 0.97, title, fontsize=11, weight="bold")
    cursors = []
    for j, (label, vals, unit) in enumerate(panels):
        ax = fig.add_axes([0.64, 0.1 + 0.85 * (n - 1 - j) / n, 0.34, 0.85 / n - 0.06])
        vals = np.asarray(vals, float).reshape(len(t), -1)
        for c in range(vals.shape[1]):
            ax.plot(t, vals[:, c], lw=0.9, color=f"C{c}")
        ax.set_ylabel(f"{label} ({unit})" if unit else label, fontsize=7)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
        cursors.append(ax.axvline(t[0], color="k", lw=0.8))
        if j == n - 1:
            ax.set_xlabel("t (s)", fontsize=8)
    idx = np.unique(np.searchsorted(t, np.linspace(t[0], t[-1], max(frames, 2))).clip(
        0, len(t) - 1))

    def update(k):
        for key, p in paths.items():
            lon, lat = lon_lat(p[:k + 1])
            cut = np.where(np.abs(np.diff(lon)) > np.pi)[0]
            start = cut[-1] + 1 if cut.size else 0   # the trail since the last wrap
            trails[key].set_data(lon[start:], lat[start:])
            heads[key].set_data([lon[-1]], [lat[-1]])
        for c in cursors:
            c.set_xdata([t[k], t[k]])
        clock.set_text(f"t = {t[k]:.2f} s of {t[-1]:.2f} s")
        return [*trails.values(), *heads.values(), *cursors, clock]

    anim = animation.FuncAnimation(fig, update, frames=idx, blit=False)
    path = Path(str(path_stem) + suffix)
    path.parent.mkdir(parents=True, exist_ok=True)
    anim.save(path, writer=writer_name, fps=fps, dpi=80)
    plt.close(fig)
    return path
