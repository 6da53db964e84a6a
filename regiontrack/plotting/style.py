"""Looks shared by every figure: the paper and screen styles, mathtext labels, captions, saving."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from ..atomic import atomic_path  # noqa: E402

__all__ = ["STYLES", "use_style", "error_label", "parameter_label", "caption", "save",
           "COORD_TEX", "VELOCITY_TEX", "FORCE_TEX"]

#: rcParams and resolution per style
STYLES: dict[str, dict[str, Any]] = {
    "screen": {"dpi": 110, "rc": {"font.size": 10, "axes.titlesize": 11, "legend.fontsize": 9,
                                  "axes.grid": True, "grid.alpha": 0.3, "lines.linewidth": 1.4,
                                  "mathtext.fontset": "dejavusans"}},
    "paper": {"dpi": 300, "rc": {"font.family": "serif", "font.serif": ["DejaVu Serif"], "font.size": 8,
                                 "axes.titlesize": 9, "legend.fontsize": 7, "axes.grid": True,
                                 "grid.alpha": 0.25, "lines.linewidth": 1.0, "mathtext.fontset": "cm",
                                 "axes.linewidth": 0.6, "xtick.direction": "in", "ytick.direction": "in"}},
}

COORD_TEX = {"x": "x", "y": "y", "z": "z", "phi": r"\phi", "theta": r"\theta", "psi": r"\psi"}
VELOCITY_TEX = {"u": "u", "v": "v", "w": "w", "p": "p", "q": "q", "r": "r"}
FORCE_TEX = {"X": "X", "Y": "Y", "Z": "Z", "K": "K", "M": "M", "N": "N"}
_PARAMETER_TEX = {"m_T": "m_T", "I_T": "I_T", "d_Lt": "d_{Lt}", "d_Qh": "d_{Qh}", "d_Qz": "d_{Qz}",
                  "d_Lr": "d_{Lr}", "d_Qr": "d_{Qr}", "W_minus_B": "(W-B)", "xgW_minus_xbB": "(x_gW-x_bB)",
                  "ygW_minus_ybB": "(y_gW-y_bB)", "zgW_minus_zbB": "(z_gW-z_bB)"}


@contextlib.contextmanager
def use_style(style: str):
    """``with use_style('paper'):`` figures made inside get the style's rcParams."""
    if style not in STYLES:
        raise ValueError(f"unknown style {style!r}; use one of {', '.join(STYLES)}")
    with plt.rc_context(STYLES[style]["rc"]):
        yield STYLES[style]


def error_label(c: str, unit: str) -> str:
    """'$\\phi - \\phi_o$ [rad]'."""
    tex = COORD_TEX[c]
    return f"${tex} - {tex}_o$ [{unit}]"


def parameter_label(name: str) -> str:
    """'$\\hat{m}_T / m_T$' for a known ODIN parameter, else the name in roman type."""
    tex = _PARAMETER_TEX.get(name, r"\mathrm{" + name.replace("_", r"\_") + "}")
    return f"${tex}$"


def caption(fig, results, extra: str = "") -> None:
    """A small grey line at the bottom: which config, which version, how the run ended."""
    from .. import __version__

    config = results.config
    text = f"config {config.name}" if config is not None else "config unknown"
    text += f"  ·  regiontrack {__version__}  ·  status {results.status}"
    if extra:
        text += f"  ·  {extra}"
    fig.text(0.005, 0.004, text, fontsize="x-small", color="0.45", ha="left", va="bottom", gid="caption")


def save(fig, stem: Path, formats, dpi: int, title: str, results) -> list[Path]:
    """Write ``stem.<ext>`` for each format atomically, with the config in the file metadata."""
    config = results.config
    description = f"regiontrack run of config {config.name}" if config is not None else "regiontrack run"
    if config is not None and config.description:
        description += f": {config.description}"
    written = []
    for ext in formats:
        path = stem.with_suffix(f".{ext}")
        if ext == "pdf":
            metadata = {"Title": title, "Subject": description, "Creator": "regiontrack"}
        elif ext == "svg":
            metadata = {"Title": title, "Description": description, "Creator": "regiontrack"}
        else:
            metadata = {"Title": title, "Description": description, "Software": "regiontrack"}
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=dpi, format=ext, metadata=metadata)
        written.append(path)
    return written
