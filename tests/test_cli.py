"""The command line: a run's files, and bad input (exit status 2, key path named, no traceback)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

import regiontrack as rt
from regiontrack.cli import main
from regiontrack.simulation import Simulator

from conftest import CONFIGS, config_dict


def _write(tmp_path, cfg, name="c.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(cfg))
    return path


def _cli(*args):
    """Run the CLI in a fresh interpreter, as a user would."""
    return subprocess.run([sys.executable, "-m", "regiontrack", *map(str, args)],
                          capture_output=True, text=True, timeout=300)


def test_run_writes_results_metrics_config_and_figures(tmp_path, cache_dir):
    cfg = config_dict("pipe", duration=3.0)
    out = tmp_path / "out"
    proc = _cli("run", _write(tmp_path, cfg), "--out", out, "--quiet")
    assert proc.returncode == 0, proc.stderr
    data = np.load(out / "results.npz")
    for key in ("t", "eta", "v", "tau", "theta_hat", "eta_o", "dxi", "f", "s", "V", "V_dot_bound", "inside"):
        assert key in data, key
    n = len(data["t"])
    assert data["eta"].shape == (n, 6) and data["tau"].shape == (n, 6) and data["inside"].shape == (n,)
    # the saved samples obey the kinematics: d eta/dt ~ J(eta) v (independent check of the file)
    system = rt.build(cfg)
    J = np.array(system.dynamics(eta=data["eta"][100], v=data["v"][100], tau=np.zeros(6),
                                 theta=system.theta_true)["eta_dot"]).ravel()
    fd = (data["eta"][101] - data["eta"][99]) / (data["t"][101] - data["t"][99])
    np.testing.assert_allclose(fd, J, atol=2e-3)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "completed"
    assert set(metrics["peak_abs_tau"]) == {"X", "Y", "Z", "K", "M", "N"}
    assert metrics["peak_abs_tau"]["X"] == pytest.approx(np.abs(data["tau"][:, 0]).max())
    assert "pipe_clearance" in metrics and "lyapunov" in metrics and "wall_time_s" in metrics
    resolved = yaml.safe_load((out / "config.resolved.yaml").read_text())
    assert resolved.pop("regiontrack_version") == rt.__version__
    assert rt.load_config(resolved) == rt.load_config(cfg)
    for fig in ("errors.png", "path3d.png", "lyapunov.png", "parameters.png", "pipe.png"):
        assert (out / fig).stat().st_size > 1000


def test_a_diverging_run_exits_1_and_keeps_its_results(tmp_path, cache_dir):
    cfg = config_dict("cube", duration=3.0)
    cfg["simulation"]["sanity"] = {"max_position_error": 10.0, "max_speed": 0.5, "max_parameter": 1e8}
    out = tmp_path / "div"
    proc = _cli("run", _write(tmp_path, cfg), "--out", out, "--no-plots", "--quiet")
    assert proc.returncode == 1
    assert "diverged at t =" in proc.stderr and "Traceback" not in proc.stderr
    data = np.load(out / "results.npz")
    assert str(data["status"]) == "diverged" and np.all(np.isfinite(data["eta"]))


def _bad(mutate):
    cfg = config_dict("cube", duration=5.0)
    mutate(cfg)
    return cfg


BAD_CONFIGS = {
    "unknown key": (lambda c: c["controller"].update(Kp=[1] * 6), "controller.Kp"),
    "wrong type": (lambda c: c["simulation"].update(duration="long"), "simulation.duration"),
    "missing value": (lambda c: c.pop("initial_state"), "initial_state"),
    "negative gain": (lambda c: c["controller"].update(Kv=[500, -1, 500, 20, 20, 20]), "controller.Kv[1]"),
    "zero gain": (lambda c: c["regions"][1].update(kp=0), "regions[1].kp"),
    "singular scaling": (lambda c: c["reference"].update(scaling=["1 - 0.5*t", 1, 1, 1, 1, 1]), "reference.scaling"),
    "region with no interior": (lambda c: c["regions"].append({"type": "sphere", "radius": 0, "kp": 1}), "regions[2].radius"),
    "empty depth band": (lambda c: c["regions"].append({"type": "depth_band", "z_min": 2, "z_max": 1, "kp": 1}), "regions[2]"),
    "euler singularity": (lambda c: c["initial_state"].update(eta=[7, -3, 1, 0, "pi/2", 0]), "initial_state.eta"),
    "rejected expression": (lambda c: c["reference"]["eta_o"].__setitem__(0, "__import__('os')"), "reference.eta_o"),
}


@pytest.mark.parametrize("case", sorted(BAD_CONFIGS))
def test_bad_config_gives_exit_2_and_names_the_key(case, tmp_path, capsys):
    mutate, key = BAD_CONFIGS[case]
    path = _write(tmp_path, _bad(mutate))
    for command in ("validate", "run"):
        code = main([command, str(path), "--out", str(tmp_path / "o")] if command == "run" else [command, str(path)])
        err = capsys.readouterr().err
        assert code == 2, (case, command, err)
        assert key in err, (case, err)
        assert "Traceback" not in err
    assert not (tmp_path / "o" / "results.npz").exists()


def test_bad_config_through_a_real_process(tmp_path):
    path = _write(tmp_path, _bad(lambda c: c["regions"][0].update(half_widths=[0.3, -0.3, 0.3])))
    proc = _cli("run", path)
    assert proc.returncode == 2
    assert "regions[0].half_widths[1]" in proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout


def test_validate_reports_every_problem_at_once(tmp_path, capsys):
    def several(c):
        c["controller"]["Kv"] = [1, 2, 3]
        c["simulation"]["step"] = -1
        c["regions"][0]["colour"] = "red"
    assert main(["validate", str(_write(tmp_path, _bad(several)))]) == 2
    err = capsys.readouterr().err
    assert "controller.Kv" in err and "simulation.step" in err and "regions[0].colour" in err


def test_unknown_region_type_and_missing_file(tmp_path, capsys):
    path = _write(tmp_path, _bad(lambda c: c["regions"].append({"type": "torus", "kp": 1})))
    assert main(["validate", str(path)]) == 2
    assert "regions[2]" in capsys.readouterr().err
    assert main(["validate", str(tmp_path / "nope.yaml")]) == 2
    assert "no such config file" in capsys.readouterr().err


def test_shipped_configs_validate(capsys):
    for path in sorted(CONFIGS.glob("*.yaml")):
        assert main(["validate", str(path)]) == 0, capsys.readouterr().err


def test_help_is_there_for_a_newcomer():
    proc = _cli("--help")
    assert proc.returncode == 0
    for word in ("run", "validate", "codegen", "examples"):
        assert word in proc.stdout


@pytest.mark.parametrize("signal_name", ["SIGINT", "SIGTERM", "SIGHUP"])
def test_ctrl_c_during_a_stiff_run_keeps_the_finished_chunks(tmp_path, cache_dir, signal_name):
    """A real SIGINT (or SIGTERM, SIGHUP: issue 9) while CVODES integrates: exit 130, status
    interrupted, samples kept."""
    import signal
    import time

    cfg = config_dict("paper_pipe", chunk=1.0)
    path, out = _write(tmp_path, cfg), tmp_path / "intr"
    # compile first, so that the signal lands in the integration, not in a compile slowed by a busy machine
    from regiontrack.simulation import Simulator

    Simulator(rt.build(cfg), cache_dir=cache_dir, progress=False).compile()
    proc = subprocess.Popen([sys.executable, "-m", "regiontrack", "run", str(path), "--out", str(out),
                             "--no-plots", "--quiet"], stderr=subprocess.PIPE, text=True)
    # imports + build take ~2 s (more on a busy machine); the 65 s of stiff integration ~8 s more.
    # The resolved config is written (to a staging folder in out) just before the integration starts.
    deadline = time.monotonic() + 60
    while not any(out.rglob("config.resolved.yaml")) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.1)
    time.sleep(1.0)
    proc.send_signal(getattr(signal, signal_name))
    err = proc.communicate(timeout=120)[1]
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert signal_name in err or signal_name == "SIGINT"
    data = np.load(out / "results.npz")
    assert str(data["status"]) == "interrupted"
    assert 0 < data["t"][-1] < 65 and np.all(np.isfinite(data["eta"]))


def test_a_failed_rerun_never_mixes_two_runs_in_one_folder(tmp_path, cache_dir):
    out = tmp_path / "out"
    good = _write(tmp_path, config_dict("cube", duration=1.0), "good.yaml")
    assert main(["run", str(good), "--out", str(out), "--quiet"]) == 0
    assert (out / "results.npz").exists() and (out / "errors.png").exists()
    # a config that only fails when built (no common interior): the old run stays untouched
    bad_cfg = config_dict("cube", duration=1.0)
    bad_cfg["regions"] += [{"type": "half_space", "normal": {"x": 1}, "offset": -1, "kp": 1},
                           {"type": "half_space", "normal": {"x": -1}, "offset": -1, "kp": 1}]
    before = (out / "config.resolved.yaml").read_text()
    assert main(["run", str(_write(tmp_path, bad_cfg, "bad.yaml")), "--out", str(out), "--quiet"]) == 2
    assert (out / "config.resolved.yaml").read_text() == before
    # a run that diverges at once replaces every file of the old run (no stale figures left)
    div = config_dict("cube", duration=1.0)
    div["simulation"]["sanity"] = {"max_position_error": 1.0, "max_speed": 1e3, "max_parameter": 1e8}
    assert main(["run", str(_write(tmp_path, div, "div.yaml")), "--out", str(out), "--quiet"]) == 1
    assert str(np.load(out / "results.npz")["status"]) == "diverged"
    assert not (out / "errors.png").exists()
    assert json.loads((out / "metrics.json").read_text())["status"] == "diverged"


def test_unusable_output_paths_give_exit_2_without_traceback(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    cfg = _write(tmp_path, config_dict("cube", duration=1.0))
    assert main(["run", str(cfg), "--out", str(blocker), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "error:" in err and "Traceback" not in err


def test_yaml_with_a_key_given_twice_or_empty_is_rejected(tmp_path, capsys):
    text = (CONFIGS / "cube.yaml").read_text() + "\nsimulation:\n  duration: 1\n"
    path = tmp_path / "twice.yaml"
    path.write_text(text)
    assert main(["validate", str(path)]) == 2
    assert "given twice" in capsys.readouterr().err
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    assert main(["validate", str(empty)]) == 2
    assert "empty" in capsys.readouterr().err
    typo = _write(tmp_path, _bad(lambda c: c["regions"][0].update(type="boxx")))
    assert main(["validate", str(typo)]) == 2
    assert "'boxx'" in capsys.readouterr().err


def test_an_rk4_config_certain_to_diverge_runs_with_auto_and_says_so(tmp_path, cache_dir):
    """paper_cube at h = 1 ms: the t = 0 Jacobian has lambda = -1.6e5, |R(h lambda)| ~ 3e7 per step."""
    cfg = config_dict("paper_cube", integrator="rk4", step=1e-3, output_step=1e-3, duration=0.01)
    out = tmp_path / "auto"
    proc = _cli("run", _write(tmp_path, cfg), "--out", out, "--no-plots", "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert "certain to diverge" in proc.stderr and "integrator: auto" in proc.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "completed" and metrics["integrator"]["method"] == "auto"
    assert "eigenvalue" in metrics["integrator"]["chosen_because"]
    assert metrics["integrator"]["dop853"]["accepted_steps"] > 0
    assert yaml.safe_load((out / "config.resolved.yaml").read_text())["simulation"]["integrator"] == "auto"
