"""`regiontrack study energy` on a tiny fixed subset (the study itself runs from the command).

Checked against: a hand-made Pareto example; paired savings, Pareto membership and the rendered
numbers recomputed here from the CSV rows; the config transforms (the scheduled law's widths in
world units, the sliding-mode sections) against the task configs.
"""

import copy
from dataclasses import asdict

import numpy as np
import pytest

import regiontrack as rt
from regiontrack.study import energy as study
from regiontrack.study.variants import GM_FRACTION, GM_TIME_CONSTANT, TOLERANCE, region_size


def test_pareto_mask_keeps_exactly_the_non_dominated_points():
    pts = np.array([[1.0, 5.0, 0.0],    # best energy
                    [2.0, 1.0, 0.0],    # best time outside
                    [2.0, 2.0, 0.0],    # dominated by the second
                    [3.0, 5.0, -1.0],   # best excursion
                    [1.0, 5.0, 0.0]])   # equal to the first: neither dominates the other
    assert study.pareto_mask(pts).tolist() == [True, True, False, True, True]


@pytest.fixture(scope="module")
def bases():
    return {task: study.load_base(path) for task, path in study.task_paths().items()}


def test_schedule_widths_are_a_third_of_the_smallest_world_half_width(bases):
    # cube: S = I, box 0.3 m and attitude 0.05 rad; pipe: sphere 1.2 shrinking as 1/(1 + 0.1 t) to t = 65 s
    assert study.schedule_widths(bases["cube"], 0.3) == pytest.approx([0.1, 0.05 / 3])
    assert study.schedule_widths(bases["pipe"], 1.2) == pytest.approx([1.2 / 7.5 / 3, 0.05 / 3])


def test_run_configs_validate_and_differ_only_where_they_should(bases):
    base = bases["cube"]
    b0 = region_size(base)
    for controller in study.CONTROLLERS:
        cfg = study.run_config(base, controller, b0, 0.2, 1, q=0.1 if controller == "scheduled" else None,
                               layer="outside")
        resolved = rt.load_config(cfg)
        assert resolved.controller.type == {"region": "region", "scheduled": "region"}.get(controller, controller)
        assert resolved.plant.current.gauss_markov.seed == 1
        if controller == "scheduled":
            ds = resolved.controller.damping_schedule
            assert ds.inside == pytest.approx([50, 50, 50, 2, 2, 2]) and ds.layer == "outside"
        if controller in ("smc", "stsmc"):
            assert resolved.controller.sliding_mode.gain == study.SLIDING_MODE[controller]["gain"]


@pytest.fixture(scope="module")
def tiny(bases, tmp_path_factory):
    """Region, scheduled, point and SMC on the cube at U = 0.3 m/s, one seed, 24 s runs."""
    base = copy.deepcopy(bases["cube"])
    base["simulation"]["duration"] = 24.0
    plan = study.Plan(speeds=[0.3], seeds=1, size_fractions=[1.0], schedules=[(0.0, "outside")], step_check=False)
    cache = tmp_path_factory.mktemp("c-cache-study")
    jobs = [j for j in study.plan_jobs(plan, {"cube": base}, str(cache)) if j.controller in
            ("region", "scheduled", "point", "smc")]
    out = tmp_path_factory.mktemp("study")
    rows, status = study.run_on_engine(jobs, {"cube": study.task_paths()["cube"]}, out / "sweeps", workers=1,
                                       cache_dir=cache, resume=False, quick=True)   # the study's own path
    assert status == "completed"
    study.write_csv(out / "energy.csv", rows)
    return plan, rows, out, jobs


def test_the_study_on_the_sweep_engine_equals_each_run_alone(tiny):
    _, rows, out, jobs = tiny
    sweep = rt.load_sweep(out / "sweeps" / "cube")
    assert list(sweep["run_id"]) == list(range(len(jobs))) and sweep["structure"].nunique() == len(jobs)
    for i in (3,):   # SMC: the same rows without the engine (rt.build + Simulator)
        alone = study.run_job(jobs[i])
        mine = [r for r in rows if r["controller"] == jobs[i].controller and r["layer"] == jobs[i].layer]
        assert [list(r) for r in mine] == [list(r) for r in alone]       # same columns, same order
        for a, b in zip(alone, mine):
            different = [k for k in a if k != "wall_s" and not (a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]))]
            assert not different, different


def test_tiny_study_rows_round_trip_and_complete(tiny):
    plan, rows, out, _ = tiny
    back = study.read_csv(out / "energy.csv")
    assert len(back) == len(rows) == 8 and all(r["status"] == "completed" for r in back)
    for a, b in zip(rows, back):
        for k in ("energy_thrust15", "energy_abs_tau", "outside_b0.3", "excursion_b0.3"):
            assert b[k] == pytest.approx(a[k], rel=1e-8)
    for r in back:
        run, = [x for x in back if x["window"] == "run" and x["controller"] == r["controller"]]
        assert run["energy_thrust15"] >= r["energy_thrust15"] > 0
        assert 0 < run["entry_b0.3"] < 10     # the approach: inside the task region within 10 s


def test_tiny_study_summary_and_report_follow_the_rows(tiny, bases):
    plan, rows, out, _ = tiny
    rows = study.read_csv(out / "energy.csv")
    summary = study.summarise(rows, plan.speeds, ["cube"])
    data = summary["tasks"]["cube"]
    steady = {(r["controller"], r["layer"]): r for r in rows if r["window"] == "steady"}
    sched, point, smc = steady[("scheduled", "outside")], steady[("point", "")], steady[("smc", "")]
    saving = next(s for s in data["savings"] if s["controller"] == "scheduled" and s["baseline"] == "point")
    assert saving["saving_power"]["mean"] == pytest.approx(
        100 * (1 - sched["energy_thrust15"] / point["energy_thrust15"]), rel=1e-12)
    assert saving["delta_outside"]["mean"] == pytest.approx(sched["outside_b0.3"] - point["outside_b0.3"], abs=1e-12)
    vs_smc = next(s for s in data["savings"] if s["controller"] == "region" and s["baseline"] == "smc")
    region = steady[("region", "")]
    assert vs_smc["saving_power"]["mean"] == pytest.approx(
        100 * (1 - region["energy_thrust15"] / smc["energy_thrust15"]), rel=1e-12)
    # Pareto membership recomputed from the rows: a variant is dominated iff another is no worse in all three
    objectives = {e["label"]: (steady[(e["controller"], e["layer"])]["energy_thrust15"] / point["energy_thrust15"],
                               e["outside"]["mean"], max(e["excursion"]["mean"], 0)) for e in data["entries"]}
    for e in data["entries"]:
        mine = np.array(objectives[e["label"]])
        dominated = any(np.all(np.array(o) <= mine) and np.any(np.array(o) < mine)
                        for k, o in objectives.items() if k != e["label"])
        assert e["pareto"] == (not dominated)
    meta = {"runs": 4, "wall_s": 1.0, "quick": True, "prefix": "energy", "plan": asdict(plan),
            "steady_from": study.STEADY_FROM, "tolerance": TOLERANCE, "gm_fraction": GM_FRACTION,
            "gm_time_constant": GM_TIME_CONSTANT, "width_fraction": study.WIDTH_FRACTION,
            "sliding_mode": study.sliding_mode_table({"cube": bases["cube"]}), "failed": [],
            "command": "regiontrack study energy --quick"}
    study.render_report(summary, meta, out / "energy.md")
    text = out / "energy.md"
    report = text.read_text()
    assert "## The answer" in report and "{{" not in report and "{%" not in report
    assert f"{saving['saving_power']['mean']:+.2g}" in report
    assert "| cube | SMC (boundary layer) | 500.0, 500.0, 500.0, 20.0, 20.0, 20.0 | 40, 40, 40, 2, 2, 2 |" in report


def test_cli_study_needs_a_name_and_report_only_needs_data(tmp_path, capsys):
    from regiontrack.cli import main

    assert main(["study"]) == 2
    assert "regiontrack study energy" in capsys.readouterr().err
    assert main(["study", "energy", "--report-only", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--report-only needs" in err and "energy.csv" in err
    assert list(tmp_path.iterdir()) == []      # nothing written
    with pytest.raises(SystemExit) as info:
        main(["study", "energy", "--help"])
    assert info.value.code == 0 and "--quick" in capsys.readouterr().out


def test_report_only_writes_strict_json_and_renders_unknown_values(tiny, capsys):
    import json

    from regiontrack.cli import main

    _, _, out, _ = tiny
    (out / "energy_summary.json").write_text('{"meta": {"runs": null, "wall_s": null}}')   # unknown: null
    assert main(["study", "energy", "--report-only", "--out", str(out)]) in (0, 1)
    text = (out / "energy_summary.json").read_text()

    def refuse(token):
        raise ValueError(f"not strict JSON: {token}")

    data = json.loads(text, parse_constant=refuse)          # no NaN / Infinity tokens
    assert data["meta"]["runs"] is None
    nulls = data.get("non_finite", {}).get("values", {})
    assert all(v in ("nan", "inf", "-inf") for v in nulls.values())
    report = (out / "energy.md").read_text()
    assert "(None runs, n/a s wall" in report and "{{" not in report
