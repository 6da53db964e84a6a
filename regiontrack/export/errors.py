"""The errors of the firmware export."""

from __future__ import annotations

__all__ = ["EmbeddedExportError", "OutDirRefused"]


class EmbeddedExportError(RuntimeError):
    """Building or checking the exported C code failed; the message has the tool output."""


class OutDirRefused(ValueError):
    """``--out`` is a file, or a non-empty folder that is not a previous export (without --force)."""
