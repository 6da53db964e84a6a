"""An animation of a run: the vehicle, its path and the moving, scaling region, time on screen.

GIF through Pillow (no external binary); MP4 as well where an ``ffmpeg`` executable is
on PATH.  Each frame is rendered once (Agg) and handed to both; a tqdm bar shows the
progress on a terminal.  One frame per 1/fps s of simulated time, played at fps
frames per second (real time).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from PIL import Image

from ..atomic import atomic_path
from .regions import draw_regions, scaling_matrices
from .scene import PATH_COLOR, REGION_COLOR, _legend_handles, _static, draw_vehicle, scene_view
from .style import caption

__all__ = ["animate"]


def _progress(total: int, enabled: bool | None, desc: str):
    if enabled is None:
        enabled = sys.stderr.isatty() and not os.environ.get("CI")
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="frame", leave=False, disable=not enabled)


def animate(results, out_dir: str | Path, fps: float = 10.0, z_up: bool = False, dpi: int = 80,
            progress: bool | None = None, mp4: bool | None = None, gif: bool = True) -> list[Path]:
    """Write ``animation.gif`` (and ``animation.mp4`` with ffmpeg) of the run into ``out_dir``.

    ``mp4``: None = where ffmpeg is found, True = required, False = never.
    """
    out_dir = Path(out_dir)
    ffmpeg = shutil.which("ffmpeg")
    if mp4 and ffmpeg is None:
        raise RuntimeError("animation.mp4 needs an ffmpeg executable on PATH (the GIF does not)")
    mp4 = ffmpeg is not None if mp4 is None else mp4
    t = results.t
    frame_times = np.arange(t[0], t[-1] + 1e-9, 1.0 / fps)
    ks = np.clip(np.searchsorted(t, frame_times - 1e-9), 0, len(t) - 1)
    stage = _Stage.of(results, z_up, dpi)
    tmp_mp4 = out_dir / f".animation.mp4.{os.getpid()}.tmp"
    proc = None
    if mp4 and ffmpeg is not None:
        proc = subprocess.Popen([ffmpeg, "-loglevel", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgba",
                                 "-s", f"{stage.width}x{stage.height}", "-r", f"{fps:g}", "-i", "-",
                                 "-pix_fmt", "yuv420p", "-vcodec", "libx264", "-f", "mp4", str(tmp_mp4)],
                                stdin=subprocess.PIPE)
    bar = _progress(len(ks), progress, "rendering animation")
    try:
        frames = _render_frames(stage, results, ks, gif, proc, bar)
    finally:
        bar.close()
        plt.close(stage.fig)
        if proc is not None and proc.stdin is not None:
            proc.stdin.close()
            proc.wait()
    written = []
    if gif and frames:
        path = out_dir / "animation.gif"
        with atomic_path(path) as tmp:
            frames[0].save(tmp, format="GIF", save_all=True, append_images=frames[1:],
                           duration=int(round(1000 / fps)), loop=0, optimize=False)
        written.append(path)
    if proc is not None:
        if proc.returncode != 0:
            tmp_mp4.unlink(missing_ok=True)
            raise RuntimeError(f"ffmpeg failed (exit {proc.returncode}) writing animation.mp4")
        os.replace(tmp_mp4, out_dir / "animation.mp4")
        written.append(out_dir / "animation.mp4")
    return written


@dataclass
class _Stage:
    """The figure of the animation: what never changes, rendered once into ``background``, and the
    artists each frame redraws on top of it (the path line, the clock)."""

    fig: Any
    ax: Any
    canvas: FigureCanvasAgg
    background: Any
    path_line: Any
    clock: Any
    view: Any
    width: int            # even sizes for yuv420p
    height: int

    @classmethod
    def of(cls, results, z_up: bool, dpi: int) -> _Stage:
        view = scene_view(results)
        fig = plt.figure(figsize=(6.4, 5.4), dpi=dpi)
        ax = fig.add_subplot(projection="3d")
        _static(ax, results, view, z_up)
        ax.set_title("Vehicle, its path and the desired region", fontsize="small")
        caption(fig, results)
        fig.legend(handles=_legend_handles(results), loc="lower center", ncol=2, frameon=False, fontsize="x-small")
        fig.subplots_adjust(left=0.0, right=0.95, bottom=0.12, top=0.95)
        (path_line,) = ax.plot([], [], [], color=PATH_COLOR, lw=1.3, animated=True)
        clock = fig.text(0.03, 0.93, "", fontsize="medium", family="monospace", gid="clock", animated=True)
        # the view never changes, so the axes, labels, legend and pipe are rendered once and each frame
        # only draws what moves on top of that background (tick labels are most of a 3-D frame's cost)
        canvas = fig.canvas
        if not isinstance(canvas, FigureCanvasAgg):   # every raster backend (agg, TkAgg, QtAgg, macosx) is one
            plt.close(fig)
            raise RuntimeError(f"the animation needs an Agg-based matplotlib backend, not {type(canvas).__name__}")
        canvas.draw()
        width, height = canvas.get_width_height()
        return cls(fig, ax, canvas, canvas.copy_from_bbox(fig.bbox), path_line, clock, view,
                   width - width % 2, height - height % 2)


def _render_frames(stage: _Stage, results, ks, gif: bool, proc, bar) -> list:
    """Draw the frame of each output index in ``ks``: to GIF frames (returned) and to ffmpeg's stdin."""
    t, eta = results.t, results.eta
    S_all = scaling_matrices(results.config, t[ks])
    radius = results.config.vehicle.hull_radius
    ax, canvas = stage.ax, stage.canvas
    frames = []
    dynamic: list = []
    for i, k in enumerate(ks):
        for artist in dynamic:
            artist.remove()
        canvas.restore_region(stage.background)
        stage.path_line.set_data_3d(eta[:k + 1, 0], eta[:k + 1, 1], eta[:k + 1, 2])
        dynamic = draw_regions(ax, results.config, results.outputs["eta_o"][k], S_all[i], stage.view, REGION_COLOR)
        dynamic += draw_vehicle(ax, eta[k], radius)
        for artist in [stage.path_line, *dynamic]:
            if hasattr(artist, "do_3d_projection"):
                artist.do_3d_projection()
            ax.draw_artist(artist)
        stage.clock.set_text(f"t = {t[k]:6.2f} s")
        stage.fig.draw_artist(stage.clock)
        rgba = np.asarray(canvas.buffer_rgba())[:stage.height, :stage.width]
        if gif:
            frames.append(Image.fromarray(rgba[..., :3]).quantize(colors=96, method=Image.Quantize.FASTOCTREE))
        if proc is not None and proc.stdin is not None:
            proc.stdin.write(np.ascontiguousarray(rgba).tobytes())
        bar.update(1)
    return frames
