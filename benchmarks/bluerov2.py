"""BlueROV2 Heavy studies: allocation when saturating, and robustness to the Wu (2018) estimates.

    python benchmarks/bluerov2.py            # the three studies (~4 min on 2 cores)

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

Writes benchmarks/results/bluerov2.md (tables) and the figure.
"""

from __future__ import annotations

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


def allocation_rows() -> list[str]:
    cases = [("bluerov2_station_current", load("bluerov2_station_current"))]
    for limit in (20.0, 10.0):
        cut = load("bluerov2_cube")
        cut["plant"]["thrusters"].update(limit=limit, reverse_limit=0.8 * limit)
        cases.append((f"bluerov2_cube, limits {limit:g} N / -{0.8 * limit:g} N", cut))
    lines = ["| run | allocation | settle (all) [s] | outside > 1 cm [s] | max excursion [m] | "
             "∫Σ\\|f\\|^1.5 dt [N^1.5 s] | saturated [% of time] | worst \\|B f - tau\\| [N] | ∫\\|B f - tau\\|² dt [N² s] |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for label, base in cases:
        for allocation in ("pseudo_inverse", "saturation_aware"):
            cfg = copy.deepcopy(base)
            cfg["plant"]["thrusters"]["allocation"] = allocation
            system, results, m = simulate(cfg)
            p = rt.metrics.energy_metrics(system.config, results, tolerance=0.01)
            settle = m["all_inside"]["settle_s"]
            worst, integral = force_error(system, results)
            lines.append(f"| {label} | {allocation} | {settle if settle is not None else 'never'} | "
                         f"{p['time_outside_s']:.2f} | {p['max_excursion']:.3f} | {p['energy_thrust15']:.0f} | "
                         f"{100 * p['saturated_fraction']:.1f} | {worst:.2f} | {integral:.2f} |")
            print(lines[-1], flush=True)
    return lines


def robustness(figure: Path) -> list[str]:
    wu = load_preset("bluerov2_heavy_wu2018").values
    runs = {}
    for label, estimate in (("true values", 1.0), ("0.5 theta (bluerov2_cube.yaml)", 0.5), ("Wu (2018)", "wu")):
        cfg = load("bluerov2_cube")
        names = cfg["adaptation"]["parameters"]
        cfg["adaptation"]["initial_estimate"] = ({n: wu[n] for n in names} if estimate == "wu" else estimate)
        runs[label] = simulate(cfg)
    lines = ["| theta_hat(0) | settle x, y, z, phi, theta, psi [s] | outside after 20 s [s] | "
             "worst excursion after 20 s [mm] | peak thrust after 20 s [N] | X_uu, Y_vv, Z_ww at 65 s (true 141, 217, 190) |",
             "| --- | --- | --- | --- | --- | --- |"]
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for label, (system, results, m) in runs.items():
        settle = [v["settle_s"] for v in m["region_functions"].values()]
        p = rt.metrics.energy_metrics(system.config, results, t_from=20.0, tolerance=1e-3)
        th = dict(zip(results.parameter_names, results.theta_hat[-1]))
        lines.append(f"| {label} | {', '.join('never' if s is None else f'{s:.2f}' for s in settle)} | "
                     f"{p['time_outside_s']:.2f} | {1e3 * max(p['max_excursion'], 0):.1f} | {p['peak_thrust']:.1f} | "
                     f"{th['X_uu']:.1f}, {th['Y_vv']:.1f}, {th['Z_ww']:.1f} |")
        print(lines[-1], flush=True)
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
    return lines


def thrust_curve_rows() -> list[str]:
    """bluerov2_cube through von Benzon's thrust curve (+-30.4 N at full command), the command
    inverting it exactly or taking the linear guess u = f / F(1)."""
    curve = load_preset("bluerov2_heavy").thrust_curve()
    lines = ["| thrust curve | settle x, y, z, phi, theta, psi [s] | outside after 20 s [s] | "
             "worst excursion after 20 s [mm] | saturated [% of time] |", "| --- | --- | --- | --- | --- |"]
    for label, compensated in (("compensated (u = F^-1(f))", True), ("uncompensated (u = f / F(1))", False)):
        cfg = load("bluerov2_cube")
        cfg["plant"]["thrusters"].update(limit=30.0, reverse_limit=30.0, thrust_curve=curve,
                                         curve_compensated=compensated)
        system, results, m = simulate(cfg)
        settle = [v["settle_s"] for v in m["region_functions"].values()]
        p = rt.metrics.energy_metrics(system.config, results, t_from=20.0, tolerance=1e-3)
        whole = rt.metrics.energy_metrics(system.config, results, tolerance=1e-3)
        lines.append(f"| {label} | {', '.join('never' if s is None else f'{s:.2f}' for s in settle)} | "
                     f"{p['time_outside_s']:.2f} | {1e3 * max(p['max_excursion'], 0):.1f} | "
                     f"{100 * whole['saturated_fraction']:.1f} |")
        print(lines[-1], flush=True)
    return lines


def main() -> int:
    out = ["# BlueROV2 Heavy studies", "",
           "Generated by `python benchmarks/bluerov2.py` (machine shared by several jobs; no timings).", "",
           "## Allocation when the thrusters saturate", ""]
    out += allocation_rows()
    out += ["", "## Thrust curve: von Benzon's F(u), limits +-30 N, the command inverting it or not", ""]
    out += thrust_curve_rows()
    out += ["", "## Robustness: adapting from the Wu (2018) estimates on the von Benzon (2022) plant", ""]
    out += robustness(DOCS / "bluerov2_robustness.png")
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "bluerov2.md").write_text("\n".join(out) + "\n")
    print(f"wrote {RESULTS / 'bluerov2.md'} and {DOCS / 'bluerov2_robustness.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
