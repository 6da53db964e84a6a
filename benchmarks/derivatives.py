"""Accuracy and cost of the derivatives in the region tracking law.

The toolkit takes every derivative of Li, Hou & Cheah's law by CasADi AD:

- ``vr_dot``  v_r' of eq. (12): the derivative of v_r(t, eta) (eq. 11) along the
  flow, v_r' = (dv_r/deta) J(eta) v + dv_r/dt, i.e. d/dh v_r(t + h, eta + h J(eta) v)
  at h = 0 (v_r does not depend on v, so this line derivative is exact);
- ``grad_f``  df_i/d dEtaS, the gradient of every region function (rows);
- ``dxi_dot`` dXi' along the same line (dXi = sum_i kp_i max(0, f_i) grad f_i
  is only C^0 across the region boundary, so dXi' and v_r' jump there);
- ``Yd``      the regressor, the Jacobian in theta of M v_r' + C v_r + D v_r + g.

Each is compared with a 50-digit mpmath reference (``benchmarks/_reference.py``;
the exact formula (12) evaluated at mp.dps = 50 and cross-checked against
mpmath.diff), together with central and forward finite differences of the
toolkit's own functions over a step sweep, complex-step differentiation of a
NumPy complex re-implementation, and the paper's formula (12) coded by hand in
NumPy.  States are drawn inside the region, outside it, and within 1e-6 of its
boundary, on both paper configs.

Measure -> data -> report: the measurement writes ``derivatives.csv`` (every
error) and ``derivatives.json`` (settings, machine, timings, checks, boundary
and tie diagnostics); the report ``derivatives.md`` (template
``benchmarks/templates/derivatives.md.j2``) and ``derivatives_step_sweep.png``
are rendered from those two files only, so ``--report-only`` re-renders them
without measuring.  All in ``benchmarks/results/``; with ``--quick`` the same
as ``derivatives_quick.*``.  Timing, machine info, tables and the data files
come from the shared ``benchmarks/_harness.py``.

Run from the repository root::

    .venv/bin/python benchmarks/derivatives.py                 # full (about 50 s idle)
    .venv/bin/python benchmarks/derivatives.py --quick         # a few states, < 1 min
    .venv/bin/python benchmarks/derivatives.py --report-only   # re-render from the saved data
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

import _reference as ref  # noqa: E402  (benchmarks/_reference.py)
from _derivatives.methods import (  # noqa: E402
    _fmax_tie_slope,
    evaluate_state,
    tie_diagnostic,
    time_methods,
    value_agreement,
)
from _derivatives.report import load_data, render_report, write_report  # noqa: E402,F401  (tests use the first two)
from _derivatives.setup import (  # noqa: E402
    CONFIGS,
    CS_STEP,
    Implementations,
    _vec,
    compute_reference,
    implementations,
    input_sensitivity,
    make_states,
    reference_crosscheck,
)
from _harness import add_report_only, machine_info, write_csv, write_json  # noqa: E402


# =========================================================================== main
def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="2 states per class, few timing repeats (< 1 min)")
    p.add_argument("--states", type=int, default=None, help="states per class and config (default 20; quick 2)")
    p.add_argument("--repeats", type=int, default=None, help="timing repeats (default 2000; quick 100)")
    p.add_argument("--seed", type=int, default=2010)
    p.add_argument("--out", type=pathlib.Path, default=HERE / "results", help="output directory")
    p.add_argument("--configs", nargs="+", default=list(CONFIGS))
    add_report_only(p)
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    stem = "derivatives_quick" if args.quick else "derivatives"   # --quick never overwrites the full results
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.report_only:
        rows, data = measure(args)
        write_csv(rows, args.out / f"{stem}.csv")
        write_json(data, args.out / f"{stem}.json")
    report = write_report(args.out, stem)
    print(report)
    print(f"\nwrote {args.out / (stem + '.md')}, {stem}.csv, {stem}.json, {stem}_step_sweep.png")
    return 0


def _time_law_checks(impl: Implementations) -> tuple[float, float]:
    """The hand-written time law against the parsed config, and CasADi's d/dt, d2/dt2 against mpmath."""
    hand_vs_config = 0.0
    for tt in (0.0, 13.7, 42.0):
        a, b = impl.hand.time_law(tt), impl.time_law(tt, ref.FLOAT)
        for x, y in zip((a.eta_o, a.eta_o_dot, a.eta_o_ddot, a.S, a.S_dot, a.S_ddot),
                        (b.eta_o, b.eta_o_dot, b.eta_o_ddot, b.S, b.S_dot, b.S_ddot)):
            hand_vs_config = max(hand_vs_config, float(np.max(np.abs(x - y))))
    return hand_vs_config, max(impl.time_law.float_derivative_error(tt) for tt in (0.0, 13.7, 42.0))


def measure(args) -> tuple[list[dict], dict]:
    """Every error (CSV rows) and everything else the report states (JSON data)."""
    n_states = args.states or (2 if args.quick else 20)
    repeats = args.repeats or (100 if args.quick else 2000)
    mp_repeats = 3 if args.quick else 15
    start = time.perf_counter()
    rows: list[dict] = []
    data: dict = {"settings": {"quick": args.quick, "states_per_class": n_states, "seed": args.seed,
                               "repeats": repeats, "mp_repeats": mp_repeats},
                  "machine": machine_info(("casadi", "numpy", "mpmath")), "configs": [], "counts": [],
                  "timings": [], "gaps": [], "values": [], "checks": [], "crossing": [], "tie": [],
                  "constants": {"mp_dps": ref.MP_DPS, "cs_step": CS_STEP, "fmax_tie_slope": _fmax_tie_slope()}}
    for k, path in enumerate(args.configs):
        impl = implementations(path)
        data["configs"].append(impl.name)
        states = make_states(impl, n_states, np.random.default_rng([args.seed, k]))
        jiggle_rng = np.random.default_rng([args.seed, k, 1])
        counts: dict[str, int] = {}
        for st in states:
            compute_reference(impl, st)
            rows += evaluate_state(impl, st)
            rows += input_sensitivity(impl, st, jiggle_rng)
            data["gaps"].append([impl.name, st.cls, reference_crosscheck(impl, st)])
            data["values"].append([impl.name, st.cls, {**value_agreement(impl, st),
                                                       **{q + " floor": x for q, x in st.value_floor.items()}}])
            counts[st.cls] = counts.get(st.cls, 0) + 1
            if st.cls == "boundary":
                data["crossing"].append([impl.name, st.f_near, st.h_cross, st.note])
        data["counts"] += [[impl.name, cls, n] for cls, n in counts.items()]
        # checks of the inputs shared by the methods
        ad = np.array([_vec(impl.toolkit.vr_dot(s.t, s.eta, s.v)) for s in states])
        ctrl = np.array([_vec(impl.toolkit.controller(s.t, s.eta, s.v, impl.system.theta_true)[4]) for s in states])
        data["checks"].append([impl.name, float(np.max(np.abs(ad - ctrl))), *_time_law_checks(impl),
                               impl.hand_time_law_name])
        rep = next(s for s in states if s.cls == "outside" and s.note == "") if n_states > 1 else states[0]
        data["timings"] += time_methods(impl, rep, repeats, mp_repeats)
        if impl.name == "paper_cube":
            data["tie"] = [list(row) for row in tie_diagnostic(impl)]
    data["machine"]["load_average_at_end"] = machine_info(())["load_average"]
    data["seconds"] = time.perf_counter() - start
    return rows, data



if __name__ == "__main__":
    raise SystemExit(main())
