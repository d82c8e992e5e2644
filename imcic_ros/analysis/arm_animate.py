"""A URDF arm's run as a video (`imcic animate BAG` of such a run): two views of the arm in the
wall's axes, the wall, the reference point, the force arrow and a strip chart of |σ| per task
axis (N; a pose's rx, ry, rz in N·m), one frame every `frame_period` s (the planar arm's video, `animate`, otherwise).

The wall's axes (`WallAxes`): n, the wall's normal (out of the wall, towards the arm); s, the
slide: the direction in the wall's plane along which the reference moves most (its principal
direction), or the base axis most across n for a reference that does not move in the plane;
w = n × s; h, the reach: the direction in the wall's plane from the arm's base to the wall's
point (s when the base is on the normal through it). The side view looks at the arm from its
side (h across, n up: the wall is a line, the links spread out from the base to the tool); the
top view looks down the normal (s across, w up: the path on the wall). Points are given in the
base frame (the arm's polyline of `UrdfArm.joint_origins` per sample) and drawn relative to the
wall's point; a force arrow longer than the view is cut at its edge.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from numpy.typing import NDArray

from imcic_ros.analysis.animate import SIGMA_FLOOR, envelope, frame_indices, write_frames
from imcic_ros.errors import AnalysisError
from imcic_ros.interface import FORCE_ARROW_M_PER_N

__all__ = ["WallAxes", "animate_arm"]

Vec = NDArray[np.float64]


@dataclass(frozen=True)
class WallAxes:
    """The wall's point p (3,) m and its axes n (normal), s (slide), w = n × s, unit, base frame."""

    point: Vec
    normal: Vec
    slide: Vec
    across: Vec
    reach: Vec

    @classmethod
    def of(cls, point: Sequence[float], normal: Sequence[float], xd: Vec, base: Sequence[float] = (0.0, 0.0, 0.0),
           ) -> WallAxes:
        """The axes of the wall through `point` with `normal`, s from the reference path `xd`
        (k, 3), h from the arm's `base` (3,), base frame, m."""
        n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
        d = xd - xd.mean(axis=0)
        d = d - np.outer(d @ n, n)  # in the wall's plane
        s = np.linalg.svd(d, full_matrices=False)[2][0] if np.abs(d).max() > 1e-9 else np.zeros(3)
        if not np.linalg.norm(s) > 0.5:
            e = np.eye(3)[int(np.argmin(np.abs(n)))]
            s = e - (e @ n) * n
        s = s / np.linalg.norm(s)
        if s @ (xd[-1] - xd[0]) < 0:  # along the path's way
            s = -s
        p = np.asarray(point, dtype=float)
        h = p - np.asarray(base, dtype=float)
        h = h - (h @ n) * n
        h = h / np.linalg.norm(h) if np.linalg.norm(h) > 1e-6 else s
        return cls(p, n, s, np.cross(n, s), h)

    def side(self, p: Vec) -> Vec:
        """(…, 2): h and n coordinates of base-frame points p (…, 3), from the wall's point."""
        d = p - self.point
        return np.stack([d @ self.reach, d @ self.normal], axis=-1)

    def top(self, p: Vec) -> Vec:
        """(…, 2): s and w coordinates of base-frame points p (…, 3), from the wall's point."""
        d = p - self.point
        return np.stack([d @ self.slide, d @ self.across], axis=-1)


def _limits(*coords: Vec, margin: float = 0.08) -> tuple[tuple[float, float], tuple[float, float]]:
    """x and y limits holding every (…, 2) point of `coords`, with a margin (m)."""
    pts = np.concatenate([c.reshape(-1, 2) for c in coords])
    pts = pts[np.isfinite(pts).all(axis=1)]
    lo, hi = pts.min(axis=0) - margin, pts.max(axis=0) + margin
    return (float(lo[0]), float(hi[0])), (float(lo[1]), float(hi[1]))


def animate_arm(
    t: Vec,
    points: Vec,
    xd: Vec,
    f_ext: Vec,
    sigma: Vec,
    wall: WallAxes,
    out: Path,
    frame_period: float = 0.02,
    title: str = "",
    axes: Sequence[str] = ("x", "y", "z"),
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Write the run to `out` (.gif or .mp4): times `t` (k,) s, the arm's polyline `points`
    (k, J, 3) m (base first, tool last), the reference `xd` (k, 3) m, F_e `f_ext` (k, 3) N (the
    tool's force on the wall), σ (k, m) per task axis `axes` (N; N·m on a pose's rx, ry, rz,
    the axes named r…), all in the base frame;
    `progress(done, total)` is told each frame. Returns `out`."""
    out = Path(out)
    if out.suffix.lower() not in (".gif", ".mp4"):
        raise AnalysisError(f"{out}: the video must be a .gif or an .mp4 file")
    k = len(t)
    if points.ndim != 3 or points.shape[0] != k or points.shape[2] != 3 or xd.shape != (k, 3) or f_ext.shape != (k, 3):
        raise AnalysisError(f"points {points.shape}, xd {xd.shape}, f_ext {f_ext.shape} for {k} samples: need "
                            "(k, J, 3), (k, 3), (k, 3)")
    frames = frame_indices(t, frame_period)
    side, top = wall.side(points), wall.top(points)
    ref_side, ref_top = wall.side(xd), wall.top(xd)
    press = -(f_ext @ wall.normal)  # into the wall, N
    tip = points[:, -1]
    head = tip + FORCE_ARROW_M_PER_N * f_ext
    head_side, head_top = wall.side(head), wall.top(head)
    magnitude = np.maximum(np.abs(sigma), SIGMA_FLOOR)
    turning = np.array([name.startswith("r") for name in axes[: sigma.shape[1]]], dtype=bool)

    fig = plt.figure(figsize=(9.6, 7.2))
    grid = fig.add_gridspec(2, 2, height_ratios=[3, 1.2])
    ax_side, ax_top, strip = fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[0, 1]), fig.add_subplot(grid[1, :])
    (sx, sy), (tx, ty) = _limits(side, ref_side), _limits(top, ref_top)
    ax_side.set(xlim=sx, ylim=(min(sy[0], -0.1), sy[1]), aspect="equal", xlabel="h, base to wall point (m)",
                ylabel="n, off the wall (m)", title="side view")
    ax_side.axhspan(min(sy[0], -0.1), 0.0, color="0.85", zorder=0)
    ax_side.axhline(0.0, color="0.4", lw=2, label="wall")
    ax_top.set(xlim=tx, ylim=ty, aspect="equal", xlabel="s, along the slide (m)", ylabel="w = n × s (m)",
               title="top view (down the normal)")
    ax_top.set_facecolor("0.93")
    for ax, ref in ((ax_side, ref_side), (ax_top, ref_top)):
        ax.plot(ref[:, 0], ref[:, 1], "k:", lw=0.8, label="desired path")
    moving: dict[str, list[Any]] = {"links": [], "ref": [], "arrow": []}
    for ax in (ax_side, ax_top):
        moving["links"].append(ax.plot([], [], "-o", color="tab:blue", lw=3, ms=5, mfc="white", label="arm",
                                       animated=True)[0])
        moving["ref"].append(ax.plot([], [], "x", color="tab:green", ms=10, mew=2, label="x_d", animated=True)[0])
        moving["arrow"].append(ax.plot([], [], "-", color="tab:red", lw=2.5,
                                       label=f"F_e ({FORCE_ARROW_M_PER_N * 1e3:g} mm/N)", animated=True)[0])
    ax_side.legend(loc="upper right", fontsize=7)
    label = strip.text(0.01, 0.95, "", transform=strip.transAxes, va="top", family="monospace", fontsize=8,
                       bbox={"facecolor": "white", "edgecolor": "0.7", "alpha": 0.9}, animated=True)
    fig.suptitle(title or "run")
    t_strip, sigma_strip = envelope(t, magnitude)
    colors = ("tab:purple", "tab:orange", "tab:cyan", "tab:brown", "tab:pink", "tab:olive")
    for i, (name, color) in enumerate(zip(axes, colors)):
        strip.semilogy(t_strip, sigma_strip[:, i], lw=0.7, color=color, ls="--" if turning[i] else "-",
                       label=f"|σ_{name}|")
    cursor = strip.axvline(t[0], color="k", lw=1, animated=True)
    strip.set(xlabel="t (s)", ylabel="|σ| (N; N·m on rx, ry, rz)" if turning.any() else "|σ| (N)", xlim=(t[0], t[-1]))
    strip.legend(loc="upper right", fontsize=8, ncol=2 if turning.any() else 1)
    fig.tight_layout()
    views = ((ax_side, side, ref_side, head_side), (ax_top, top, ref_top, head_top))

    def update(j: int) -> list[tuple[Any, Any]]:
        drawn: list[tuple[Any, Any]] = []
        for v, (ax, pts, ref, hd) in enumerate(views):
            links, mark, arrow = moving["links"][v], moving["ref"][v], moving["arrow"][v]
            links.set_data(pts[j, :, 0], pts[j, :, 1])
            mark.set_data([ref[j, 0]], [ref[j, 1]])
            arrow.set_data([pts[j, -1, 0], hd[j, 0]], [pts[j, -1, 1], hd[j, 1]])
            drawn += [(ax, links), (ax, mark), (ax, arrow)]
        sig = " / ".join(f"{v:.2g}" for v in magnitude[j, ~turning]) + " N"
        if turning.any():
            sig += ", " + " / ".join(f"{v:.2g}" for v in magnitude[j, turning]) + " N·m"
        label.set_text(f"t = {t[j]:6.2f} s\nF into wall = {press[j] + 0.0:7.1f} N\n|σ| = {sig}")
        cursor.set_xdata([t[j], t[j]])
        return [*drawn, (strip, cursor), (strip, label)]

    return write_frames(fig, frames, update, out, frame_period, progress)
