"""``regiontrack sweep`` and ``regiontrack validate SWEEP.yaml`` (wired into :mod:`regiontrack.cli`)."""

from __future__ import annotations

import sys
from typing import Any

__all__ = ["add_parser", "run_args", "validate"]


def add_parser(sub) -> None:
    p = sub.add_parser(
        "sweep", help="run a sweep file: many runs of a config, batched in compiled C",
        description="Expand SWEEP (a base config and axes over key paths), run every run on a process pool "
                    "or a Dask cluster and write runs/*.parquet, runs.csv, summary.md and figures to --out. "
                    "See docs/sweeps.md.")
    p.add_argument("sweep", help="sweep YAML file (a mapping with a 'base' key)")
    p.add_argument("--out", help="output folder (default: results/sweeps/<sweep name>)")
    p.add_argument("--workers", type=int, help="processes (default: all cores); 1 runs in this process")
    p.add_argument("--dask", metavar="local|tcp://HOST:PORT",
                   help="run on a Dask LocalCluster of --workers processes, or on the scheduler at this address")
    p.add_argument("--resume", action="store_true", help="run only the runs missing from --out")
    p.add_argument("--batch", type=int, help="runs per unit of work and per call into C (default: about 4 "
                                             "batches per worker, at most 32)")
    p.add_argument("--map", default="auto", choices=("auto", "serial", "thread", "openmp"),
                   help="how a batch's runs are evaluated inside C (default auto: openmp when each worker has "
                        "two cores or more to itself, else serial; see benchmarks/sweep.py)")
    p.add_argument("--save-trajectories", action="store_true",
                   help="also write each run's trajectory to --out/trajectories (every --decimate-th sample)")
    p.add_argument("--decimate", type=int, default=10, help="keep every N-th sample of saved trajectories")
    p.add_argument("--cache-dir", help="compiled-C cache (default: ~/.cache/regiontrack or $REGIONTRACK_CACHE)")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary")


def validate(path: str) -> int:
    from .spec import load_sweep_file

    sweep = load_sweep_file(path)
    kinds = [f"{len(getattr(sweep.spec, k))} {k}" for k in ("grid", "zip", "random") if getattr(sweep.spec, k)]
    print(f"{path}: ok (sweep {sweep.name}, {len(sweep)} runs; axes: {', '.join(kinds) or 'none'}; "
          f"base {sweep.spec.base if isinstance(sweep.spec.base, str) else '(inline)'})")
    return 0


def run_args(args) -> int:
    from pathlib import Path

    from .runner import run_sweep
    from .spec import load_sweep_file

    sweep = load_sweep_file(args.sweep)
    out = Path(args.out) if args.out else Path("results") / "sweeps" / sweep.name
    result = run_sweep(sweep, out, workers=args.workers, dask=args.dask, resume=args.resume, batch=args.batch,
                       map_mode=args.map, save_trajectories=args.save_trajectories, decimate=args.decimate,
                       cache_dir=args.cache_dir, progress=False if args.quiet else None)
    s = result.stats
    frame: Any = result.frame   # a pandas DataFrame (pandas has no type information here)
    if not args.quiet:
        counts = ", ".join(f"{n} {k}" for k, n in frame["status"].value_counts().items()) if len(frame) else "none"
        print(f"sweep {sweep.name}: {s['runs_done']} runs in {s['wall_s']:.1f} s ({s['runs_per_s']} runs/s, "
              f"{s['backend']}, batches of {s['batch']}); {len(frame)} of {len(sweep)} rows in {out} ({counts})")
        if (out / "summary.md").is_file():
            print(f"wrote {out}/runs/*.parquet, runs.csv, summary.md and figures")
    if result.status == "interrupted":
        print(f"interrupted: {len(frame)} finished rows kept; continue with --resume", file=sys.stderr)
        return 130
    if result.status == "incomplete":
        print(f"incomplete: {len(s['lost_runs'])} runs lost to failing workers; run again with --resume",
              file=sys.stderr)
        return 1
    return 0
