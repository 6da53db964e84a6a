"""Cost of saving and loading results.npz (plain vs compressed) and of rendering figures and the
animation, on the 65-s tuned cube run (configs/cube.yaml).

    .venv/bin/python benchmarks/results_io.py [--quick] [--config configs/cube.yaml] [--reps 5]

Prints a Markdown table and writes benchmarks/results/results_io{_quick}.md. Medians over
--reps repetitions; the plain and compressed writes alternate within each repetition, so
their ratio is measured side by side (the machine may be shared).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _median_time(fn, reps):
    times = []
    for _ in range(reps):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), times


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", default=str(ROOT / "configs" / "cube.yaml"))
    parser.add_argument("--reps", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="3 repetitions, 10 s of animation")
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "results"))
    args = parser.parse_args(argv)
    reps = 3 if args.quick else args.reps

    import regiontrack as rt
    from regiontrack.plotting import plot_run
    from regiontrack.plotting.animation import animate
    from regiontrack.simulation import Simulator

    config = rt.load_config(args.config)
    results = Simulator(rt.build(config), progress=False).run()
    simulate = results.timings["simulate"]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        plain, packed = [], []
        for _ in range(reps):      # alternate: the two are measured under the same load
            plain.append(_median_time(lambda: results.save(tmp / "plain.npz"), 1)[0])
            packed.append(_median_time(lambda: results.save(tmp / "packed.npz", compress=True), 1)[0])
        size_plain, size_packed = (tmp / "plain.npz").stat().st_size, (tmp / "packed.npz").stat().st_size
        load_plain, _ = _median_time(lambda: rt.load_results(tmp / "plain.npz"), reps)
        load_packed, _ = _median_time(lambda: rt.load_results(tmp / "packed.npz"), reps)
        ratio = statistics.median(p / q for p, q in zip(packed, plain))
        rows.append(("save results.npz, plain (np.savez)", statistics.median(plain), f"{size_plain / 1e6:.2f} MB"))
        rows.append(("save results.npz, compressed (--compress)", statistics.median(packed),
                     f"{size_packed / 1e6:.2f} MB ({100 * (1 - size_packed / size_plain):.0f} % smaller)"))
        rows.append(("load_results, plain", load_plain, ""))
        rows.append(("load_results, compressed", load_packed, ""))
        figures, _ = _median_time(lambda: plot_run(results, tmp / "fig"), 1)
        rows.append(("all figures (PNG, screen style)", figures, f"{len(list((tmp / 'fig').glob('*.png')))} files"))
        duration = 10.0 if args.quick else float(results.t[-1])
        part = results.between(0, duration)
        anim, _ = _median_time(lambda: animate(part, tmp / "fig", fps=10, progress=False, mp4=False), 1)
        gif = tmp / "fig" / "animation.gif"
        rows.append((f"animation, {duration:g} s at 10 fps ({int(duration * 10) + 1} frames), GIF", anim,
                     f"{gif.stat().st_size / 1e6:.2f} MB"))
    lines = [f"# results.npz and figure costs ({Path(args.config).name}, {len(results.t)} samples)", "",
             f"Medians over {reps} repetitions (figures and animation: one run each) on a shared 2-core machine; "
             f"the 65-s simulation itself took {simulate:.3f} s. Compressed / plain write time, side by side: "
             f"{ratio:.1f}x.", "",
             "| what | time [s] | size |", "| --- | ---: | --- |"]
    lines += [f"| {what} | {seconds:.3f} | {size} |" for what, seconds, size in rows]
    text = "\n".join(lines) + "\n"
    print(text)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"results_io{'_quick' if args.quick else ''}.md").write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
