"""Accuracy and speed of the stiff paper runs: CVODES (BDF) against auto (compiled DOP853 -> BDF).

For configs/paper_cube.yaml and configs/paper_pipe.yaml (the paper's literal gains) this script runs

* the reference: ``auto`` with DOP853 at rtol = atol = 1e-14 through the explicit start, then CVODES
  BDF at 1e-12 once Hairer's test says stiff (where one method cannot go on, auto hands over to the
  other: metrics.json records each handover), and the same with BDF at 1e-13 (its convergence check);
* today's method (``cvodes`` at 1e-10);
* the new method (``auto`` at 1e-10) and ``auto`` at 1e-11 and 1e-12 (the tolerance sweep);

and reports, per run, the final-state error and the settle times against the reference, where each
trajectory separates from it (first time |eta - eta_ref| exceeds 1e-6, 1e-3, 0.1), and which
conclusions hold in every run.  Then it times ``cvodes`` and ``auto`` at 1e-10 side by side
(alternating, ``--reps`` rounds; medians and the median of the per-round ratios), and the tuned
configs/cube.yaml and pipe.yaml (RK4 at 1 kHz) for the README's table.

Writes benchmarks/results/stiff.md (rendered from benchmarks/templates/stiff.md.j2), stiff.json
(every number), stiff_error.png (eta error against the reference over time), stiff_readme.md and the
README's literal-gains block (benchmarks/templates/readme_stiff.md.j2).  ``--quick`` runs 2 s of each
config with one timing round and writes stiff_quick.* instead (README untouched).

Run:  .venv/bin/python benchmarks/stiff.py [--quick] [--reps 3]     # accuracy + timing (~10 min idle)
      .venv/bin/python benchmarks/stiff.py --timing --reps 5         # timing only (~3 min idle): keeps the
                                                                     # accuracy of stiff.json, re-times, re-renders
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

import regiontrack as rt  # noqa: E402
from regiontrack.metrics import compute_metrics  # noqa: E402
from regiontrack.simulation import Simulator  # noqa: E402

CONFIGS = ("paper_cube", "paper_pipe")
THRESHOLDS = (1e-6, 1e-3, 1e-1)


# (key, label, integrator, rtol/atol, BDF tolerance of auto or None)
def variants(quick: bool):
    rows = [
        ("reference", "reference: DOP853 1e-14, then BDF 1e-12", "auto", 1e-14, 1e-12),
        ("reference_tight", "reference, tighter: DOP853 1e-14, then BDF 1e-13", "auto", 1e-14, 1e-13),
        ("cvodes_1e-10", "CVODES 1e-10 (until now)", "cvodes", 1e-10, None),
        ("auto_1e-10", "auto 1e-10 (new)", "auto", 1e-10, None),
        ("auto_1e-11", "auto 1e-11", "auto", 1e-11, None),
        ("auto_1e-12", "auto 1e-12", "auto", 1e-12, None),
    ]
    return rows


def load(name: str, integrator: str, tol: float, duration: float | None):
    cfg = rt.load_config(ROOT / "configs" / f"{name}.yaml").model_dump(mode="json")
    cfg["simulation"].update(integrator=integrator, rtol=tol, atol=tol)
    if duration is not None:
        cfg["simulation"]["duration"] = duration
        cfg["simulation"]["output_step"] = min(cfg["simulation"]["output_step"], duration / 4)
    return rt.load_config(cfg)


#: every run tighter than 1e-10 (but CVODES from t = 0) gets a CVODES step budget per call: a BDF stretch
#: that stalls (paper_pipe at 1e-12: t + h = t near t = 2.92 s) fails fast, is redone by output interval
#: and the interval it fails in goes to DOP853 (HybridStepper) instead of grinding for hours
STEP_BUDGET = 200_000
#: the "Done when" of issue 17: simulate time [s] of auto 1e-10 and its speed-up over CVODES 1e-10
TARGETS = {"paper_cube": (1.0, 5.0), "paper_pipe": (2.0, 3.0)}
#: the tuned configs of the README's table (RK4 at 1 kHz), timed beside the paper ones
TUNED = {"paper_cube": "cube", "paper_pipe": "pipe"}


def run(name, integrator, tol, bdf_tol, duration, cache):
    config = load(name, integrator, tol, duration)
    if min(tol, bdf_tol or tol) < 1e-10 and integrator != "cvodes":
        config = config.model_copy(update={"simulation": config.simulation.model_copy(
            update={"max_num_steps": STEP_BUDGET})})
    options = {"bdf_tolerance": (bdf_tol, bdf_tol)} if bdf_tol is not None else None
    sim = Simulator(rt.build(config), cache_dir=cache, progress=False, stepper_options=options)
    results = sim.run()
    metrics = compute_metrics(config, results)
    return config, results, metrics


def separation(t, eta, eta_ref):
    """First sample time where max |eta - eta_ref| (m or rad) exceeds each threshold, or None."""
    err = np.abs(eta - eta_ref).max(axis=1)
    out = {}
    for th in THRESHOLDS:
        idx = np.flatnonzero(err > th)
        out[f"{th:g}"] = float(t[idx[0]]) if idx.size else None
    return out, err


def conclusions(name, config, results, metrics) -> dict:
    """The qualitative outcomes the README states, as booleans/values."""
    c = {"completed": results.status == "completed"}
    rf = metrics["region_functions"]
    labels = list(rf)
    c["entered"] = {label: rf[label]["settle_s"] is not None for label in labels}
    if "pipe_clearance" in metrics:
        c["pipe_passed"] = bool(metrics["pipe_clearance"]["positive_throughout"]) and results.status == "completed"
        c["min_clearance_m"] = metrics["pipe_clearance"]["min_m"]
    c["V_non_increasing"] = metrics["lyapunov"]["non_increasing"]
    names = results.parameter_names
    if "I_T" in names:
        c["I_T_ratio"] = float(results.theta_hat[-1, names.index("I_T")]
                               / rt.build(config).theta_true[names.index("I_T")])
    return c


def timing(name, reps, duration, cache):
    """Side-by-side simulate times (s) of cvodes 1e-10 and auto 1e-10, alternating, and of the tuned
    config (RK4 at 1 kHz) in the same rounds (with its metrics, for the README's table)."""
    samples = {"cvodes": [], "auto": [], "tuned": []}
    tuned_metrics = None
    for r in range(reps):
        order = ("cvodes", "auto") if r % 2 == 0 else ("auto", "cvodes")
        for method in order:
            _, results, _ = run(name, method, 1e-10, None, duration, cache)
            samples[method].append(results.timings["simulate"])
        tuned = rt.load_config(ROOT / "configs" / f"{TUNED[name]}.yaml")
        if duration is not None:
            tuned = tuned.model_copy(update={"simulation": tuned.simulation.model_copy(
                update={"duration": duration})})
        results = Simulator(rt.build(tuned), cache_dir=cache, progress=False).run()
        samples["tuned"].append(results.timings["simulate"])
        tuned_metrics = compute_metrics(tuned, results)
    ratios = [c / a for c, a in zip(samples["cvodes"], samples["auto"])]
    return {"samples": samples, "median": {k: statistics.median(v) for k, v in samples.items()},
            "ratio_median_of_rounds": statistics.median(ratios),
            "ratio_of_medians": statistics.median(samples["cvodes"]) / statistics.median(samples["auto"]),
            "tuned": {"config": TUNED[name], "metrics": tuned_metrics},
            "load_average": list(os.getloadavg())}


def verdicts(data) -> dict:
    """The issue's "Done when" per paper config, from the measured numbers."""
    out = {}
    for name in CONFIGS:
        limit, ratio = TARGETS[name]
        tm = data["timing"][name]
        runs = data["runs"][name]
        new, old = runs["auto_1e-10"].get("final_eta_error"), runs["cvodes_1e-10"].get("final_eta_error")
        out[name] = {"simulate_s": tm["median"]["auto"], "limit_s": limit, "time_met": tm["median"]["auto"] <= limit,
                     "ratio": tm["ratio_median_of_rounds"], "ratio_target": ratio,
                     "ratio_met": tm["ratio_median_of_rounds"] >= ratio,
                     "eta_error_new": new, "eta_error_old": old,
                     "accuracy_met": new is not None and old is not None and new <= old}
    return out


def fmt(x, digits=3):
    if x is None:
        return "never"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if x == 0:
        return "0"
    return f"{x:.{digits}g}"


def readme_rows(data) -> list[str]:
    """Rows of the README's literal-gains table: auto 1e-10 of each paper config, then its tuned RK4 config."""
    rows = []
    for name in CONFIGS:
        tm = data["timing"][name]
        simulate = f"{tm['median']['auto']:.2f} (CVODES {tm['median']['cvodes']:.1f} in the same rounds)"
        rows.append(_row(name, "auto 1e-10", data["runs"][name]["auto_1e-10"]["metrics"], simulate))
        tuned = tm["tuned"]
        rows.append(_row(tuned["config"], "RK4 1 kHz", tuned["metrics"], f"{tm['median']['tuned']:.2f}"))
    return rows


def _row(name, integrator, m, simulate) -> str:
    settle = []
    for label, v in m["region_functions"].items():
        settle.append(f"{label_short(label)} {v['settle_s']:.2f}" if v["settle_s"] is not None
                      else f"{label_short(label)} never")
    force = max(m["peak_abs_tau"][k] for k in "XYZ")
    torque = max(m["peak_abs_tau"][k] for k in "KMN")
    clearance = f"{m['pipe_clearance']['min_m']:.3f}" if "pipe_clearance" in m else "-"
    return (f"| {name} | {integrator} | {', '.join(settle)} | {sci(force)} | {sci(torque)} | "
            f"{sci(m['peak_speed_m_s'])} | {sci(m['peak_reference_speed_m_s'])} | {clearance} | "
            f"{fmt(m['lyapunov']['non_increasing'])} | {simulate} |")


def label_short(label: str) -> str:
    """'regions[0] (box x)' -> 'x'; 'regions[0] (sphere)' -> 'sphere'."""
    inner = label[label.find("(") + 1:label.rfind(")")] if "(" in label else label.rsplit(".", 1)[-1]
    return inner.split()[-1]


def sci(x: float) -> str:
    """3 significant digits, exponent without '+' and leading zeros (1.12e7), as the README writes them."""
    text = f"{x:.3g}"
    if "e" in text:
        mantissa, exponent = text.split("e")
        text = f"{mantissa}e{int(exponent)}"
    return text


def figure(data, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(CONFIGS), figsize=(11, 4), sharey=True)
    for ax, name in zip(np.atleast_1d(axes), CONFIGS):
        for key, curve in data["error_curves"][name].items():
            t, err = np.asarray(curve["t"]), np.asarray(curve["err"])
            ax.semilogy(np.maximum(t, 1e-3), np.maximum(err, 1e-16), label=data["runs"][name][key]["label"], lw=1)
        ax.set_xscale("log")
        ax.set_title(f"{name}: max |eta - eta_ref| (m or rad)")
        ax.set_xlabel("t [s] (log)")
        ax.grid(True, which="both", alpha=0.3)
    np.atleast_1d(axes)[0].legend(fontsize=7)
    fig.tight_layout()
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, path)
    plt.close(fig)


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="2 s of each config, one timing round")
    parser.add_argument("--reps", type=int, default=3, help="timing rounds (cvodes and auto alternating)")
    parser.add_argument("--duration", type=float, help="simulate only this many seconds (implies --quick's files)")
    parser.add_argument("--cache-dir", help="compiled-C cache (default: the usual one)")
    parser.add_argument("--only", choices=CONFIGS, help="run one config and save its part (run both at once "
                        "on a shared machine, then --report-only merges them)")
    parser.add_argument("--skip", nargs="*", default=[], metavar="KEY",
                        help="leave out these runs (e.g. reference_tight, the slowest; the reference is needed)")
    parser.add_argument("--report-only", "--render", dest="report_only", action="store_true",
                        help="do not measure: re-render stiff.md, the figure and the README block from the saved "
                             "stiff.json (or its --only parts)")
    parser.add_argument("--previous-reference", metavar="JSON",
                        help="a stiff.json of an earlier run: its references' final states are compared with "
                             "this data's (stored in stiff.json, shown in stiff.md)")
    parser.add_argument("--timing", action="store_true",
                        help="only the timing rounds (and the tuned rows): the accuracy part of the saved "
                             "stiff.json is kept; stiff.md, stiff_readme.md and the README block re-rendered")
    args = parser.parse_args(argv)
    args.quick = args.quick or args.duration is not None
    args.duration = args.duration if args.duration is not None else (2.0 if args.quick else None)
    args.reps = 1 if args.quick else args.reps
    args.suffix = "_quick" if args.quick else ""
    return args


def main(argv=None):
    args = parse_args(argv)
    out_dir = HERE / "results"
    out_dir.mkdir(exist_ok=True)
    if args.report_only or args.timing:
        data = load_saved(out_dir, args.suffix)
        if args.timing:
            retime(data, args)
        if args.previous_reference:
            compare_references(data, json.loads(Path(args.previous_reference).read_text()), args.previous_reference)
        if args.timing or args.previous_reference:
            (out_dir / f"stiff{args.suffix}.json").write_text(json.dumps(data, indent=1, default=float))
        render(data, out_dir, args.suffix)
        return
    data = {"labels": {}, "runs": {}, "timing": {}, "error_curves": {}, "quick": args.quick,
            "duration": args.duration or 65.0, "step_budget": STEP_BUDGET,
            "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(),
                        "load_average_at_start": list(os.getloadavg())}}
    for name in ([args.only] if args.only else CONFIGS):
        print(f"== {name}", flush=True)
        accuracy_runs(name, args, data)
        print(f"  timing cvodes vs auto at 1e-10, {args.reps} round(s) ...", flush=True)
        data["timing"][name] = timing(name, args.reps, args.duration, args.cache_dir)
        _say_timing(data["timing"][name])
        data["machine"]["load_average_at_end"] = list(os.getloadavg())
    part = f".{args.only}" if args.only else ""
    (out_dir / f"stiff{args.suffix}{part}.json").write_text(json.dumps(data, indent=1, default=float))
    if args.only:
        print(f"wrote the {args.only} part; render both with --report-only")
        return
    render(data, out_dir, args.suffix)


def retime(data, args) -> None:
    """The timing rounds of ``--timing`` into ``data`` (its accuracy part is kept)."""
    data["machine"]["timing_load_average_at_start"] = list(os.getloadavg())
    for name in CONFIGS:
        print(f"== {name}: timing cvodes vs auto at 1e-10, {args.reps} round(s) ...", flush=True)
        data["timing"][name] = timing(name, args.reps, args.duration, args.cache_dir)
        _say_timing(data["timing"][name])
    data["machine"]["timing_load_average_at_end"] = list(os.getloadavg())


def compare_references(data, previous, source: str) -> None:
    """Final-state differences of each config's reference to the reference of ``previous`` (an earlier
    stiff.json), into data["previous_reference"]."""
    for name in CONFIGS:
        old = previous["runs"][name][previous.get("reference_used", {}).get(name, {}).get("key", "reference")]
        new = data["runs"][name][data["reference_used"][name]["key"]]
        a, b = np.asarray(new["final_x"]), np.asarray(old["final_x"])
        theta = slice(12, None)
        data.setdefault("previous_reference", {})[name] = {
            "label": old["label"], "source": source, "final_x": old["final_x"],
            "eta_difference": float(np.abs(a[:6] - b[:6]).max()),
            "v_difference": float(np.abs(a[6:12] - b[6:12]).max()),
            "theta_hat_rel_difference": float(np.max(np.abs(a[theta] - b[theta]) / np.abs(b[theta])))}


def accuracy_runs(name, args, data) -> None:
    """Every variant of ``name`` (but ``--skip``), compared with its reference, into ``data``."""
    runs, traj = {}, {}
    for key, label, integrator, tol, bdf_tol in variants(args.quick):
        if key in args.skip:
            continue
        data["labels"][f"{name}/{key}"] = label
        start = time.perf_counter()
        config, results, metrics = run(name, integrator, tol, bdf_tol, args.duration, args.cache_dir)
        wall = time.perf_counter() - start
        traj[key] = results
        runs[key] = {"label": label, "status": results.status, "message": results.message,
                     "simulate_s": results.timings["simulate"], "wall_s": wall,
                     "final_x": results.x[-1].tolist(), "metrics": metrics,
                     "integrator": results.integrator_log, "conclusions": conclusions(name, config, results, metrics)}
        print(f"  {label:50s} {results.status:9s} simulate {results.timings['simulate']:7.2f} s", flush=True)
    # the reference, or where BDF at its tolerance stalls (t + h = t), the tightest run that completed
    ref_key = next(k for k in ("reference", "reference_tight", "auto_1e-12", "auto_1e-11", "auto_1e-10")
                   if k in traj and traj[k].status == "completed")
    data.setdefault("reference_used", {})[name] = {"key": ref_key, "label": runs[ref_key]["label"]}
    data["error_curves"][name] = compare_to_reference(runs, traj, ref_key)
    data["runs"][name] = runs


def compare_to_reference(runs, traj, ref_key) -> dict:
    """Final-state errors, separation and settle-time differences of every run against ``ref_key``
    (into ``runs``); returns the eta error curves for the figure, thinned to ~1,000 points."""
    ref = traj[ref_key]
    curves = {}
    settle_ref = {k: v["settle_s"] for k, v in runs[ref_key]["metrics"]["region_functions"].items()}
    for key, results in traj.items():
        r = runs[key]
        n = min(len(results.t), len(ref.t))
        r["separation_s"], err = separation(ref.t[:n], results.eta[:n], ref.eta[:n])
        if key != ref_key:
            curves[key] = thin_curve(ref.t[:n], err)
        if results.status == "completed" and key != ref_key:
            r["final_eta_error"] = float(np.abs(results.eta[-1] - ref.eta[-1]).max())
            r["final_v_error"] = float(np.abs(results.v[-1] - ref.v[-1]).max())
            r["final_theta_hat_rel_error"] = float(np.max(np.abs(results.theta_hat[-1] - ref.theta_hat[-1])
                                                          / np.abs(ref.theta_hat[-1])))
        r["settle_s"] = {k: v["settle_s"] for k, v in r["metrics"]["region_functions"].items()}
        r["settle_diff_s"] = {k: (None if (v is None or settle_ref[k] is None) else v - settle_ref[k])
                              for k, v in r["settle_s"].items()}
    return curves


def thin_curve(t, err, points: int = 1000) -> dict:
    """(t, err) on ~``points`` log-spaced bins of the sample index, each bin's largest error (the figure's
    log axes show every spike), as lists for stiff.json."""
    if len(t) <= points:
        return {"t": [float(v) for v in t], "err": [float(v) for v in err]}
    edges = np.unique(np.geomspace(1, len(t), points).astype(int))
    edges = np.r_[0, edges[edges < len(t)], len(t)]
    idx = [lo + int(np.argmax(err[lo:hi])) for lo, hi in zip(edges[:-1], edges[1:]) if hi > lo]
    return {"t": [float(t[i]) for i in idx], "err": [float(err[i]) for i in idx]}


def _say_timing(tm):
    print(f"  median simulate: cvodes {tm['median']['cvodes']:.2f} s, auto {tm['median']['auto']:.2f} s, "
          f"ratio {tm['ratio_median_of_rounds']:.2f}; tuned RK4 {tm['median']['tuned']:.3f} s", flush=True)


def load_saved(out_dir, suffix):
    """The saved data: stiff.json, or the merged --only parts (newer than it).  Data written before the
    error curves moved into stiff.json gets them from its stiff_errors.npz."""
    parts = [out_dir / f"stiff{suffix}.{name}.json" for name in CONFIGS]
    whole = out_dir / f"stiff{suffix}.json"
    if all(p.exists() for p in parts) and (not whole.exists() or min(p.stat().st_mtime for p in parts)
                                           > whole.stat().st_mtime):   # --only parts newer than the whole
        datas = [json.loads(p.read_text()) for p in parts]
        data = datas[0]
        for other in datas[1:]:
            for key in ("labels", "runs", "timing", "reference_used", "error_curves"):
                data.setdefault(key, {}).update(other.get(key, {}))
            data["machine"]["load_average_at_end"] = other["machine"]["load_average_at_end"]
    else:
        data = json.loads(whole.read_text())
    if "error_curves" not in data:
        data["error_curves"] = {name: {} for name in CONFIGS}
        saved = np.load(out_dir / f"stiff_errors{suffix}.npz")
        for k in saved.files:
            name, key, part = k.split("|")
            if part == "t":
                data["error_curves"][name][key] = thin_curve(saved[k], saved[f"{name}|{key}|err"])
    whole.write_text(json.dumps(data, indent=1, default=float))
    return data


def robust_conclusions(data):
    """Which conclusions hold in every completed run of each config."""
    for name in CONFIGS:
        runs = data["runs"][name]
        keys = [k for k in runs if runs[k]["status"] == "completed"]
        robust = {}
        first = runs[keys[0]]["conclusions"]
        for label in first["entered"]:
            values = {runs[k]["conclusions"]["entered"][label] for k in keys}
            robust[f"{label} entered (and stays)"] = values.pop() if len(values) == 1 else "differs"
        if "pipe_passed" in first:
            values = {runs[k]["conclusions"]["pipe_passed"] for k in keys}
            robust["pipe passed with positive clearance"] = values.pop() if len(values) == 1 else "differs"
            clear = [runs[k]["conclusions"]["min_clearance_m"] for k in keys]
            robust["min clearance range (m)"] = f"{min(clear):.4f} .. {max(clear):.4f}"
        values = {runs[k]["conclusions"]["V_non_increasing"] for k in keys}
        robust["V non-increasing"] = values.pop() if len(values) == 1 else "differs"
        if "I_T_ratio" in first:
            ratios = [runs[k]["conclusions"]["I_T_ratio"] for k in keys]
            robust["I_T_hat / I_T at the end (range)"] = f"{min(ratios):.3g} .. {max(ratios):.3g}"
        data.setdefault("robust", {})[name] = robust



def render(data, out_dir, suffix):
    """stiff.md (from the template), the figure, the README rows and (full runs) the README block."""
    for name in CONFIGS:          # data of an older run: its reference is the reference run
        data.setdefault("reference_used", {}).setdefault(name, {"key": "reference",
                                                                "label": data["runs"][name]["reference"]["label"]})
    robust_conclusions(data)
    data["verdicts"] = verdicts(data)
    reference_settle = {name: data["runs"][name][data["reference_used"][name]["key"]]["settle_s"] for name in CONFIGS}
    data["settle_same"] = {name: all(r["settle_s"] == reference_settle[name]
                                     for r in data["runs"][name].values() if r["status"] == "completed")
                           for name in CONFIGS}
    figure(data, out_dir / f"stiff_error{suffix}.png")
    import jinja2

    env = jinja2.Environment(loader=jinja2.FileSystemLoader(HERE / "templates"), undefined=jinja2.StrictUndefined,
                             trim_blocks=True, lstrip_blocks=True, keep_trailing_newline=True)
    env.filters["f"] = fmt
    env.filters["short"] = label_short
    text = env.get_template("stiff.md.j2").render(d=data, configs=CONFIGS, thresholds=[f"{t:g}" for t in THRESHOLDS],
                                                  suffix=suffix, readme_rows=readme_rows(data))
    (out_dir / f"stiff{suffix}.md").write_text(text)
    (out_dir / f"stiff_readme{suffix}.md").write_text("\n".join(readme_rows(data)) + "\n")
    if not suffix and out_dir == HERE / "results":
        from _readme import replace_block

        for block, template in (("literal-gains", "readme_stiff.md.j2"),
                                ("literal-gains-changes", "readme_stiff_changes.md.j2")):
            replace_block(block, env.get_template(template).render(d=data, configs=CONFIGS,
                                                                    readme_rows=readme_rows(data)))
    print(f"wrote {out_dir}/stiff{suffix}.md, .json, stiff_error{suffix}.png, stiff_readme{suffix}.md")


if __name__ == "__main__":
    main()
