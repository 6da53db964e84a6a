"""Benchmark reports are rendered from their saved data: the committed report of benchmarks/derivatives.py
is exactly what its template makes of the committed CSV and JSON, and the shared harness is strict."""

from __future__ import annotations

import sys
from pathlib import Path

import jinja2
import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))
import _harness as harness  # noqa: E402


def test_committed_derivatives_report_is_rendered_from_its_data():
    """A number edited into derivatives.md by hand, or data re-measured without re-rendering, fails here."""
    import derivatives

    results = BENCHMARKS / "results"
    rows, data = derivatives.load_data(results, "derivatives")
    assert (results / "derivatives.md").read_text() == derivatives.render_report(rows, data, "derivatives")
    assert len(rows) > 1000 and data["settings"]["quick"] is False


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
    harness.write_json({"v": [1.5, float("inf")], "n": 3}, tmp_path / "d.json")
    assert harness.read_json(tmp_path / "d.json") == {"v": [1.5, None], "n": 3}
    assert [harness.sci(x) for x in (None, float("nan"), 0.0, 1.23e-7)] == ["-", "-", "0", "1.2e-07"]
    assert harness.markdown_table(["a", "b"], [["1", "2"]]) == "| a | b |\n|---|---|\n| 1 | 2 |"
