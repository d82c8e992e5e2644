"""A run as a video, for people without Foxglove: the arm, the wall, the reference point, the
contact-force arrow and a strip chart of |σ| per axis, one frame every `frame_period` s of sim
time (20 ms: 50 frames per second of sim time, played at real time). GIF through Pillow
(64 colours a frame), MP4 through the ffmpeg binary that the imageio-ffmpeg wheel ships.
Arrays in, a file out: `imcic animate BAG` reads the bag and calls `animate`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from numpy.typing import NDArray

from imcic_ros.core.impedance import Impedance
from imcic_ros.core.samples import Samples
from imcic_ros.errors import AnalysisError
from imcic_ros.interface import FORCE_ARROW_M_PER_N

__all__ = ["SIGMA_FLOOR", "ArmDrawing", "animate", "envelope", "frame_indices", "write_frames"]

SIGMA_FLOOR = 1e-3  # N: |σ| is drawn on a log axis


@dataclass(frozen=True)
class ArmDrawing:
    """What a frame draws besides the samples: link lengths l1, l2 (m) and the wall y (m)."""

    link_lengths: tuple[float, float]
    wall_y: float


def frame_indices(t: NDArray[np.float64], frame_period: float) -> NDArray[np.int64]:
    """The sample index of each frame: the first sample at or after each multiple of
    `frame_period` (s) from the first sample's time."""
    if not frame_period > 0.0:
        raise AnalysisError(f"the frame period must be > 0 s, got {frame_period!r}")
    marks = np.arange(t[0], t[-1] + 1e-12, frame_period)
    return np.unique(np.minimum(np.searchsorted(t, marks - 1e-9), len(t) - 1))


def envelope(
    t: NDArray[np.float64], values: NDArray[np.float64], points: int = 1500
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """At most `points` samples of (N, k) `values`, each bucket's maximum: the strip chart
    keeps every peak and is redrawn with every frame, so it must stay small."""
    if len(t) <= points:
        return t, values
    edges = np.linspace(0, len(t), points + 1).astype(int)
    return t[edges[:-1]], np.maximum.reduceat(values, edges[:-1], axis=0)


def _joints(q: NDArray[np.float64], lengths: tuple[float, float]) -> NDArray[np.float64]:
    """(N, 3, 2): base, elbow and tip of every sample."""
    l1, l2 = lengths
    elbow = np.column_stack([l1 * np.cos(q[:, 0]), l1 * np.sin(q[:, 0])])
    q12 = q[:, 0] + q[:, 1]
    tip = elbow + np.column_stack([l2 * np.cos(q12), l2 * np.sin(q12)])
    return np.stack([np.zeros_like(elbow), elbow, tip], axis=1)


def animate(
    samples: Samples,
    q: NDArray[np.float64],
    impedance: Impedance,
    drawing: ArmDrawing,
    out: Path,
    frame_period: float = 0.02,
    title: str = "",
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Write the run (`samples` with the joint angles `q` (N, 2) rad of the same instants) to
    `out` (.gif or .mp4); `progress(done, total)` is told each frame. Returns `out`."""
    out = Path(out)
    if out.suffix.lower() not in (".gif", ".mp4"):
        raise AnalysisError(f"{out}: the video must be a .gif or an .mp4 file")
    if q.shape != (len(samples.t), 2):
        raise AnalysisError(f"joint angles of shape {q.shape} for {len(samples.t)} samples")
    frames = frame_indices(samples.t, frame_period)
    pts = _joints(q, drawing.link_lengths)
    sigma = np.maximum(np.abs(samples.sigma(impedance)), SIGMA_FLOOR)
    t = samples.t

    fig, (ax, strip) = plt.subplots(2, 1, figsize=(6.4, 7.2), gridspec_kw={"height_ratios": [3, 1.2]})
    reach = sum(drawing.link_lengths)
    ax.set(xlim=(-0.25 * reach, reach), ylim=(-0.2 * reach, 1.05 * reach), aspect="equal")
    ax.set(xlabel="x (m)", ylabel="y (m)")
    ax.axhspan(drawing.wall_y, 1.05 * reach, color="0.85", zorder=0)
    ax.axhline(drawing.wall_y, color="0.4", lw=2, label=f"wall y = {drawing.wall_y:g} m")
    ax.plot(samples.xd[:, 0], samples.xd[:, 1], "k:", lw=0.8, label="desired path")
    (links,) = ax.plot([], [], "-o", color="tab:blue", lw=4, ms=7, mfc="white", label="arm", animated=True)
    (ref,) = ax.plot([], [], "x", color="tab:green", ms=10, mew=2, label="x_d", animated=True)
    (arrow,) = ax.plot([], [], "-", color="tab:red", lw=2.5, label="F_e (2 mm/N)", animated=True)
    label = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", family="monospace", fontsize=9, animated=True)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(title or "run")
    t_strip, sigma_strip = envelope(t, sigma)
    strip.semilogy(t_strip, sigma_strip[:, 0], lw=0.7, color="tab:purple", label="|σ_x|")
    strip.semilogy(t_strip, sigma_strip[:, 1], lw=0.7, color="tab:orange", label="|σ_y|")
    cursor = strip.axvline(t[0], color="k", lw=1, animated=True)
    strip.set(xlabel="t (s)", ylabel="|σ| (N)", xlim=(t[0], t[-1]))
    strip.legend(loc="upper right", fontsize=8)
    fig.tight_layout()

    def update(k: int) -> list[tuple[Any, Any]]:
        links.set_data(pts[k, :, 0], pts[k, :, 1])
        ref.set_data([samples.xd[k, 0]], [samples.xd[k, 1]])
        tip, f = pts[k, 2], samples.f_ext[k]
        arrow.set_data([tip[0], tip[0] + FORCE_ARROW_M_PER_N * f[0]], [tip[1], tip[1] + FORCE_ARROW_M_PER_N * f[1]])
        label.set_text(f"t = {t[k]:6.2f} s\nF_e,y = {f[1]:7.1f} N\n|σ| = {sigma[k, 0]:.2g} / {sigma[k, 1]:.2g} N")
        cursor.set_xdata([t[k], t[k]])
        return [(ax, links), (ax, ref), (ax, arrow), (ax, label), (strip, cursor)]

    return write_frames(fig, frames, update, out, frame_period, progress)


def write_frames(
    fig: Any,
    frames: NDArray[np.int64],
    update: Callable[[int], list[tuple[Any, Any]]],
    out: Path,
    frame_period: float,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Write one frame of `fig` per sample index of `frames` to `out` (.gif or .mp4) and close
    the figure: `update(k)` moves the animated artists to sample k and returns them with their
    axes, (axes, artist), in drawing order. Everything that does not move is drawn once; each
    frame restores it and draws only those artists (axes and ticks cost ~0.1 s a draw)."""
    canvas: Any = fig.canvas  # Agg: copy_from_bbox, restore_region, buffer_rgba
    try:
        canvas.draw()
        background = canvas.copy_from_bbox(fig.bbox)
        fps = max(1, round(1.0 / frame_period))
        out.parent.mkdir(parents=True, exist_ok=True)
        writer = _Writer(out, fps, canvas.get_width_height())
        for n, k in enumerate(frames):
            canvas.restore_region(background)
            for axes, artist in update(int(k)):
                axes.draw_artist(artist)
            writer.add(np.asarray(canvas.buffer_rgba())[:, :, :3])
            if progress is not None:
                progress(n + 1, len(frames))
        writer.close()
    finally:
        plt.close(fig)
    return out


class _Writer:
    """Frames (H, W, 3) uint8 into a GIF (Pillow) or an MP4 (the imageio-ffmpeg binary)."""

    def __init__(self, out: Path, fps: int, size: tuple[int, int]) -> None:
        self.out, self.fps = out, fps
        self.frames: list[object] = []
        self._ffmpeg = None
        if out.suffix.lower() == ".mp4":
            import imageio_ffmpeg

            self._ffmpeg = imageio_ffmpeg.write_frames(str(out), size, fps=fps, macro_block_size=1, quality=7)
            self._ffmpeg.send(None)

    def add(self, rgb: NDArray[np.uint8]) -> None:
        if self._ffmpeg is not None:
            self._ffmpeg.send(np.ascontiguousarray(rgb))
        else:
            from PIL import Image

            self.frames.append(Image.fromarray(rgb.copy()).quantize(colors=64))

    def close(self) -> None:
        if self._ffmpeg is not None:
            self._ffmpeg.close()
            return
        if not self.frames:
            raise AnalysisError("no frame to write")
        first, *rest = self.frames
        first.save(self.out, save_all=True, append_images=rest, duration=round(1000 / self.fps), loop=0)  # type: ignore[attr-defined]
