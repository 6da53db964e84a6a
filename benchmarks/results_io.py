"""Cost of saving and loading results.npz (plain vs compressed) and of rendering figures and the
animation, on the 65-s tuned cube run (configs/cube.yaml).

    .venv/bin/python benchmarks/results_io.py [--quick] [--config configs/cube.yaml] [--reps 5]
    .venv/bin/python benchmarks/results_io.py --report-only   # re-render the report from the saved data

Writes benchmarks/results/results_io{_quick}.json (the measurements) and results_io{_quick}.md,
rendered from it by templates/results_io.md.j2, and prints the report. Medians over --reps
repetitions; the plain and compressed writes alternate within each repetition, so their ratio is
measured side by side (the machine may be shared).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from _harness import add_report_only, read_json, render, timed_s, write_json  # noqa: E402


def _seconds(fn) -> float:
    """Wall seconds of one call of ``fn`` (no warm-up)."""
    return timed_s(fn, 1, warmup=0)[0]


def measure(config_path: str, reps: int, quick: bool) -> dict:
    import regiontrack as rt
    from regiontrack.plotting import plot_run
    from regiontrack.plotting.animation import animate
    from regiontrack.simulation import Simulator

    results = Simulator(rt.build(rt.load_config(config_path)), progress=False).run()
    data = {"config": Path(config_path).name, "samples": len(results.t), "reps": reps,
            "simulate_s": results.timings["simulate"]}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        plain, packed = [], []
        for _ in range(reps):      # alternate: the two are measured under the same load
            plain.append(_seconds(lambda: results.save(tmp / "plain.npz")))
            packed.append(_seconds(lambda: results.save(tmp / "packed.npz", compress=True)))
        data.update(save_plain_s=statistics.median(plain), save_compressed_s=statistics.median(packed),
                    compressed_over_plain=statistics.median(p / q for p, q in zip(packed, plain)),
                    size_plain_b=(tmp / "plain.npz").stat().st_size,
                    size_compressed_b=(tmp / "packed.npz").stat().st_size,
                    load_plain_s=statistics.median(timed_s(lambda: rt.load_results(tmp / "plain.npz"), reps, warmup=0)),
                    load_compressed_s=statistics.median(timed_s(lambda: rt.load_results(tmp / "packed.npz"), reps,
                                                                warmup=0)))
        data["figures_s"] = _seconds(lambda: plot_run(results, tmp / "fig"))
        data["figure_files"] = len(list((tmp / "fig").glob("*.png")))
        duration = 10.0 if quick else float(results.t[-1])
        part = results.between(0, duration)
        data["animation_s"] = _seconds(lambda: animate(part, tmp / "fig", fps=10, progress=False, mp4=False))
        data.update(animation_duration_s=duration, animation_frames=int(duration * 10) + 1,
                    animation_size_b=(tmp / "fig" / "animation.gif").stat().st_size)
    return data


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", default=str(ROOT / "configs" / "cube.yaml"))
    parser.add_argument("--reps", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="3 repetitions, 10 s of animation")
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "results"))
    add_report_only(parser)
    args = parser.parse_args(argv)
    out = Path(args.out)
    stem = f"results_io{'_quick' if args.quick else ''}"
    if not args.report_only:
        out.mkdir(parents=True, exist_ok=True)
        write_json(measure(args.config, 3 if args.quick else args.reps, args.quick), out / f"{stem}.json")
    text = render("results_io.md.j2", {"d": read_json(out / f"{stem}.json")})
    print(text)
    (out / f"{stem}.md").write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
