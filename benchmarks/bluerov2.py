"""BlueROV2 Heavy studies: allocation when saturating, and robustness to the Wu (2018) estimates.

    python benchmarks/bluerov2.py            # the three studies (~4 min on 2 cores)
    python benchmarks/bluerov2.py --report-only   # re-render the report from the saved data

1. Allocation: pseudo-inverse + clip against the saturation-aware bounded least squares
   (regiontrack/thrusters.py) on runs that saturate: configs/bluerov2_station_current.yaml
   (its approach saturates the T200s for ~0.5 s) and configs/bluerov2_cube.yaml with the
   thrust limits cut to 40 % (20 N / 16 N). Reported: settle time (all region functions),
   time outside the region by more than 1 cm, largest excursion, thruster-energy proxy
   integral sum |f_j|^1.5 dt, saturated fraction and the worst force error |B f - tau|.
2. Thrust curve: bluerov2_cube through von Benzon's command -> thrust polynomial, with the
   command inverting it exactly or taking the linear guess (an unmodelled nonlinearity).
3. Robustness: adapt on the von Benzon plant (bluerov2_cube.yaml, thrusters on) starting
   from the Wu (2018) numbers (damping 3-10x smaller), against starting from 0.5 theta and
   from the true values. Writes docs/bluerov2_robustness.png.

Writes benchmarks/results/bluerov2.json (the numbers), bluerov2.md rendered from it
(templates/bluerov2.md.j2) and the figure.
"""

from __future__ import annotations

import argparse
import copy
import sys
from pathlib import Path

import matplotlib
import numpy as np
import yaml

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
from _harness import add_report_only, read_json, render, write_json  # noqa: E402

import regiontrack as rt  # noqa: E402
from regiontrack.metrics import compute_metrics  # noqa: E402
from regiontrack.simulation import Simulator  # noqa: E402
from regiontrack.vehicles import load_preset  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
DOCS = ROOT / "docs"


def load(name: str) -> dict:
    return yaml.safe_load((ROOT / "configs" / f"{name}.yaml").read_text())


def simulate(cfg: dict):
    system = rt.build(cfg)
    results = Simulator(system, progress=False).run()
    return system, results, compute_metrics(system.config, results)


def force_error(system, results) -> tuple[float, float]:
    """(max over samples of |B f - tau_cmd|, integral of |B f - tau_cmd|^2 dt): what the
    allocation failed to deliver (N or N m; N^2 s)."""
    out = results.outputs
    err = np.linalg.norm(out["tau_applied"] - out["tau"], axis=1)
    return float(err.max()), float(np.sum(0.5 * (err[1:] ** 2 + err[:-1] ** 2) * np.diff(results.t)))


def allocation_rows() -> list[dict]:
    cases = [("bluerov2_station_current", load("bluerov2_station_current"))]
    for limit in (20.0, 10.0):
        cut = load("bluerov2_cube")
        cut["plant"]["thrusters"].update(limit=limit, reverse_limit=0.8 * limit)
        cases.append((f"bluerov2_cube, limits {limit:g} N / -{0.8 * limit:g} N", cut))
    rows = []
    for label, base in cases:
        for allocation in ("pseudo_inverse", "saturation_aware"):
            cfg = copy.deepcopy(base)
            cfg["plant"]["thrusters"]["allocation"] = allocation
            system, results, m = simulate(cfg)
            p = rt.metrics.energy_metrics(system.config, results, tolerance=0.01)
            worst, integral = force_error(system, results)
            rows.append({"run": label, "allocation": allocation, "settle_s": m["all_inside"]["settle_s"],
                         "time_outside_s": p["time_outside_s"], "max_excursion": p["max_excursion"],
                         "energy_thrust15": p["energy_thrust15"], "saturated_fraction": p["saturated_fraction"],
                         "worst_force_error": worst, "force_error_integral": integral})
            print(rows[-1], flush=True)
    return rows


def robustness(figure: Path) -> list[dict]:
    wu = load_preset("bluerov2_heavy_wu2018").values
    runs = {}
    for label, estimate in (("true values", 1.0), ("0.5 theta (bluerov2_cube.yaml)", 0.5), ("Wu (2018)", "wu")):
        cfg = load("bluerov2_cube")
        names = cfg["adaptation"]["parameters"]
        cfg["adaptation"]["initial_estimate"] = ({n: wu[n] for n in names} if estimate == "wu" else estimate)
        runs[label] = simulate(cfg)
    rows = []
    for label, (system, results, m) in runs.items():
        p = rt.metrics.energy_metrics(system.config, results, t_from=20.0, tolerance=1e-3)
        th = dict(zip(results.parameter_names, results.theta_hat[-1]))
        rows.append({"theta_hat0": label, "settle_s": [v["settle_s"] for v in m["region_functions"].values()],
                     "time_outside_s": p["time_outside_s"], "max_excursion": p["max_excursion"],
                     "peak_thrust": p["peak_thrust"], "theta_final": {k: th[k] for k in ("X_uu", "Y_vv", "Z_ww")}})
        print(rows[-1], flush=True)
    plot_robustness(runs, figure)
    return rows


def plot_robustness(runs: dict, figure: Path) -> None:
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for label, (_, results, _) in runs.items():
        excursion = np.max(results.outputs["task_f"] / np.maximum(results.outputs["task_grad_norm"], 1e-12), axis=1)
        axes[0].plot(results.t, np.maximum(excursion, 0) * 1e3, label=label)
        k = results.parameter_names.index("X_uu")
        axes[1].plot(results.t, results.theta_hat[:, k], label=f"{label}")
    axes[0].set_yscale("symlog", linthresh=1.0)
    axes[0].set_ylabel("largest distance outside\nthe region [mm or mrad]")
    axes[0].legend()
    axes[1].axhline(141.0, color="k", lw=0.8, ls="--", label="von Benzon X_u|u| = 141")
    axes[1].set_ylabel("X_u|u| estimate [N s²/m²]")
    axes[1].set_xlabel("t [s]")
    axes[1].legend(fontsize=8)
    fig.suptitle("BlueROV2 Heavy, moving cube: adapting on the von Benzon plant from the Wu (2018) estimates",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(figure, dpi=120)


def thrust_curve_rows() -> list[dict]:
    """bluerov2_cube through von Benzon's thrust curve (+-30.4 N at full command), the command
    inverting it exactly or taking the linear guess u = f / F(1)."""
    curve = load_preset("bluerov2_heavy").thrust_curve()
    rows = []
    for label, compensated in (("compensated (u = F^-1(f))", True), ("uncompensated (u = f / F(1))", False)):
        cfg = load("bluerov2_cube")
        cfg["plant"]["thrusters"].update(limit=30.0, reverse_limit=30.0, thrust_curve=curve,
                                         curve_compensated=compensated)
        system, results, m = simulate(cfg)
        p = rt.metrics.energy_metrics(system.config, results, t_from=20.0, tolerance=1e-3)
        whole = rt.metrics.energy_metrics(system.config, results, tolerance=1e-3)
        rows.append({"thrust_curve": label, "settle_s": [v["settle_s"] for v in m["region_functions"].values()],
                     "time_outside_s": p["time_outside_s"], "max_excursion": p["max_excursion"],
                     "saturated_fraction": whole["saturated_fraction"]})
        print(rows[-1], flush=True)
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_report_only(parser)
    args = parser.parse_args(argv)
    data_path = RESULTS / "bluerov2.json"
    if not args.report_only:
        data = {"allocation": allocation_rows(), "thrust_curve": thrust_curve_rows(),
                "robustness": robustness(DOCS / "bluerov2_robustness.png")}
        RESULTS.mkdir(exist_ok=True)
        write_json(data, data_path)
        print(f"wrote {data_path} and {DOCS / 'bluerov2_robustness.png'}")
    (RESULTS / "bluerov2.md").write_text(render_report(read_json(data_path)))
    print(f"wrote {RESULTS / 'bluerov2.md'}")
    return 0


def render_report(data: dict) -> str:
    return render("bluerov2.md.j2", {"d": data})


if __name__ == "__main__":
    raise SystemExit(main())
