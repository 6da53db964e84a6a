"""Results as a first-class object: load round-trips bit for bit, named signals agree with an
independent computation from the state, slicing, pandas/CSV export, the schema in
results.npz, older files, and ``regiontrack run --set`` / ``--duration`` / ``plot``."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

import regiontrack as rt
from regiontrack.experiment import run_experiment
from regiontrack.metrics import compute_metrics
from regiontrack.results import FORMAT_VERSION, ResultsFormatError

from conftest import CONFIGS


@pytest.fixture(scope="module")
def run(tmp_path_factory, cache_dir):
    """configs/cube.yaml for 3 s, saved (uncompressed) without figures."""
    out = tmp_path_factory.mktemp("run")
    result = run_experiment(rt.load_config(CONFIGS / "cube.yaml", ["simulation.duration=3"]), out,
                            plots=False, cache_dir=cache_dir, progress=False)
    return result, out


def _assert_same(a, b):
    assert np.array_equal(a.t, b.t) and a.t.dtype == b.t.dtype
    assert np.array_equal(a.x, b.x)
    assert list(a.outputs) == list(b.outputs)
    for key in a.outputs:
        assert a.outputs[key].dtype == b.outputs[key].dtype
        assert np.array_equal(a.outputs[key], b.outputs[key]), key      # bit for bit
    assert np.array_equal(a.inside, b.inside)
    assert (a.parameter_names, a.status, a.message, a.entry_tolerance) == (
        b.parameter_names, b.status, b.message, b.entry_tolerance)
    assert a.timings == b.timings
    assert a.config == b.config
    assert np.array_equal(a.theta_true, b.theta_true)


def test_load_results_round_trips_bit_for_bit_with_equal_metrics(run):
    result, out = run
    loaded = rt.load_results(out)
    _assert_same(result.results, loaded)
    assert loaded.metrics == json.loads(json.dumps(result.metrics))       # metrics.json as written
    recomputed = compute_metrics(loaded.config, loaded)
    assert recomputed == compute_metrics(result.config, result.results)   # and from the loaded arrays
    assert rt.load_results(out / "results.npz").status == "completed"     # the file itself works too


def test_compressed_files_load_the_same(run, tmp_path):
    result, _ = run
    result.results.save(tmp_path / "plain.npz")
    result.results.save(tmp_path / "packed.npz", compress=True)
    assert (tmp_path / "packed.npz").stat().st_size < (tmp_path / "plain.npz").stat().st_size
    _assert_same(rt.load_results(tmp_path / "plain.npz"), rt.load_results(tmp_path / "packed.npz"))


def test_named_signals_match_the_state_and_the_region_definition(run):
    res = rt.load_results(run[1])
    eta, eta_o = res.x[:, :6], res.outputs["eta_o"]
    assert np.array_equal(res["psi"], eta[:, 5]) and np.array_equal(res["eta.psi"], eta[:, 5])
    assert np.array_equal(res["w"], res.x[:, 8]) and np.array_equal(res["v.v"], res.x[:, 7])
    assert res["v"].shape == (len(res.t), 6)                             # 'v' alone: the velocity vector
    assert np.array_equal(res.signal("tau.X"), res.outputs["tau"][:, 0])
    assert np.array_equal(res["m_T"], res.x[:, 12 + res.parameter_names.index("m_T")])
    assert res.unit("tau.K") == "N m" and res.unit("r") == "rad/s" and res.unit("V") == "J"
    # regions[1] of cube.yaml is the attitude box, +-0.05 rad, S = I: f = (psi - psi_o)^2 - 0.05^2
    expected = (eta[:, 5] - eta_o[:, 5]) ** 2 - 0.05**2
    np.testing.assert_allclose(res.region_function("regions[1].psi"), expected, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(res.region_function("regions[1].psi", "distance"),
                               expected / (2 * np.abs(eta[:, 5] - eta_o[:, 5])), rtol=1e-9)
    with pytest.raises(KeyError, match="regions\\[0\\].x"):
        res.region_function("regions[7].x")
    with pytest.raises(KeyError, match="no signal named 'tau.Q'"):
        res.signal("tau.Q")


def test_between_slices_every_array_and_recomputes_metrics(run):
    res = rt.load_results(run[1])
    part = res.between(1.0, 2.0)
    keep = (res.t >= 1.0 - 1e-9) & (res.t <= 2.0 + 1e-9)
    assert part.t[0] == pytest.approx(1.0) and part.t[-1] == pytest.approx(2.0)
    assert np.array_equal(part.x, res.x[keep]) and np.array_equal(part.inside, res.inside[keep])
    assert all(np.array_equal(part.outputs[k], res.outputs[k][keep]) for k in res.outputs)
    assert part.metrics["simulated_s"] == pytest.approx(2.0) and part.metrics["samples"] == keep.sum()
    with pytest.raises(ValueError, match="no samples between"):
        res.between(10, 20)


def test_to_pandas_has_a_column_per_signal_and_csv_round_trips(run, tmp_path):
    import pandas as pd

    res = rt.load_results(run[1])
    df = res.to_pandas()
    schema = res.schema["arrays"]
    assert len(df.columns) == sum(len(s["columns"]) for name, s in schema.items() if name not in ("t", "theta_true"))
    assert np.array_equal(df.index.to_numpy(), res.t) and df.index.name == "t"
    assert np.array_equal(df["eta.x"].to_numpy(), res.x[:, 0])
    assert np.array_equal(df["tau.N"].to_numpy(), res.outputs["tau"][:, 5])
    assert np.array_equal(df["V"].to_numpy(), res.outputs["V"][:, 0])
    assert df["inside"].dtype == bool and df.attrs["units"]["tau.N"] == "N m"
    assert "task_f.regions[1].psi" in df.columns
    back = pd.read_csv(res.to_csv(tmp_path / "run.csv"), index_col="t")
    assert list(back.columns) == list(df.columns)
    numeric = [c for c in df.columns if df[c].dtype != bool]
    assert np.array_equal(back[numeric].to_numpy(), df[numeric].to_numpy())   # %.17g: exact


def test_the_file_records_names_and_units_of_every_array(run):
    data = np.load(run[1] / "results.npz")
    schema = json.loads(str(data["schema"]))
    assert schema["version"] == FORMAT_VERSION
    meta = {"schema", "config", "timings", "parameter_names", "status", "message", "entry_tolerance"}
    for key in data.files:
        if key in meta:
            continue
        spec = schema["arrays"][key]
        width = 1 if data[key].ndim == 1 and key != "theta_true" else data[key].shape[-1]
        assert len(spec["columns"]) == len(spec["units"]) == width, key
    assert schema["arrays"]["tau"]["units"] == ["N", "N", "N", "N m", "N m", "N m"]
    assert schema["arrays"]["task_f"]["columns"][3:] == ["regions[1].phi", "regions[1].theta", "regions[1].psi"]


def test_files_from_before_the_schema_are_refused_with_the_reason(run, tmp_path):
    result, out = run
    old = result.results.arrays()             # format 1: the arrays only, no schema
    np.savez_compressed(tmp_path / "results.npz", **{k: v for k, v in old.items() if v is not None})
    with pytest.raises(ResultsFormatError, match="no schema .*re-run the config"):
        rt.load_results(tmp_path)
    data = dict(np.load(out / "results.npz"))
    del data["task_f"]
    np.savez(tmp_path / "results.npz", **data)
    with pytest.raises(ResultsFormatError, match="lacks task_f"):
        rt.load_results(tmp_path)


def test_a_config_beside_the_file_serves_when_none_is_stored(run, tmp_path):
    result, out = run
    data = dict(np.load(out / "results.npz"))
    del data["config"]
    np.savez(tmp_path / "results.npz", **data)
    with pytest.warns(UserWarning, match="no config"):
        assert rt.load_results(tmp_path).config is None
    (tmp_path / "config.resolved.yaml").write_text((out / "config.resolved.yaml").read_text())
    loaded = rt.load_results(tmp_path)
    assert np.array_equal(loaded.x, result.results.x) and loaded.config == result.config


def test_newer_or_broken_files_say_why(run, tmp_path):
    data = dict(np.load(run[1] / "results.npz"))
    schema = json.loads(str(data["schema"]))
    schema["version"] = FORMAT_VERSION + 1
    data["schema"] = np.array(json.dumps(schema))
    np.savez(tmp_path / "results.npz", **data)
    with pytest.raises(ResultsFormatError, match="newer than this regiontrack reads"):
        rt.load_results(tmp_path)
    (tmp_path / "results.npz").write_bytes(b"not a zip")
    with pytest.raises(ResultsFormatError, match="not a readable"):
        rt.load_results(tmp_path)
    with pytest.raises(ResultsFormatError, match="no such results file"):
        rt.load_results(tmp_path / "nowhere")


# ----------------------------------------------------------------------------- the command line
def _cli(*args):
    return subprocess.run([sys.executable, "-m", "regiontrack", *map(str, args)],
                          capture_output=True, text=True, timeout=300)


def test_set_and_duration_override_the_config_and_are_recorded(tmp_path, cache_dir):
    from regiontrack.cli import main

    out = tmp_path / "o"
    assert main(["run", str(CONFIGS / "cube.yaml"), "--set", "controller.Kv[0]=300", "--set", "regions[0].kp=25",
                 "--duration", "1", "--out", str(out), "--no-plots", "--quiet", "--cache-dir", str(cache_dir)]) == 0
    resolved = yaml.safe_load((out / "config.resolved.yaml").read_text())
    assert resolved["overrides"] == ["controller.Kv[0]=300", "regions[0].kp=25", "simulation.duration=1.0"]
    assert resolved["controller"]["Kv"][0] == 300 and resolved["regions"][0]["kp"] == 25
    res = rt.load_results(out)
    assert res.t[-1] == pytest.approx(1.0) and res.config.controller.Kv[0] == 300


@pytest.mark.parametrize("assignment, named", [
    ("simulatoin.duration=3", "simulatoin.duration"),
    ("regions[0].radius=1", "regions[0].radius"),
    ("regions[9].kp=1", "regions[9].kp"),
    ("controller.Kv.x=1", "controller.Kv.x"),
    ("controller.Kv[0]=-5", "controller.Kv[0]"),          # a known path with a bad value
])
def test_set_with_a_bad_key_path_exits_2_naming_it(assignment, named):
    from regiontrack.cli import main

    with pytest.raises(rt.ConfigError, match=named.replace("[", "\\[").replace("]", "\\]")):
        rt.load_config(CONFIGS / "cube.yaml", [assignment])
    assert main(["run", str(CONFIGS / "cube.yaml"), "--set", assignment, "--no-plots", "--quiet"]) == 2


def test_set_unknown_path_from_a_shell(tmp_path):
    proc = _cli("run", CONFIGS / "cube.yaml", "--set", "simulatoin.duration=3", "--out", tmp_path / "x")
    assert proc.returncode == 2
    assert "simulatoin.duration" in proc.stderr and "unknown key path" in proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "x").exists()


def test_plot_re_renders_a_saved_run(run, tmp_path, capsys):
    from regiontrack.cli import main

    _, out = run
    assert main(["plot", str(out), "--only", "errors", "--only", "forces", "--format", "svg", "--format", "png",
                 "--style", "paper", "--out", str(tmp_path)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["errors.png", "errors.svg", "forces.png", "forces.svg"]
    assert "config cube" in (tmp_path / "errors.svg").read_text()        # in the file's metadata
    capsys.readouterr()
    assert main(["plot", str(out), "--only", "nonsense"]) == 2
    err = capsys.readouterr().err
    assert "no such figure" in err and "snapshots" in err
    assert main(["plot", str(tmp_path / "empty")]) == 2
    assert "no such results file" in capsys.readouterr().err
