"""Sweep throughput: a loop of today's Simulator against the sweep engine's executors, side by side.

    python benchmarks/sweep.py            # 100 runs per variant, 3 rounds (~10 min on 2 shared cores)
    python benchmarks/sweep.py --quick    # 20 runs per variant, 1 round
    python benchmarks/sweep.py --scale 1000     # 1,000 runs (65 s each) on a pool of 2: wall, RSS over time
    python benchmarks/sweep.py --scale 10000    # 10,000 runs: is the client's memory flat? (~7 min idle)

Runs: configs/cube.yaml (65 s, RK4 at 1 kHz, 10 ms samples) from the random initial poses of
configs/sweeps/cube_initial_poses.yaml (the first N runs).  Every variant runs in a fresh
process (so its peak resident memory is its own), with the compiled libraries already in the
cache (a warm-up run before the clock starts), and the variants take turns in each round, so
the ratios are measured side by side on the same (shared, noisy) machine.  Reported: median
runs/s over the rounds, the ratio to the Simulator loop, the per-run overhead beyond the compiled
simulation, and the client's peak resident memory.

Variants:
- ``simulator_loop``: what a hand-written loop does today: load_config, build, Simulator.run,
  compute_metrics per run (compile cache hit, but the C source is generated per run);
- ``rollout_loop``: the engine with one run per call (``--workers 1 --batch 1``);
- ``batched_serial``, ``batched_thread``, ``batched_openmp``: ``--workers 1 --batch M`` with each
  ``--map`` mode (M runs per call into C);
- ``pool``: a process pool of 2 (``--workers 2``), default batch;
- ``dask``: a Dask LocalCluster of 2 (``--dask local --workers 2``), default batch;
- ``compiled_only``: the floor: the compiled rollout alone (no checks, outputs or metrics).

Also: how a worker gets a library (from the shared cache folder vs bytes sent by the client).
Outputs: benchmarks/results/sweep.md, sweep.json, sweep_throughput.png (``--quick``: sweep_quick.*).

``--scale N``: ``regiontrack sweep`` of the first N runs of cube_initial_poses (the whole command:
expansion, grouping, a pool of 2, metrics on the workers, the Parquet and CSV writes, the summary and
its figures) in a child process, its resident memory and that of its workers sampled every 0.5 s
from /proc.  Outputs benchmarks/results/sweep_scale_N.md (templates/sweep_scale.md.j2),
sweep_scale_N.json and sweep_scale_N.png (RSS against finished runs).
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
VARIANTS = ["simulator_loop", "rollout_loop", "batched_serial", "batched_thread", "batched_openmp", "pool", "dask",
            "compiled_only"]
BATCH = 25


DURATION = 65.0


def _sweep(n: int):
    import yaml

    from regiontrack.sweep.spec import load_sweep_file

    data = yaml.safe_load(SWEEP.read_text())
    data["base"] = str(ROOT / "configs/cube.yaml")
    data["runs"] = n
    if DURATION != 65.0:
        data.setdefault("overrides", {})["simulation.duration"] = DURATION
    return load_sweep_file(data)


def _peak_rss_mib() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_variant(name: str, n: int) -> dict:
    """Time one variant on the first ``n`` runs (in this process) and return its numbers."""
    import dataclasses

    import regiontrack as rt
    from regiontrack.metrics import compute_metrics
    from regiontrack.simulation import Simulator, ZeroCopyCall

    sweep = _sweep(n)
    runs = sweep.runs()
    if name in ("simulator_loop", "compiled_only"):
        warm = rt.build(sweep.config_dict(runs[0]))
        simulator = Simulator(warm, progress=False)
        library = simulator.compile()
        start = time.perf_counter()
        if name == "simulator_loop":
            for run in runs:
                cfg = rt.load_config(sweep.config_dict(run))
                results = Simulator(rt.build(cfg), progress=False).run()
                compute_metrics(cfg, results)
        else:
            call = ZeroCopyCall(library["rollout_chunk"])
            chunks = int(round(warm.config.simulation.duration / warm.config.simulation.chunk))
            for run in runs:
                system = dataclasses.replace(warm, x0=_x0(warm, sweep.config_dict(run)))
                xt = list(system.x0) + [0.0]
                for _ in range(chunks):
                    XT = call(xt, warm.config.simulation.step)[0]
                    xt = XT[-1].copy()
        wall = time.perf_counter() - start
        return {"variant": name, "runs": n, "wall_s": wall, "runs_per_s": n / wall, "client_peak_rss_mib": _peak_rss_mib()}
    m = min(BATCH, n)   # no padding columns when there are fewer runs than BATCH
    options = {"rollout_loop": dict(workers=1, batch=1), "batched_serial": dict(workers=1, batch=m),
               "batched_thread": dict(workers=1, batch=m, map_mode="thread"),
               "batched_openmp": dict(workers=1, batch=m, map_mode="openmp"),
               "pool": dict(workers=2), "dask": dict(workers=2, dask="local")}[name]
    with tempfile.TemporaryDirectory() as tmp:
        from regiontrack.sweep.runner import default_batch

        batch = options.get("batch") or default_batch(n, options["workers"])
        rt.run_sweep(_sweep(batch), Path(tmp) / "warm", workers=1, batch=batch, progress=False, summary=False,
                     map_mode=options.get("map_mode", "serial"))           # compile outside the clock
        out = rt.run_sweep(sweep, Path(tmp) / "out", progress=False, summary=False, **options)
    stats = out.stats
    return {"variant": name, "runs": n, "wall_s": stats["wall_s"], "runs_per_s": stats["runs_per_s"],
            "batch": stats["batch"], "client_peak_rss_mib": _peak_rss_mib(),
            "statuses": out.frame["status"].value_counts().to_dict()}


def _x0(system, cfg: dict):
    import numpy as np

    x0 = system.x0.copy()
    x0[:6] = np.asarray(cfg["initial_state"]["eta"], dtype=float)
    return x0


def library_transport() -> dict:
    """Time a worker's two ways to get a library: the shared cache folder vs bytes from the client."""
    from regiontrack.compiled import file_sha256, load_functions
    from regiontrack.sweep.engine import _received_library, compile_group

    sweep = _sweep(1)
    spec, _ = compile_group(sweep.config_dict(sweep.runs()[0]), BATCH)
    data = Path(spec.path).read_bytes()
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        path = _received_library(spec, data, tmp)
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


def _ratio(rows: list[dict], a: str, b: str, round_: int) -> float | None:
    """runs/s of variant a over variant b in one round (None if either is missing)."""
    ra = [r["runs_per_s"] for r in rows if r["variant"] == a and r["round"] == round_]
    rb = [r["runs_per_s"] for r in rows if r["variant"] == b and r["round"] == round_]
    return ra[0] / rb[0] if ra and rb else None


def _report(rows: list[dict], transport: dict, args, out: Path, stem: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    variants = [v for v in VARIANTS if any(r["variant"] == v for r in rows)]
    med = {v: statistics.median(r["runs_per_s"] for r in rows if r["variant"] == v) for v in variants}
    rss = {v: max(r["client_peak_rss_mib"] for r in rows if r["variant"] == v) for v in variants}
    base = med.get("simulator_loop")
    floor = med.get("compiled_only")
    lines = [f"# Sweep throughput ({'quick' if args.quick else 'full'} run)", "",
             f"{args.n} runs of configs/cube.yaml ({args.duration:g} s, RK4 1 kHz) from random initial poses per variant, "
             f"{args.rounds} round(s), variants in turn within each round; median runs/s over rounds. "
             f"Measured on a 2-core machine (shared with other jobs unless the load says otherwise): absolute numbers are "
             f"noisy, the ratios are side by side. Machine load at start: {args.load}.", "",
             "| variant | runs/s (median) | per round | x Simulator loop | per-run time beyond the compiled "
             "simulation | client peak RSS (MiB) |", "| --- | ---: | --- | ---: | ---: | ---: |"]
    for v in variants:
        per = ", ".join(f"{r['runs_per_s']:.1f}" for r in rows if r["variant"] == v)
        ratio = f"{med[v] / base:.2f}" if base else "-"
        overhead = f"{(floor / med[v] - 1) * 100:.0f} %" if floor and v not in ("compiled_only", "pool", "dask") else "-"
        lines.append(f"| {v} | {med[v]:.1f} | {per} | {ratio} | {overhead} | {rss[v]:.0f} |")
    lines += ["", "Per-run time beyond the compiled simulation: (compiled_only runs/s / variant runs/s - 1), for "
              "one process (the pool and Dask use two).",
              "", f"Library to a worker ({transport['library_bytes'] / 1024:.0f} KiB): from the shared cache folder "
              f"(checksum + load) {transport['from_shared_folder_s'] * 1e3:.1f} ms, from bytes sent by the client "
              f"(write + checksum + load) {transport['from_client_bytes_s'] * 1e3:.1f} ms. Both are once per group "
              "and worker; the engine uses the folder when its checksum matches and the bytes otherwise."]
    lines += ["", "Targets of issue 13 (ratios taken within each round, side by side; median over rounds):", "",
              "| target | per round | median | met |", "| --- | --- | ---: | --- |"]
    for label, num, den, ok in (
            ("pool of 2 / one process (batched serial) >= 1.6", "pool", "batched_serial", lambda x: x >= 1.6),
            ("Dask LocalCluster of 2 / pool of 2 >= 1 / 1.3 = 0.77", "dask", "pool", lambda x: x >= 1 / 1.3),
            ("per-run time beyond the compiled simulation (batched serial) <= 25 %", "compiled_only",
             "batched_serial", None)):
        per_round = [_ratio(rows, num, den, r) for r in sorted({row["round"] for row in rows})]
        per_round = [x for x in per_round if x is not None]
        if not per_round:
            continue
        if ok is None:   # overhead = floor / variant - 1
            values = [100 * (x - 1) for x in per_round]
            m = statistics.median(values)
            lines.append(f"| {label} | {', '.join(f'{v:.0f} %' for v in values)} | {m:.0f} % | "
                         f"{'yes' if m <= 25 else 'no'} |")
        else:
            m = statistics.median(per_round)
            lines.append(f"| {label} | {', '.join(f'{v:.2f}' for v in per_round)} | {m:.2f} | "
                         f"{'yes' if ok(m) else 'no'} |")
    (out / f"{stem}.md").write_text("\n".join(lines) + "\n")
    (out / f"{stem}.json").write_text(json.dumps({"rows": rows, "transport": transport, "median_runs_per_s": med},
                                                 indent=2))
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.bar(range(len(variants)), [med[v] for v in variants], color="tab:blue")
    ax.set_xticks(range(len(variants)), variants, rotation=25, fontsize=8)
    ax.set_ylabel("runs / s (median)")
    ax.set_title(f"{args.n} runs of configs/cube.yaml ({args.duration:g} s each) per variant, shared 2-core machine",
                 fontsize=9)
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    fig.savefig(out / f"{stem}_throughput.png", dpi=110)
    print("\n".join(lines))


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


def _finished_runs(out_dir: Path) -> int:
    """Rows on disk so far (Parquet parts' metadata; no row data is read)."""
    import pyarrow.parquet as pq

    n = 0
    for part in (out_dir / "runs").glob("part-*.parquet"):
        try:
            n += pq.ParquetFile(part).metadata.num_rows
        except Exception:   # a part being renamed into place
            pass
    return n


def scale(n: int, workers: int, out: Path, duration: float = 65.0) -> dict:
    """Run the first ``n`` runs of cube_initial_poses with ``regiontrack sweep`` and sample its memory."""
    import yaml

    data = yaml.safe_load(SWEEP.read_text())
    data["base"] = str(ROOT / "configs/cube.yaml")
    data["runs"] = n
    if duration != 65.0:
        data.setdefault("overrides", {})["simulation.duration"] = duration
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    with tempfile.TemporaryDirectory(prefix="rt-sweep-scale-") as tmp:
        sweep_file = Path(tmp) / "sweep.yaml"
        sweep_file.write_text(yaml.safe_dump(data))
        warm = Path(tmp) / "warm.yaml"                      # the library in the cache before the clock starts
        warm.write_text(yaml.safe_dump(dict(data, runs=2)))
        subprocess.run([sys.executable, "-m", "regiontrack", "sweep", str(warm), "--out", str(Path(tmp) / "w"),
                        "--workers", "1", "--quiet"], check=True, capture_output=True)
        rows_dir = Path(tmp) / "out"
        command = [sys.executable, "-m", "regiontrack", "sweep", str(sweep_file), "--out", str(rows_dir),
                   "--workers", str(workers), "--quiet"]
        start = time.perf_counter()
        proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        samples = []
        while proc.poll() is None:
            kids = _children(proc.pid)
            samples.append({"t_s": time.perf_counter() - start, "client_mib": _rss_mib(proc.pid),
                            "workers_mib": sum(_rss_mib(k) for k in kids), "rows": _finished_runs(rows_dir)})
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
    half = [s for s in samples if n / 2 <= s["rows"] < n and s["client_mib"] > 0]
    first = [s for s in samples if 0 < s["rows"] < n / 2 and s["client_mib"] > 0]
    return {"runs": n, "workers": workers, "duration_s": duration, "wall_s": wall, "engine_wall_s": stats.get("wall_s"),
            "runs_per_s": n / wall, "client_rss_mib": {"max": max(client, default=0.0),
                                                       "median_first_half": statistics.median(
                                                           [s["client_mib"] for s in first]) if first else None,
                                                       "median_second_half": statistics.median(
                                                           [s["client_mib"] for s in half]) if half else None},
            "workers_rss_max_mib": max((s["workers_mib"] for s in samples), default=0.0),
            "parquet_bytes": size, "statuses": stats.get("status"), "samples": samples,
            "load_at_start": load, "command": f"regiontrack sweep SWEEP --out DIR --workers {workers} --quiet"}


def scale_report(result: dict, out: Path) -> None:
    import jinja2
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stem = f"sweep_scale_{result['runs']}" + (f"_{result['duration_s']:g}s" if result["duration_s"] != 65.0 else "")
    (out / f"{stem}.json").write_text(json.dumps(result, indent=1) + "\n")
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(ROOT / "benchmarks/templates")),
                             undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True)
    env.filters["f"] = lambda x, d=1: "n/a" if x is None else f"{x:.{d}f}"
    (out / f"{stem}.md").write_text(env.get_template("sweep_scale.md.j2").render(r=result, stem=stem))
    samples = result["samples"]
    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.plot([s["rows"] for s in samples], [s["client_mib"] for s in samples], label="client (regiontrack sweep)")
    ax.plot([s["rows"] for s in samples], [s["workers_mib"] for s in samples], label=f"{result['workers']} workers (sum)")
    ax.set_xlabel("finished runs (rows on disk)")
    ax.set_ylabel("resident memory (MiB)")
    ax.set_title(f"{result['runs']} runs of configs/cube.yaml ({result['duration_s']:g} s each), pool of "
                 f"{result['workers']}", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / f"{stem}.png", dpi=110)
    print((out / f"{stem}.md").read_text())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--n", type=int, help="runs per variant (default 100, --quick 20)")
    parser.add_argument("--rounds", type=int, help="rounds (default 3, --quick 1)")
    parser.add_argument("--only", nargs="*", choices=VARIANTS, help="variants to run (default all)")
    parser.add_argument("--duration", type=float, default=65.0, help="simulated seconds per run (default 65)")
    parser.add_argument("--out", default=str(ROOT / "benchmarks/results"))
    parser.add_argument("--scale", type=int, metavar="N",
                        help="time `regiontrack sweep` of N runs on a pool and sample its memory (see above)")
    parser.add_argument("--workers", type=int, default=2, help="pool size for --scale (default 2)")
    parser.add_argument("--variant", help=argparse.SUPPRESS)
    parser.add_argument("--transport", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    global DURATION
    DURATION = args.duration
    if args.variant:
        print(json.dumps(run_variant(args.variant, args.n)))
        return 0
    if args.transport:
        print(json.dumps(library_transport()))
        return 0
    if args.scale:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        scale_report(scale(args.scale, args.workers, out, args.duration), out)
        return 0
    args.n = args.n or (20 if args.quick else 100)
    args.rounds = args.rounds or (1 if args.quick else 3)
    args.load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    variants = args.only or VARIANTS
    rows = []
    for round_ in range(args.rounds):
        for v in variants:
            row = _in_subprocess(["--variant", v, "--n", str(args.n), "--duration", str(args.duration)])
            row["round"] = round_
            rows.append(row)
            print(f"round {round_}: {v:16s} {row['runs_per_s']:7.2f} runs/s  rss {row['client_peak_rss_mib']:.0f} MiB",
                  file=sys.stderr)
    transport = _in_subprocess(["--transport"])
    stem = "sweep_quick" if args.quick else ("sweep" if not args.only else "sweep_" + "_".join(args.only)
                                             + f"_n{args.n}_{args.duration:g}s")
    _report(rows, transport, args, out, stem)
    return 0


if __name__ == "__main__":
    sys.exit(main())
