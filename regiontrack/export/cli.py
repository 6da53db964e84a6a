"""``regiontrack codegen``: the command line of the firmware export."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from .errors import EmbeddedExportError, OutDirRefused
from .exporter import export_controller

__all__ = ["build_parser", "main", "run_args"]


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    """The command-line options; fills ``parser`` (e.g. a CLI subparser) if given."""
    parser = parser or argparse.ArgumentParser(prog="regiontrack codegen")
    parser.description = (
        "Write the controller of CONFIG as plain C99 (no heap, no CasADi at run time) with an API, "
        "the plant and an RK4 step for software-in-the-loop tests, an example, Makefile, "
        "CMakeLists.txt and README.md, then build and measure it.")
    parser.add_argument("config", help="experiment config (YAML)")
    parser.add_argument("--out", "-o", required=True, help="folder to write")
    parser.add_argument("--precision", choices=("double", "float"), default="double",
                        help="casadi_real of the generated code (float: single-precision FPUs such as Cortex-M4F)")
    parser.add_argument("--target", choices=("host", "cortex-m4f"), default="host",
                        help="default goal of the exported Makefile (both are always available)")
    parser.add_argument("--no-measure", action="store_true",
                        help="only write the files: no build, checks or numbers in README.md")
    parser.add_argument("--no-emulate", action="store_true", help="do not run the Cortex-M4F program under QEMU")
    parser.add_argument("--verify", action="store_true",
                        help="also run the Python runner and compare the example's trajectory with it")
    parser.add_argument("--states", type=int, default=100, help="random states of the tau check (default 100)")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.add_argument("--force", action="store_true",
                        help="write into a non-empty folder that is not a previous export (same-named files are "
                             "overwritten; nothing else is touched)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``regiontrack codegen`` / ``codegen/export_controller.py``; returns the exit status."""
    return run_args(build_parser().parse_args(None if argv is None else list(argv)))


def run_args(args: argparse.Namespace) -> int:
    """Run the exporter for options parsed by :func:`build_parser` (e.g. as a CLI subcommand).

    Exit status: 0 on success, 1 if a build or check failed, 2 for bad arguments or an invalid config.
    """
    from ..config import ConfigError

    if args.states < 1:
        print("error: --states must be at least 1", file=sys.stderr)
        return 2
    try:
        report = export_controller(args.config, Path(args.out), precision=args.precision, target=args.target,
                                   measure=not args.no_measure, emulate=not args.no_emulate,
                                   verify_trajectory=args.verify, states=args.states, force=args.force)
    except (ConfigError, FileNotFoundError, OutDirRefused) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except EmbeddedExportError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(report.json_data(), indent=2))
    else:
        print(report.summary())
    failed = report.symbols_ok is False or report.arm_symbols_ok is False or (
        report.m4 is not None and report.m4.get("exit_status") != 0)
    return 1 if failed else 0
