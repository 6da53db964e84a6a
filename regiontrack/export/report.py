"""What an export wrote and measured: :class:`ExportReport`, the content of ``export.json``."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["EXPORT_MARKER", "ExportReport"]

#: the ``generator`` entry of export.json that marks a folder as this exporter's
EXPORT_MARKER = "regiontrack codegen"


@dataclass
class ExportReport:
    """What :func:`~regiontrack.export.export_controller` wrote and measured (None: not measured, see
    ``messages``).  ``about`` holds the facts of the config the README states besides the measurements
    (description, versions, step and duration, the parameter table, the documented tolerances)."""

    out_dir: Path
    config_name: str
    precision: str
    target: str
    files: list[str] = field(default_factory=list)
    parameter_names: list[str] = field(default_factory=list)
    work: dict[str, dict[str, int]] = field(default_factory=dict)
    operations: dict[str, int] = field(default_factory=dict)
    host_build: bool | None = None
    host_compiler: str | None = None
    host_ns_per_call: float | None = None
    symbols_ok: bool | None = None
    tau_check: dict[str, Any] | None = None
    arm_compiler: str | None = None
    arm_sizes: dict[str, dict[str, int]] | None = None
    arm_controller_size: dict[str, int] | None = None
    arm_footprint: dict[str, int] | None = None
    arm_stack: dict[str, int] | None = None
    arm_symbols_ok: bool | None = None
    m4: dict[str, Any] | None = None
    trajectory: dict[str, Any] | None = None
    messages: list[str] = field(default_factory=list)
    seconds: float = 0.0
    about: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["out_dir"] = str(self.out_dir)
        return data

    def json_data(self) -> dict[str, Any]:
        """The content of export.json: :meth:`to_dict` as JSON types, without the per-state errors."""
        data = self.to_dict()
        if data.get("tau_check"):
            data["tau_check"].pop("per_state_rel", None)
        data["generator"] = EXPORT_MARKER
        return json.loads(json.dumps(data, default=str))

    def summary(self) -> str:
        """A few lines for the terminal."""
        lines = [f"exported {self.config_name!r} ({self.precision}, target {self.target}) to {self.out_dir}"]
        if self.host_build:
            lines.append("  host build: OK (-std=c99 -Wall -Wextra -Werror -pedantic)")
        if self.symbols_ok is not None:
            lines.append(f"  symbols: {'OK' if self.symbols_ok else 'FAILED'}")
        if self.tau_check:
            lines.append(f"  tau vs CasADi at {self.tau_check['states']} states: max relative error "
                         f"{self.tau_check['max_rel']:.3g}")
        if self.host_ns_per_call is not None:
            lines.append(f"  host: {self.host_ns_per_call:.0f} ns per controller call (median)")
        if self.arm_controller_size:
            s = self.arm_controller_size
            lines.append(f"  Cortex-M4F controller objects: .text {s['text']} B, .data {s['data']} B, "
                         f".bss {s['bss']} B")
        if self.m4:
            if self.m4.get("instructions_per_call_exact") is not None:
                lines.append(f"  emulated Cortex-M4F: {self.m4['instructions_per_call_exact']} instructions per "
                             "call (instructions, not cycles)")
            if self.m4.get("max_rel_vs_reference") is not None:
                lines.append(f"  emulated tau vs CasADi: max relative error {self.m4['max_rel_vs_reference']:.3g}")
        if self.trajectory:
            lines.append(f"  trajectory vs Python runner: max |position error| "
                         f"{self.trajectory['max_abs_position']:.3g} m")
            if self.trajectory.get("plain"):
                lines.append(f"  (without compensated summation, make run-plain: "
                             f"{self.trajectory['plain']['max_abs_position']:.3g} m)")
        lines += [f"  note: {m}" for m in self.messages]
        return "\n".join(lines)
