"""The ``regiontrack`` command line: run, plot, validate, codegen, cache.

Exit status: 0 success, 1 a run that diverged or failed (results kept),
2 a bad config or bad arguments (a message naming the key, no traceback),
3 the machine cannot build (no C compiler, a bad ``CC``, a compiler that fails,
no cache folder, a full disk), 130 interrupted by Ctrl-C, SIGTERM or SIGHUP
(results kept).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .config import ConfigError, load_config

EPILOG = """\
examples:
  regiontrack run configs/cube.yaml                 # results in results/cube/
  regiontrack run configs/paper_pipe.yaml --out out/pipe --pdf
  regiontrack run configs/cube.yaml --set 'controller.Kv[0]=300' --duration 20
  regiontrack plot results/cube --style paper --format pdf --animate
  regiontrack validate configs/my_experiment.yaml   # list every problem at once
  regiontrack codegen configs/cube.yaml --out build/ctrl --precision float --target cortex-m4f
  regiontrack sweep configs/sweeps/cube_initial_poses.yaml --out results/sweeps/cube --workers 2
  regiontrack study energy --quick                  # does region tracking save energy? (reduced study)
  regiontrack pil configs/cube.yaml --duration 1 --precision float

A config is YAML: vehicle parameters, adapted parameters, gains, the moving
reference eta_o(t) and scaling S(t) as expressions of t, a list of regions,
the initial state and the integrator. See configs/*.yaml (every key commented)
and README.md.
"""


def _parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = argparse.ArgumentParser(
        prog="regiontrack",
        description="Adaptive region tracking control for AUVs (Li, Hou & Cheah, ICARCV 2010) "
                    "with CasADi-generated, compiled C.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"regiontrack {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for command in COMMANDS.values():
        command.add_parser(sub)
    return parser


def _add_run(sub) -> None:
    run = sub.add_parser("run", help="simulate a config; write results, metrics and figures",
                         description="Simulate CONFIG and write results.npz, metrics.json, "
                                     "config.resolved.yaml and PNG figures to --out.")
    run.add_argument("config", help="YAML experiment file")
    run.add_argument("--out", help="output folder (default: results/<config name>)")
    run.add_argument("--pdf", action="store_true", help="also write PDF figures")
    run.add_argument("--no-plots", action="store_true", help="skip the figures")
    run.add_argument("--cache-dir", help="compiled-C cache (default: ~/.cache/regiontrack or $REGIONTRACK_CACHE)")
    run.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    run.add_argument("--fast-build", action="store_true",
                     help="compile at -O1 (outputs -O0) instead of -O3 (-O1): a faster first build of a large "
                          "model, somewhat slower steps")
    run.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
                     help="override a config value (repeatable); KEY is a path as in error messages "
                          "(controller.Kv[0], regions[1].radius), VALUE is YAML ([1, 2], 0.5, true)")
    run.add_argument("--duration", type=float, metavar="SECONDS",
                     help="simulated time (shorthand for --set simulation.duration=SECONDS)")
    run.add_argument("--animate", action="store_true",
                     help="also write animation.gif (and .mp4 where ffmpeg is); see regiontrack plot --animate")
    run.add_argument("--compress", action="store_true",
                     help="deflate results.npz (~20%% smaller, ~15x slower to write)")


def _add_plot(sub) -> None:
    plot = sub.add_parser("plot", help="re-render the figures of a saved run (no re-run)",
                          description="Render the figures (and optionally an animation) of the run saved in DIR "
                                      "(results.npz and config.resolved.yaml) into DIR, without re-running it.")
    plot.add_argument("dir", help="a run's output folder (as written by regiontrack run)")
    plot.add_argument("--only", action="append", metavar="NAME",
                      help="only this figure (repeatable; e.g. errors, snapshots, forces, lyapunov)")
    plot.add_argument("--format", action="append", choices=("png", "pdf", "svg"), dest="formats",
                      help="file format (repeatable; default png)")
    plot.add_argument("--style", choices=("paper", "screen"), default="screen",
                      help="paper: serif, print sizes, 300 dpi; screen (default): larger type, 110 dpi")
    plot.add_argument("--z-up", action=argparse.BooleanOptionalAction, default=None,
                      help="draw the NED z axis increasing upward, as the paper's figures do "
                           "(default: the config's plots.z_up; else depth increases downward)")
    plot.add_argument("--animate", action="store_true",
                      help="also write animation.gif (Pillow) and animation.mp4 where ffmpeg is present")
    plot.add_argument("--fps", type=float, default=10.0, help="animation frames per simulated second (default 10)")
    plot.add_argument("--out", help="folder for the figures (default: DIR)")


def _add_validate(sub) -> None:
    sub.add_parser("validate", help="check a config or a sweep file and report every problem at once"
                   ).add_argument("config")


def _add_sweep(sub) -> None:
    from .sweep.cli import add_parser

    add_parser(sub)


def _add_cache(sub) -> None:
    cache = sub.add_parser("cache", help="show or prune the compiled-C cache",
                           description="The compiled-C cache (content-hashed; default ~/.cache/regiontrack or "
                                       "$REGIONTRACK_CACHE).")
    cache.add_argument("action", choices=("info", "prune"))
    cache.add_argument("--cache-dir", help="cache folder (default: ~/.cache/regiontrack or $REGIONTRACK_CACHE)")
    cache.add_argument("--older-than", type=float, metavar="DAYS", default=30.0,
                       help="prune: remove entries unused for more than DAYS days (default 30)")
    cache.add_argument("--all", action="store_true", help="prune: remove every entry")


def _add_codegen(sub) -> None:
    from .export import build_parser

    build_parser(sub.add_parser("codegen", help="export a standalone C controller for embedded targets"))


def _add_study(sub) -> None:
    from .study.energy import build_parser

    study = sub.add_parser("study", help="run a study and write its report (energy)",
                           description="Studies that run many simulations and write a report to benchmarks/results.")
    studies = study.add_subparsers(dest="study", metavar="STUDY")
    build_parser(studies.add_parser(
        "energy", help="does region tracking save energy? (region, scheduled damping, point, PD+g, SMC, STSMC)",
        description="Region tracking (paper law and scheduled damping) against adaptive point tracking, PD + g, "
                    "SMC and super-twisting SMC in currents of 0-0.3 m/s; writes energy.md, energy.csv, "
                    "energy_summary.json and figures."))


def _add_pil(sub) -> None:
    from .export.pil import build_parser

    build_parser(sub.add_parser("pil", help="processor-in-the-loop: the exported controller on the emulated "
                                            "Cortex-M4F"))


def _report_config_error(exc: ConfigError, path: str | None) -> int:
    if exc.source is None and path:   # found while building: name the file too
        exc = ConfigError(exc.problems, path)
    print(f"error: {exc}", file=sys.stderr)
    return 2


def _summary(metrics: dict) -> str:
    if "fleet" in metrics:
        from .fleet.metrics import fleet_summary

        return fleet_summary(metrics)
    lines = [f"status: {metrics['status']}  simulated {metrics['simulated_s']:.3g} s"]
    tol = metrics["entry_tolerance"]
    for label, m in metrics["region_functions"].items():
        if m["settle_s"] is None:
            lines.append(f"  {label:24s} not inside (tol {tol:g}) at the end of the run")
        else:
            lines.append(f"  {label:24s} inside (tol {tol:g}) from {m['settle_s']:.2f} s to the end")
    peak = metrics["peak_abs_tau"]
    lines.append("  peak |tau|: " + ", ".join(f"{k} {v:.3g}" for k, v in peak.items()))
    lyapunov = metrics["lyapunov"]
    v_check = lyapunov["non_increasing"] if lyapunov.get("applicable", True) else "n/a (eq. 22 does not apply)"
    lines.append(f"  peak speed {metrics['peak_speed_m_s']:.3g} m/s;  V non-increasing: {v_check}")
    if "pipe_clearance" in metrics:
        c = metrics["pipe_clearance"]
        lines.append(f"  min pipe clearance {c['min_m']:.3f} m at t = {c['at_s']:.2f} s")
    integrator = metrics.get("integrator", {})
    if integrator.get("switches") is not None:
        d = integrator["dop853"]
        line = f"  {integrator['method']}: DOP853 {d['accepted_steps']} steps ({d['rejected_steps']} rejected)"
        if "bdf" in integrator:
            line += f", CVODES BDF {integrator['bdf']['steps']} steps"
        line += "; switches: " + (", ".join(f"to {s['to']} at {s['t_s']:.3g} s" for s in integrator["switches"])
                                  or "none")
        lines.append(line)
    lines.append(wall_time_line(metrics["wall_time_s"]))
    return "\n".join(lines)


def wall_time_line(w: dict) -> str:
    """The summary's line of build, compile and simulate times."""
    return (f"  wall time: build {w.get('build', 0):.2f} s, compile {w.get('compile', 0):.2f} s "
            f"(cache hit: {bool(w.get('cache_hit'))}), simulate {w.get('simulate', 0):.2f} s")


def _cache(args) -> int:
    from .compiled import cache_info, prune_cache

    if args.action == "info":
        info = cache_info(args.cache_dir)
        def age(seconds):
            return "-" if seconds is None else f"{seconds / 86400:.1f} days"

        print(f"{info['path']}: {info['entries']} entries, {info['bytes'] / 2**20:.1f} MiB, "
              f"{info['orphans']} orphaned files; last used: newest {age(info['newest_s'])} ago, "
              f"oldest {age(info['oldest_s'])} ago")
        return 0
    if args.older_than < 0:
        print("error: --older-than must be >= 0 days", file=sys.stderr)
        return 2
    done = prune_cache(args.cache_dir, older_than_days=args.older_than, everything=args.all)
    print(f"{done['path']}: removed {done['entries_removed']} entries and {done['files_removed']} orphaned "
          f"files, freed {done['bytes_freed'] / 2**20:.1f} MiB")
    return 0


def _stop_like_ctrl_c(signum, frame):
    raise KeyboardInterrupt


def _environment_message(exc: BaseException) -> str:
    """One line for a build problem of the machine, naming the fix."""
    from .compiled import CompilationError

    if isinstance(exc, CompilationError):
        text = exc.stderr or str(exc)
        if "No space left" in text:
            return f"no space left on the device while compiling {exc.source_path}: free space or set REGIONTRACK_CACHE"
        first = next((line for line in text.splitlines() if line.strip()), "failed")
        return (f"the C compiler failed ({first.strip()[:200]}); source {exc.source_path}; check CC and the "
                "compiler installation")
    if isinstance(exc, OSError):
        return f"{exc.strerror or exc}: {exc.filename or ''} (free space, or point REGIONTRACK_CACHE / --out elsewhere)"
    return str(exc).splitlines()[0]


def _plot(args) -> int:
    from .plotting import figure_names, plot_run
    from .results import ResultsFormatError, load_results

    try:
        results = load_results(args.dir)
    except ResultsFormatError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if results.config is None:
        print(f"error: {args.dir}: the run's config is unknown (no config.resolved.yaml); cannot draw its regions",
              file=sys.stderr)
        return 2
    known = figure_names(results)
    unknown = [n for n in args.only or [] if n not in known]
    if unknown:
        print(f"error: --only {', '.join(unknown)}: no such figure for this run (it has: {', '.join(known)})",
              file=sys.stderr)
        return 2
    written = plot_run(results, Path(args.out) if args.out else Path(args.dir), only=args.only,
                       formats=tuple(args.formats or ("png",)), style=args.style, z_up=args.z_up,
                       animate=args.animate, fps=args.fps)
    for path in written:
        print(path)
    return 0


def main(argv: list[str] | None = None) -> int:
    import signal
    import threading

    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    previous = {}
    if threading.current_thread() is threading.main_thread():
        # SIGTERM and SIGHUP stop like Ctrl-C (results kept); the simulator honours them between chunks
        for name in ("SIGTERM", "SIGHUP"):
            if hasattr(signal, name):
                previous[name] = signal.signal(getattr(signal, name), _stop_like_ctrl_c)
    try:
        return _dispatch(args, parser)
    finally:
        for name, handler in previous.items():
            signal.signal(getattr(signal, name), handler)


def _validate(args) -> int:
    from .sweep import is_sweep_file

    if is_sweep_file(args.config):
        from .sweep.cli import validate

        return validate(args.config)
    config = load_config(args.config)
    from .diagnosis import plausibility_warnings, run_size_warnings
    from .system import build

    system = build(config)  # the checks that need the expressions (linearity, region interior)
    for warning in plausibility_warnings(system):
        print(f"warning: {args.config}: {warning}", file=sys.stderr)
    if config.fleet is not None:   # a run would integrate the group
        from .fleet import build_fleet, packing_warnings

        group = build_fleet(config)
        for warning in packing_warnings(config):
            print(f"warning: {warning}", file=sys.stderr)
        size_warnings = run_size_warnings(config, group)
    else:
        size_warnings = run_size_warnings(config, system)
    for warning in size_warnings:
        print(f"warning: {args.config}: {warning}", file=sys.stderr)
    print(f"{args.config}: ok ({config.name}, {len(config.regions)} region entries, "
          f"integrator {config.simulation.integrator})")
    return 0


def _run(args) -> int:
    from .experiment import run_experiment

    overrides = list(args.overrides) + ([f"simulation.duration={args.duration!r}"]
                                        if args.duration is not None else [])
    config = load_config(args.config, overrides)
    out = Path(args.out) if args.out else Path("results") / config.name
    result = run_experiment(config, out, plots=not args.no_plots, pdf=args.pdf,
                            cache_dir=args.cache_dir, progress=False if args.quiet else None,
                            fast_build=args.fast_build, compress=args.compress, overrides=overrides,
                            warn=lambda text: print(f"warning: {args.config}: {text}", file=sys.stderr))
    if result.integrator_note:
        print(f"note: {result.integrator_note}", file=sys.stderr)
    if args.animate and len(result.results.t) > 1:
        from .plotting import animate

        result.figures += animate(result.results, out, progress=False if args.quiet else None)
    if not args.quiet:
        print(_summary(result.metrics))
        print(f"wrote {out}/results.npz, metrics.json, config.resolved.yaml"
              + (f" and {len(result.figures)} figures" if result.figures else ""))
    status = result.results.status
    if status != "completed":
        print(f"{status}: {result.results.message}", file=sys.stderr)
        return 130 if status == "interrupted" else 1
    return 0


def _sweep(args) -> int:
    from .sweep.cli import run_args

    return run_args(args)


def _study(args) -> int:
    if args.study is None:
        print("error: name a study: regiontrack study energy [--quick]", file=sys.stderr)
        return 2
    from .study.energy import main as energy_main

    return energy_main(args=args)


def _codegen(args) -> int:
    from .export import run_args

    return run_args(args)


def _pil(args) -> int:
    from .export.pil import run_args

    return run_args(args)


@dataclass(frozen=True)
class Command:
    """A subcommand: how its arguments are added to the parser and what runs it (-> exit status)."""

    add_parser: Callable[[Any], None]
    run: Callable[[argparse.Namespace], int]


#: the subcommands, in the order ``regiontrack --help`` lists them
COMMANDS: dict[str, Command] = {
    "run": Command(_add_run, _run),
    "plot": Command(_add_plot, _plot),
    "validate": Command(_add_validate, _validate),
    "sweep": Command(_add_sweep, _sweep),
    "cache": Command(_add_cache, _cache),
    "codegen": Command(_add_codegen, _codegen),
    "study": Command(_add_study, _study),
    "pil": Command(_add_pil, _pil),
}


def _dispatch(args, parser) -> int:
    """Run the subcommand; every failure becomes a message and a documented exit status."""
    import errno

    from .compiled import CompilationError, EnvironmentProblem

    try:
        return COMMANDS[args.command].run(args)
    except ConfigError as exc:
        return _report_config_error(exc, getattr(args, "config", None))
    except (EnvironmentProblem, CompilationError) as exc:
        print(f"error: {_environment_message(exc)}", file=sys.stderr)
        return 3
    except OSError as exc:   # e.g. --out names a file, an unwritable --cache-dir
        if exc.errno in (errno.ENOSPC, errno.EDQUOT):
            print(f"error: {_environment_message(exc)}", file=sys.stderr)
            return 3
        where = f": {exc.filename}" if exc.filename else ""
        print(f"error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 2
    except (ArithmeticError, RecursionError, MemoryError) as exc:   # a safety net: never a traceback
        print(f"error: {getattr(args, 'config', '')}: the config's numbers cannot be handled "
              f"({type(exc).__name__}: {str(exc)[:200]})", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
