"""Sweep throughput: issue 13's four speed targets measured side by side in one invocation.

    python benchmarks/sweep.py                  # 1,000 runs per variant, 2 rounds (~6 min on 2 idle cores)
    python benchmarks/sweep.py --quick          # 100 runs, 1 round (writes sweep_quick.*)
    python benchmarks/sweep.py --report-only    # re-render sweep.md and the figure from sweep.json
    python benchmarks/sweep.py --scale 10000    # 10,000 runs: is the client's memory flat? (~5 min idle)
    python benchmarks/sweep.py --scale 10000 --report-only

Runs: configs/cube.yaml (65 s, RK4 at 1 kHz, 10 ms samples) from the random initial poses of
configs/sweeps/cube_initial_poses.yaml (the first N runs).  Every variant runs in a fresh process
(so its peak resident memory is its own) with its compiled library already in the cache (a warm-up
before the clock starts); the variants take turns within each round, so the ratios are measured
side by side on the same (shared, noisy) machine.

Variants (default: the five the targets need; ``--all`` adds the others):
- ``compiled_only``: the floor: the batched compiled rollout alone (no checks, outputs or metrics),
  on the first min(N, 200) runs in one process;
- ``compiled_only_x2``: two such processes at once: how much two cores of this machine give to
  compiled code at all (the ceiling of any pool-of-2 ratio);
- ``batched_serial``: the engine in one process (``--workers 1 --map serial``, batches of 32);
- ``pool``: a process pool of 2 (``--workers 2``, default batch and ``--map auto``);
- ``dask``: a Dask LocalCluster of 2 (``--dask local --workers 2``);
- ``command``: the whole ``regiontrack sweep`` command (pool of 2, metrics, Parquet, CSV, summary and
  figures) in a child process, its resident memory sampled;
- ``--all`` adds ``simulator_loop`` (load_config, build, Simulator.run, compute_metrics per run, on
  min(N, 100) runs), ``rollout_loop`` (the engine with one run per call) and ``batched_thread`` /
  ``batched_openmp`` (one process, each ``--map`` mode).

Targets (issue 13): pool / batched_serial >= 1.6; per-run time of batched_serial beyond the
compiled simulation <= 25 %; dask / pool >= 1 / 1.3; the whole command at 1,000 runs <= 40 s.
Outputs: benchmarks/results/sweep.json (every measurement; the data), sweep.md (rendered from it
with templates/sweep.md.j2), sweep_throughput.png.

``--scale N``: ``regiontrack sweep`` of the first N runs (the whole command, a pool of ``--workers``)
in a child process, its resident memory and that of its workers sampled every 0.5 s from /proc
against finished runs.  Outputs sweep_scale_N.json, sweep_scale_N.md (templates/sweep_scale.md.j2)
and sweep_scale_N.png.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SWEEP = ROOT / "configs/sweeps/cube_initial_poses.yaml"
TARGET_VARIANTS = ["compiled_only", "compiled_only_x2", "batched_serial", "pool", "dask", "command"]
EXTRA_VARIANTS = ["simulator_loop", "rollout_loop", "batched_thread", "batched_openmp"]
VARIANTS = TARGET_VARIANTS + EXTRA_VARIANTS
BATCH = 32
FLOOR_RUNS = 200          # runs of the floor variants (a rate: fewer runs suffice)
LOOP_RUNS = 100           # runs of the Simulator loop (slow)
TEMPLATES = ROOT / "benchmarks/templates"

#: (label, numerator variant, denominator variant, kind, bound): the targets of issue 13
TARGETS = [
    ("pool of 2 / one process (batched serial)", "pool", "batched_serial", "ratio_at_least", 1.6),
    ("per-run time beyond the compiled simulation (batched serial)", "compiled_only", "batched_serial",
     "overhead_at_most", 25.0),
    ("Dask LocalCluster of 2 / pool of 2", "dask", "pool", "ratio_at_least", 1 / 1.3),
    ("the whole command, 1,000 runs (s)", "command", None, "wall_at_most", 40.0),
]


def _sweep_data(n: int, duration: float) -> dict:
    import yaml

    data = yaml.safe_load(SWEEP.read_text())
    data["base"] = str(ROOT / "configs/cube.yaml")
    data["runs"] = n
    if duration != 65.0:
        data.setdefault("overrides", {})["simulation.duration"] = duration
    return data


def _sweep(n: int, duration: float):
    from regiontrack.sweep.spec import load_sweep_file

    return load_sweep_file(_sweep_data(n, duration))


def _peak_rss_mib() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


# ----------------------------------------------------------------------------- one variant (in a child)
def _floor(n: int, duration: float) -> float:
    """Seconds for the batched compiled rollout alone over the first ``n`` runs (batches of BATCH)."""
    import numpy as np

    from regiontrack.simulation import ZeroCopyCall
    from regiontrack.sweep.engine import compile_group, group_runs

    sweep = _sweep(n, duration)
    group = group_runs(sweep, sweep.runs())[0]
    _, library = compile_group(group.config, BATCH, "serial")
    import regiontrack as rt

    system = rt.build(group.config)
    call = ZeroCopyCall(library["rollout_batch"])
    sim = system.config.simulation
    chunks = int(round(sim.duration / sim.chunk))
    start = time.perf_counter()
    for i in range(0, n, BATCH):
        xt = np.tile(np.r_[system.x0, 0.0], (BATCH, 1))
        for j, run in enumerate(group.runs[i:i + BATCH]):
            xt[j, :6] = run.overrides["initial_state.eta"]
        for _ in range(chunks):
            XT = call(xt, sim.step)[0]
            xt = XT.reshape(BATCH, -1, xt.shape[1])[:, -1].copy()
    return time.perf_counter() - start


def _simulator_loop(n: int, duration: float) -> float:
    import regiontrack as rt
    from regiontrack.metrics import compute_metrics
    from regiontrack.simulation import Simulator

    sweep = _sweep(n, duration)
    runs = sweep.runs()
    Simulator(rt.build(sweep.config_dict(runs[0])), progress=False).compile()   # the cache, before the clock
    start = time.perf_counter()
    for run in runs:
        cfg = rt.load_config(sweep.config_dict(run))
        compute_metrics(cfg, Simulator(rt.build(cfg), progress=False).run())
    return time.perf_counter() - start


ENGINE_OPTIONS = {"rollout_loop": dict(workers=1, batch=1, map_mode="serial"),
                  "batched_serial": dict(workers=1, batch=BATCH, map_mode="serial"),
                  "batched_thread": dict(workers=1, batch=BATCH, map_mode="thread"),
                  "batched_openmp": dict(workers=1, batch=BATCH, map_mode="openmp"),
                  "pool": dict(workers=2), "dask": dict(workers=2, dask="local")}


def run_variant(name: str, n: int, duration: float) -> dict:
    """Time one variant (in this process; ``command`` and ``compiled_only_x2`` start children)."""
    import regiontrack as rt
    from regiontrack.sweep.runner import auto_map_mode, default_batch

    if name in ("compiled_only", "simulator_loop"):
        runs = min(n, FLOOR_RUNS if name == "compiled_only" else LOOP_RUNS)
        wall = (_floor if name == "compiled_only" else _simulator_loop)(runs, duration)
        return {"variant": name, "runs": runs, "wall_s": wall, "runs_per_s": runs / wall,
                "client_peak_rss_mib": _peak_rss_mib()}
    if name == "compiled_only_x2":   # two floor processes at once, each on the same number of runs
        runs = min(n, FLOOR_RUNS)
        start = time.perf_counter()
        procs = [subprocess.Popen([sys.executable, __file__, "--variant", "compiled_only", "--n", str(runs),
                                   "--duration", str(duration)], stdout=subprocess.PIPE, text=True) for _ in range(2)]
        outs = [json.loads(p.communicate()[0].strip().splitlines()[-1]) for p in procs]
        wall = time.perf_counter() - start
        return {"variant": name, "runs": 2 * runs, "wall_s": wall, "runs_per_s": sum(o["runs_per_s"] for o in outs),
                "client_peak_rss_mib": max(o["client_peak_rss_mib"] for o in outs)}
    if name == "command":
        result = scale(n, 2, duration)
        return {"variant": name, "runs": n, "wall_s": result["wall_s"], "runs_per_s": result["runs_per_s"],
                "engine_wall_s": result["engine_wall_s"], "client_peak_rss_mib": result["client_rss_mib"]["max"],
                "statuses": result["statuses"]}
    options = ENGINE_OPTIONS[name]
    batch = options.get("batch") or default_batch(n, options["workers"])
    mode = options.get("map_mode") or ("serial" if "dask" in options else auto_map_mode(options["workers"]))
    with tempfile.TemporaryDirectory() as tmp:
        rt.run_sweep(_sweep(batch, duration), Path(tmp) / "warm", workers=1, batch=batch, progress=False,
                     summary=False, map_mode=mode)           # compile outside the clock
        out = rt.run_sweep(_sweep(n, duration), Path(tmp) / "out", progress=False, summary=False, **options)
    stats = out.stats
    return {"variant": name, "runs": n, "wall_s": stats["wall_s"], "runs_per_s": stats["runs_per_s"],
            "batch": stats["batch"], "map_mode": stats["map_mode"], "client_peak_rss_mib": _peak_rss_mib(),
            "statuses": out.frame["status"].value_counts().to_dict()}


def library_transport(duration: float) -> dict:
    """Time a worker's two ways to get a library: the shared cache folder vs bytes from the client."""
    from regiontrack.compiled import file_sha256, load_functions
    from regiontrack.sweep.library import compile_group, received_library

    sweep = _sweep(1, duration)
    spec, _ = compile_group(sweep.config_dict(sweep.runs()[0]), BATCH)
    data = Path(spec.path).read_bytes()
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        path = received_library(spec, data, tmp)
        load_functions(path, spec.name, spec.functions)
        bytes_s = time.perf_counter() - start
    start = time.perf_counter()
    assert file_sha256(Path(spec.path)) == spec.sha256
    load_functions(Path(spec.path), spec.name, spec.functions)
    path_s = time.perf_counter() - start
    return {"library_bytes": len(data), "from_shared_folder_s": path_s, "from_client_bytes_s": bytes_s}


def _in_subprocess(args: list[str]) -> dict:
    proc = subprocess.run([sys.executable, __file__, *args], capture_output=True, text=True, timeout=7200)
    if proc.returncode != 0:
        raise RuntimeError(f"{args} failed:\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


# ----------------------------------------------------------------------------- data -> report
def _per_round(rows: list[dict], variant: str) -> dict[int, float]:
    return {r["round"]: r["runs_per_s"] for r in rows if r["variant"] == variant}


def evaluate_targets(rows: list[dict], n: int) -> list[dict]:
    """Each target per round (ratios within a round, side by side) and its median over rounds."""
    out = []
    for label, num, den, kind, bound in TARGETS:
        a = _per_round(rows, num)
        if kind == "wall_at_most":
            values = [r["wall_s"] for r in rows if r["variant"] == num]
            applies = all(r["runs"] == 1000 for r in rows if r["variant"] == num)
        else:
            b = _per_round(rows, den)
            ratios = [a[k] / b[k] for k in sorted(a) if k in b]
            values = [100 * (x - 1) for x in ratios] if kind == "overhead_at_most" else ratios
            applies = True
        if not values:
            continue
        median = statistics.median(values)
        met = median >= bound if kind == "ratio_at_least" else median <= bound
        out.append({"label": label, "kind": kind, "bound": bound, "per_round": values, "median": median,
                    "met": bool(met) if applies else None})
    return out


def summarise(rows: list[dict], meta: dict) -> dict:
    variants = [v for v in VARIANTS if any(r["variant"] == v for r in rows)]
    table = []
    floor = statistics.median(_per_round(rows, "compiled_only").values()) if "compiled_only" in variants else None
    for v in variants:
        mine = [r for r in rows if r["variant"] == v]
        median = statistics.median(r["runs_per_s"] for r in mine)
        one_process = v not in ("pool", "dask", "command", "compiled_only_x2", "compiled_only")
        table.append({"variant": v, "runs": mine[0]["runs"], "median_runs_per_s": median,
                      "per_round": [r["runs_per_s"] for r in mine],
                      "overhead_pct": 100 * (floor / median - 1) if floor and one_process else None,
                      "client_peak_rss_mib": max(r["client_peak_rss_mib"] for r in mine),
                      "batch": mine[0].get("batch"), "map_mode": mine[0].get("map_mode")})
    x2 = _per_round(rows, "compiled_only_x2")
    one = _per_round(rows, "compiled_only")
    ceiling = [x2[k] / one[k] for k in sorted(x2) if k in one]
    return {"meta": meta, "rows": rows, "table": table, "targets": evaluate_targets(rows, meta["n"]),
            "two_core_ceiling": {"per_round": ceiling, "median": statistics.median(ceiling) if ceiling else None}}


def _environment():
    import jinja2

    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(TEMPLATES)), undefined=jinja2.StrictUndefined,
                             trim_blocks=True, lstrip_blocks=True, keep_trailing_newline=True)
    env.filters["f"] = lambda x, d=1: "n/a" if x is None else f"{x:.{d}f}"
    return env


def render(data: dict, out: Path, stem: str) -> None:
    """sweep.md and the throughput figure from the data (``--report-only`` starts here)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    text = _environment().get_template("sweep.md.j2").render(d=data, stem=stem)
    (out / f"{stem}.md").write_text(text)
    table = data["table"]
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.bar(range(len(table)), [t["median_runs_per_s"] for t in table], color="tab:blue")
    ax.set_xticks(range(len(table)), [t["variant"] for t in table], rotation=25, fontsize=8)
    ax.set_ylabel("runs / s (median)")
    ax.set_title(f"{data['meta']['n']} runs of configs/cube.yaml ({data['meta']['duration_s']:g} s each) per "
                 "variant, 2-core machine", fontsize=9)
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    fig.savefig(out / f"{stem}_throughput.png", dpi=110)
    plt.close(fig)
    print(text)


def measure(args) -> dict:
    variants = args.only or (VARIANTS if args.all else TARGET_VARIANTS)
    meta = {"n": args.n, "rounds": args.rounds, "duration_s": args.duration, "batch": BATCH,
            "floor_runs": min(args.n, FLOOR_RUNS), "loop_runs": min(args.n, LOOP_RUNS),
            "load_at_start": ", ".join(f"{x:.1f}" for x in os.getloadavg()), "cores": os.cpu_count(),
            "command": "python benchmarks/sweep.py " + " ".join(sys.argv[1:])}
    rows = []
    for round_ in range(args.rounds):
        for v in variants:
            row = _in_subprocess(["--variant", v, "--n", str(args.n), "--duration", str(args.duration)])
            row["round"] = round_
            rows.append(row)
            print(f"round {round_}: {v:18s} {row['runs_per_s']:7.2f} runs/s  wall {row['wall_s']:6.1f} s  "
                  f"rss {row['client_peak_rss_mib']:.0f} MiB", file=sys.stderr, flush=True)
    meta["load_at_end"] = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    data = summarise(rows, meta)
    data["transport"] = _in_subprocess(["--transport", "--duration", str(args.duration)])
    return data


# ----------------------------------------------------------------------------- --scale N
def _rss_mib(pid: int) -> float:
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return 0.0


def _children(pid: int) -> list[int]:
    out = []
    try:
        for task in os.listdir(f"/proc/{pid}/task"):
            with open(f"/proc/{pid}/task/{task}/children") as fh:
                out += [int(c) for c in fh.read().split()]
    except OSError:
        pass
    return out


def _finished_runs(out_dir: Path, known: dict) -> int:
    """Rows on disk so far (Parquet parts' metadata, each part read once; no row data is read)."""
    import pyarrow.parquet as pq

    for part in (out_dir / "runs").glob("part-*.parquet"):
        if part.name not in known:
            try:
                known[part.name] = pq.ParquetFile(part).metadata.num_rows
            except Exception:   # a part being renamed into place
                pass
    return sum(known.values())


def scale(n: int, workers: int, duration: float = 65.0) -> dict:
    """Run the first ``n`` runs of cube_initial_poses with ``regiontrack sweep`` and sample its memory."""
    import yaml

    data = _sweep_data(n, duration)
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    with tempfile.TemporaryDirectory(prefix="rt-sweep-scale-") as tmp:
        sweep_file = Path(tmp) / "sweep.yaml"
        sweep_file.write_text(yaml.safe_dump(data))
        warm = Path(tmp) / "warm.yaml"                      # the library in the cache before the clock starts
        warm.write_text(yaml.safe_dump(dict(data, runs=2)))
        from regiontrack.sweep.runner import default_batch

        subprocess.run([sys.executable, "-m", "regiontrack", "sweep", str(warm), "--out", str(Path(tmp) / "w"),
                        "--workers", "1", "--batch", str(default_batch(n, workers)), "--quiet"], check=True,
                       capture_output=True)
        rows_dir = Path(tmp) / "out"
        command = [sys.executable, "-m", "regiontrack", "sweep", str(sweep_file), "--out", str(rows_dir),
                   "--workers", str(workers), "--quiet"]
        start = time.perf_counter()
        proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        samples, parts = [], {}
        while proc.poll() is None:
            kids = _children(proc.pid)
            samples.append({"t_s": time.perf_counter() - start, "client_mib": _rss_mib(proc.pid),
                            "workers_mib": sum(_rss_mib(k) for k in kids), "rows": _finished_runs(rows_dir, parts)})
            time.sleep(0.5)
        wall = time.perf_counter() - start
        stdout, stderr = proc.communicate()
        if proc.returncode != 0:
            raise RuntimeError(f"{' '.join(command)} failed ({proc.returncode}):\n{stderr[-3000:]}")
        manifest = json.loads((rows_dir / "sweep.json").read_text())
        size = sum(f.stat().st_size for f in (rows_dir / "runs").glob("*.parquet"))
    stats = manifest.get("last_invocation", {})
    client = [s["client_mib"] for s in samples if s["client_mib"] > 0]
    # flat memory: the client's RSS while the second half of the rows is written against the first
    # half (the end, summary and figures, after the last row, is reported by the maximum)
    half = [s["client_mib"] for s in samples if n / 2 <= s["rows"] < n and s["client_mib"] > 0]
    first = [s["client_mib"] for s in samples if 0 < s["rows"] < n / 2 and s["client_mib"] > 0]
    return {"runs": n, "workers": workers, "duration_s": duration, "wall_s": wall, "engine_wall_s": stats.get("wall_s"),
            "runs_per_s": n / wall, "client_rss_mib": {
                "max": max(client, default=0.0),
                "median_first_half": statistics.median(first) if first else None,
                "median_second_half": statistics.median(half) if half else None},
            "workers_rss_max_mib": max((s["workers_mib"] for s in samples), default=0.0),
            "parquet_bytes": size, "statuses": stats.get("status"), "map_mode": stats.get("map_mode"),
            "batch": stats.get("batch"), "samples": samples, "load_at_start": load,
            "command": f"regiontrack sweep SWEEP --out DIR --workers {workers} --quiet"}


def scale_stem(runs: int, duration: float) -> str:
    return f"sweep_scale_{runs}" + (f"_{duration:g}s" if duration != 65.0 else "")


def scale_report(result: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stem = scale_stem(result["runs"], result["duration_s"])
    (out / f"{stem}.md").write_text(_environment().get_template("sweep_scale.md.j2").render(r=result, stem=stem))
    samples = result["samples"]
    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.plot([s["rows"] for s in samples], [s["client_mib"] for s in samples], label="client (regiontrack sweep)")
    ax.plot([s["rows"] for s in samples], [s["workers_mib"] for s in samples],
            label=f"{result['workers']} workers (sum)")
    ax.set_xlabel("finished runs (rows on disk)")
    ax.set_ylabel("resident memory (MiB)")
    ax.set_title(f"{result['runs']} runs of configs/cube.yaml ({result['duration_s']:g} s each), pool of "
                 f"{result['workers']}", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / f"{stem}.png", dpi=110)
    plt.close(fig)
    print((out / f"{stem}.md").read_text())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="100 runs, 1 round (writes sweep_quick.*)")
    parser.add_argument("--n", type=int, help="runs per variant (default 1000, --quick 100)")
    parser.add_argument("--rounds", type=int, help="rounds (default 2, --quick 1)")
    parser.add_argument("--all", action="store_true", help="also the Simulator loop, rollout loop, thread and openmp")
    parser.add_argument("--only", nargs="*", choices=VARIANTS, help="variants to run")
    parser.add_argument("--duration", type=float, default=65.0, help="simulated seconds per run (default 65)")
    parser.add_argument("--out", default=str(ROOT / "benchmarks/results"))
    parser.add_argument("--report-only", action="store_true", help="re-render the report from the JSON")
    parser.add_argument("--scale", type=int, metavar="N",
                        help="time `regiontrack sweep` of N runs on a pool and sample its memory (see above)")
    parser.add_argument("--workers", type=int, default=2, help="pool size for --scale (default 2)")
    parser.add_argument("--variant", help=argparse.SUPPRESS)
    parser.add_argument("--transport", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.variant:
        print(json.dumps(run_variant(args.variant, args.n, args.duration)))
        return 0
    if args.transport:
        print(json.dumps(library_transport(args.duration)))
        return 0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.scale:
        path = out / f"{scale_stem(args.scale, args.duration)}.json"
        if args.report_only:
            result = json.loads(path.read_text())
        else:
            result = scale(args.scale, args.workers, args.duration)
            path.write_text(json.dumps(result, indent=1) + "\n")
        scale_report(result, out)
        return 0
    args.n = args.n or (100 if args.quick else 1000)
    args.rounds = args.rounds or (1 if args.quick else 2)
    stem = "sweep_quick" if args.quick else ("sweep" if not args.only else "sweep_" + "_".join(args.only))
    if args.report_only:
        data = json.loads((out / f"{stem}.json").read_text())
    else:
        data = measure(args)
        (out / f"{stem}.json").write_text(json.dumps(data, indent=1) + "\n")
    render(data, out, stem)
    return 0


if __name__ == "__main__":
    sys.exit(main())
