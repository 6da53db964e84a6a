"""A run's row: run id, seed, every override (vectors one column per entry), status, message
and every metric of metrics.json flattened (``all_inside.settle_s``, ``peak_abs_tau.X`` ...)."""

from __future__ import annotations

import json
import math

__all__ = ["flatten_metrics", "override_columns", "make_row"]

#: metrics that are prose, or recorded elsewhere in the row
_SKIPPED_METRICS = {"status", "message", "wall_time_s", "regiontrack_version", "entry_tolerance_meaning",
                    "peaks_note"}


def flatten_metrics(metrics: dict, prefix: str = "") -> dict:
    """metrics.json as flat columns: ``all_inside.settle_s``, ``peak_abs_tau.X`` ... (None -> NaN)."""
    out = {}
    for key, value in metrics.items():
        if not prefix and key in _SKIPPED_METRICS:
            continue
        if not prefix and key == "reduced":     # a reducer's columns, named as it names them
            out.update(flatten_metrics(value, "\0"))
            continue
        name = key if prefix == "\0" else (f"{prefix}.{key}" if prefix else key)
        if isinstance(value, dict):
            out.update(flatten_metrics(value, name))
        elif isinstance(value, str):
            continue                      # notes and rules: prose, the same in every row
        elif isinstance(value, bool):
            out[name] = value
        elif value is None:
            out[name] = math.nan
        elif isinstance(value, (int, float)):
            out[name] = float(value)
    return out


def override_columns(overrides: dict) -> dict:
    """One column per swept scalar: ``initial_state.eta[0]`` ... for vector values."""
    out = {}
    for key, value in overrides.items():
        if isinstance(value, list) and all(isinstance(v, (int, float, str)) for v in value):
            for i, v in enumerate(value):
                out[f"{key}[{i}]"] = v
        elif isinstance(value, (list, dict)):
            out[key] = json.dumps(value)
        else:
            out[key] = value
    return out


def make_row(group_key: str, run, status: str, message: str, metrics: dict, wall: float = 0.0,
             cfg_hash: str = "") -> dict:
    """The row of one run ``(run_id, seed, overrides)`` of the group ``group_key``."""
    run_id, seed, overrides = run
    row = {"run_id": int(run_id), "seed": int(seed), "config_hash": cfg_hash, "structure": group_key,
           "status": status, "message": message}
    row.update(override_columns(overrides))
    row.update(flatten_metrics(metrics))
    row["wall_s"] = float(wall)
    return row
