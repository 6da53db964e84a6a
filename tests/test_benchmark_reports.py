"""Benchmark reports are rendered from their saved data: the committed report of every benchmark
script with a template (derivatives, speed and the README's speed block, parametric, fleet,
bluerov2) is exactly what its template makes of the committed CSV and JSON (results_io.py, which
has no committed data, against known numbers), and the shared harness is strict."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import jinja2
import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
RESULTS = BENCHMARKS / "results"
README = BENCHMARKS.parent / "README.md"
sys.path.insert(0, str(BENCHMARKS))
import _harness as harness  # noqa: E402


def test_committed_derivatives_report_is_rendered_from_its_data():
    """A number edited into derivatives.md by hand, or data re-measured without re-rendering, fails here."""
    import derivatives

    rows, data = derivatives.load_data(RESULTS, "derivatives")
    assert (RESULTS / "derivatives.md").read_text() == derivatives.render_report(rows, data, "derivatives")
    assert len(rows) > 1000 and data["settings"]["quick"] is False


def test_committed_speed_report_and_readme_block_are_rendered_from_their_data():
    from _speed import report

    data = report.load(RESULTS, "speed")
    assert (RESULTS / "speed.md").read_text() == report.render_report(data, "speed")
    block = re.search(r"<!-- begin speed [^\n]*-->\n(.*?)<!-- end speed -->", README.read_text(), re.S).group(1)
    assert block == report.render_readme(data, "speed")
    assert data.meta["settings"]["quick"] is False and len(data.rows) > 200


def test_speed_report_quotes_the_data_not_the_current_configs():
    """The integrator and tolerances a sentence names are the ones the run used (speed.json), and a
    changed median changes the report: no sentence outlives its numbers."""
    from _speed import report

    data = report.load(RESULTS, "speed")
    data.rows = [r for r in data.rows if r["section"] != "cvodes"]    # as a run measures them now: meta.solver
    data = report.SpeedData(data.rows, data.meta)
    data.meta["integrators"]["paper_cube"] = {"integrator": "auto", "step": None, "rtol": 1e-10, "atol": 1e-10}
    text = report.render_report(data, "speed")
    assert "rtol = atol = 1e-10" in text and "rtol = atol = 1e-8) has to resolve" not in text
    assert "paper cube (auto)" in report.render_readme(data, "speed")
    data.meta["solver"] = {   # the integrator's own statistics of the timed runs (Results.integrator_log)
        "paper_cube": {"method": "auto", "dop853": {"accepted_steps": 1200, "rejected_steps": 30,
                                                    "rhs_evaluations": 15000, "stiffness_detections": 1},
                       "bdf": {"steps": 2500, "rhs_evaluations": 4000, "jacobian_setups": 700},
                       "switches": [{"t_s": 0.0123, "to": "bdf", "reason": "stiff"}]},
        "cube_cvodes": {"method": "cvodes", "cvodes": {"steps": 1474, "rhs_evaluations": 2228, "jacobian_setups": 577,
                                                       "chunks": 13}}}
    text = report.render_report(data, "speed")
    assert ("(DOP853: 1,200 accepted and 30 rejected steps, 15,000 right-hand-side evaluations; BDF: 2,500 steps, "
            "4,000 right-hand-side evaluations, 700 Jacobian setups; 1 switch: to bdf at t = 0.0123 s over the 65 s)"
            in text)
    assert "(1,474 steps and 2,228 right-hand-side evaluations, against 260 000 for RK4 at 1 kHz)" in text
    before = report.render_report(data, "speed")
    row = next(r for r in data.rows if (r["section"], r["config"], r["item"]) == ("per_step", "cube", "rollout"))
    row["median"] *= 2
    assert report.render_report(data, "speed") != before


def test_committed_parametric_fleet_and_bluerov2_reports_are_rendered_from_their_data():
    import bluerov2
    import fleet
    import parametric

    assert (RESULTS / "parametric.md").read_text() == parametric.render_report(
        harness.read_json(RESULTS / "parametric.json"))
    rows, data = fleet.load_data("fleet")
    assert (RESULTS / "fleet.md").read_text() == fleet.render_report(rows, data)
    assert (RESULTS / "bluerov2.md").read_text() == bluerov2.render_report(harness.read_json(RESULTS / "bluerov2.json"))


def test_results_io_report_is_filled_from_its_data():
    """results_io.py has no committed data: its template against numbers whose derived cells are known."""
    data = {"config": "cube.yaml", "samples": 6501, "reps": 5, "simulate_s": 0.05, "save_plain_s": 0.01,
            "save_compressed_s": 0.15, "compressed_over_plain": 15.0, "size_plain_b": 2_000_000,
            "size_compressed_b": 1_600_000, "load_plain_s": 0.002, "load_compressed_s": 0.004, "figures_s": 3.0,
            "figure_files": 13, "animation_s": 6.0, "animation_duration_s": 10.0, "animation_frames": 101,
            "animation_size_b": 1_280_000}
    text = harness.render("results_io.md.j2", {"d": data})
    assert "| save results.npz, compressed (--compress) | 0.150 | 1.60 MB (20 % smaller) |" in text
    assert "side by side: 15.0x" in text and "(101 frames), GIF | 6.000 | 1.28 MB |" in text
    with pytest.raises(jinja2.UndefinedError):
        harness.render("results_io.md.j2", {"d": {k: v for k, v in data.items() if k != "figures_s"}})


def test_harness_templates_are_strict(tmp_path, monkeypatch):
    (tmp_path / "t.md.j2").write_text("{{ a | sci }} {{ missing }}\n")
    monkeypatch.setattr(harness, "TEMPLATES", tmp_path)
    with pytest.raises(jinja2.UndefinedError):
        harness.render("t.md.j2", {"a": 1.0})


def test_harness_csv_and_json_round_trip(tmp_path):
    rows = [{"name": "a", "x": 1.234567891, "step": ""}, {"name": "b", "x": float("nan"), "step": "1e-06"}]
    harness.write_csv(rows, tmp_path / "r.csv")
    back = harness.read_csv(tmp_path / "r.csv", ["x"])
    assert back[0]["x"] == pytest.approx(1.234568, rel=1e-7) and back[1]["step"] == "1e-06"
    harness.write_csv(rows[:1], tmp_path / "exact.csv", float_format=None)
    assert harness.read_csv(tmp_path / "exact.csv", ["x"])[0]["x"] == 1.234567891
    harness.write_json({"v": [1.5, float("inf")], "n": 3}, tmp_path / "d.json")
    assert harness.read_json(tmp_path / "d.json") == {"v": [1.5, None], "n": 3}
    assert [harness.sci(x) for x in (None, float("nan"), 0.0, 1.23e-7)] == ["-", "-", "0", "1.2e-07"]
    assert harness.markdown_table(["a", "b"], [["1", "2"]]) == "| a | b |\n|---|---|\n| 1 | 2 |"


def test_harness_timing_and_round_robin():
    calls = []
    samples = harness.timed_s(lambda: calls.append(1), 4, warmup=2)
    assert len(samples) == 4 and len(calls) == 6 and all(s >= 0 for s in samples)
    order = []
    out = harness.round_robin({"a": lambda: order.append("a") or [1.0], "b": lambda: order.append("b") or [2.0]}, 3)
    assert order == ["a", "b"] * 4 and out == {"a": [1.0] * 3, "b": [2.0] * 3}
