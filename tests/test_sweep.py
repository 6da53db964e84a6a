"""Sweeps: rows independent of executor and batch, equal to a plain Simulator run; resume; worker death;
bad sweep files; diverging runs as rows."""

from __future__ import annotations

import copy
import os
import re
import signal
import threading
import time

import numpy as np
import pandas as pd
import pytest
import yaml
from conftest import CONFIGS

import regiontrack as rt
from regiontrack.cli import main
from regiontrack.metrics import compute_metrics
from regiontrack.simulation import Simulator
from regiontrack.sweep import load_sweep_file, run_config
from regiontrack.sweep.engine import flatten_metrics

LOW = [4.0, -3.0, 2.0, -0.3, -0.3, -0.3]
HIGH = [6.0, -1.0, 4.0, 0.3, 0.3, 0.3]


def _sweep(tmp_path, name="s.yaml", **fields) -> str:
    data = {"name": "tiny", "base": str(CONFIGS / "cube.yaml"), "seed": 7, "runs": 5,
            "overrides": {"simulation.duration": 2.0},
            "random": {"initial_state.eta": {"uniform": {"low": LOW, "high": HIGH}}}}
    data.update(fields)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return str(path)


def _rows(out):
    return out.frame.drop(columns=["wall_s"])


def _oracle_row(sweep_file, run_id) -> dict:
    """The metrics of one run alone: its full config through today's Simulator."""
    cfg = rt.load_config(run_config(sweep_file, run_id))
    results = Simulator(rt.build(cfg), progress=False).run()
    return flatten_metrics(compute_metrics(cfg, results)) | {"status": results.status}


def _same(a, b) -> bool:
    return a == b or (isinstance(a, float) and np.isnan(a) and np.isnan(b))


def test_expansion_order_counts_and_seeds(tmp_path):
    path = _sweep(tmp_path, runs=2, grid={"controller.alpha": [1, 2]},
                  zip={"regions[0].kp": [20, 30, 40], "regions[1].kp": [200, 300, 400]})
    sweep = load_sweep_file(path)
    assert len(sweep) == 2 * 3 * 2
    runs = sweep.runs()
    assert [r.overrides["controller.alpha"] for r in runs] == [1] * 6 + [2] * 6       # grid outermost
    assert [r.overrides["regions[0].kp"] for r in runs[:6]] == [20, 20, 30, 30, 40, 40]
    assert all(r.overrides["regions[1].kp"] == 10 * r.overrides["regions[0].kp"] for r in runs)
    # run i draws from SeedSequence(seed).spawn(N)[i], whatever else is asked for
    child = np.random.SeedSequence(7).spawn(len(sweep))[9]
    expected = np.random.default_rng(child).uniform(LOW, HIGH)
    np.testing.assert_array_equal(runs[9].overrides["initial_state.eta"], expected)
    assert sweep.runs([9])[0].overrides == runs[9].overrides


def test_rows_identical_across_executors_map_modes_and_batches_and_equal_to_a_run_alone(tmp_path, cache_dir):
    # in this process with --map openmp (a padded last batch) against a pool of 2 with --map serial: the two
    # modes --map auto picks (Dask against one process: test_killing_a_localcluster_worker_loses_and_duplicates_no_row)
    path = _sweep(tmp_path)
    serial = rt.run_sweep(path, tmp_path / "serial", workers=1, batch=2, map_mode="openmp", summary=False,
                          cache_dir=cache_dir)
    pool = rt.run_sweep(path, tmp_path / "pool", workers=2, batch=2, map_mode="serial", summary=False,
                        cache_dir=cache_dir)
    assert (serial.stats["backend"], pool.stats["backend"]) == ("serial", "process pool")
    pd.testing.assert_frame_equal(_rows(serial), _rows(pool), check_exact=True)
    frame = serial.frame
    assert list(frame["run_id"]) == list(range(5)) and set(frame["status"]) == {"completed"}
    oracle = _oracle_row(path, 4)
    different = [k for k, v in oracle.items() if not _same(v, frame.iloc[4][k])]
    assert not different, different
    assert rt.load_sweep(tmp_path / "pool").equals(pool.frame)
    csv = pd.read_csv(tmp_path / "serial" / "runs.csv")
    np.testing.assert_allclose(csv["all_inside.first_entry_s"], frame["all_inside.first_entry_s"])


def test_interrupt_keeps_rows_and_resume_runs_only_what_is_missing(tmp_path, cache_dir, monkeypatch):
    from regiontrack.sweep import engine

    path = _sweep(tmp_path, runs=7, overrides={"simulation.duration": 1.0})
    full = rt.run_sweep(path, tmp_path / "full", workers=1, batch=2, summary=False, cache_dir=cache_dir)
    calls = []
    real = engine.run_batch

    def interrupted_after_two(task, data=None):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append([r[0] for r in task["runs"]])
        return real(task, data)

    monkeypatch.setattr(engine, "run_batch", interrupted_after_two)
    out = tmp_path / "out"
    first = rt.run_sweep(path, out, workers=1, batch=2, summary=False, cache_dir=cache_dir)
    assert first.status == "interrupted"
    assert list(rt.load_sweep(out)["run_id"]) == [0, 1, 2, 3]
    with pytest.raises(rt.ConfigError, match="--resume"):     # never overwrites rows silently
        rt.run_sweep(path, out, workers=1, batch=2, summary=False, cache_dir=cache_dir)

    calls.clear()
    monkeypatch.setattr(engine, "run_batch", lambda task, data=None: calls.append(
        [r[0] for r in task["runs"]]) or real(task, data))
    second = rt.run_sweep(path, out, workers=1, batch=2, resume=True, cache_dir=cache_dir)
    assert sorted(i for c in calls for i in c) == [4, 5, 6]
    assert second.status == "completed" and second.stats["runs_todo"] == 3
    pd.testing.assert_frame_equal(_rows(second), _rows(full), check_exact=True)
    summary = (out / "summary.md").read_text()
    assert summary.count("regiontrack run ") == 5 and "7 of 7" in summary
    reproduce = sorted((out / "reproduce").glob("run-*.yaml"))
    assert len(reproduce) == 5
    changed = tmp_path / "changed.yaml"
    changed.write_text(open(path).read().replace("seed: 7", "seed: 8"))
    with pytest.raises(rt.ConfigError, match="different sweep"):
        rt.run_sweep(str(changed), out, workers=1, resume=True, summary=False, cache_dir=cache_dir)


def test_killing_a_localcluster_worker_loses_and_duplicates_no_row(tmp_path, cache_dir):
    import logging

    from distributed import Client, LocalCluster

    from regiontrack.sweep.store import read_rows

    path = _sweep(tmp_path, runs=10, overrides={"simulation.duration": 8.0})
    out = tmp_path / "killed"
    killed = {}
    import dask

    fork = dask.config.set({"distributed.worker.multiprocessing-method": "fork"})
    with fork, LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                            silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
        pids = client.run(os.getpid)

        def kill_when_rows_appear():
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline:
                parts = list((out / "runs").glob("part-*.parquet")) if (out / "runs").is_dir() else []
                if parts:
                    killed["rows_before"] = read_rows(out).num_rows
                    os.kill(next(iter(pids.values())), signal.SIGKILL)
                    return
                time.sleep(0.01)

        killer = threading.Thread(target=kill_when_rows_appear)
        killer.start()
        result = rt.run_sweep(path, out, dask=client, batch=1, summary=False, flush_rows=1, cache_dir=cache_dir)
        killer.join()
    assert 0 < killed["rows_before"] < 10, killed          # the kill happened mid-sweep
    raw = read_rows(out).to_pandas()                         # every part, not de-duplicated
    assert sorted(raw["run_id"]) == list(range(10))
    assert result.status == "completed"
    # the Dask rows (batches of 1, no batched call) equal those of one process with --map serial, batches of 2
    reference = rt.run_sweep(path, tmp_path / "serial", workers=1, batch=2, map_mode="serial", summary=False,
                             cache_dir=cache_dir)
    pd.testing.assert_frame_equal(_rows(result), _rows(reference), check_exact=True)


def test_diverging_runs_are_rows_and_do_not_disturb_their_batch(tmp_path, cache_dir):
    path = _sweep(tmp_path, runs=1, random={}, grid={"initial_state.eta[0]": [5.2, 9.0, 5000.0]},
                  overrides={"simulation.duration": 3.0, "simulation.sanity.max_speed": 0.3,
                             "initial_state.eta": [5.0, -1.0, 3.0, 0.0, 0.0, 0.0]})
    out = rt.run_sweep(path, tmp_path / "d", workers=1, batch=3, summary=False, cache_dir=cache_dir,
                       save_trajectories=True, decimate=7)
    frame = out.frame
    assert list(frame["status"]) == ["completed", "diverged", "diverged"]
    assert "exceeds simulation.sanity.max_speed" in frame["message"][1]
    assert "the initial state is unusable" in frame["message"][2]
    alone = {}
    for run_id in (0, 1):     # the same numbers as each run alone (the Simulator stops at the same sample)
        cfg = rt.load_config(run_config(path, run_id))
        alone[run_id] = Simulator(rt.build(cfg), progress=False).run()
        oracle = flatten_metrics(compute_metrics(cfg, alone[run_id])) | {"status": alone[run_id].status}
        different = [k for k, v in oracle.items() if not _same(v, frame.iloc[run_id][k])]
        assert not different, different
    assert 0 < frame["simulated_s"][1] < 3.0
    # --save-trajectories: every 7th sample and the last, the same as the run alone
    saved = np.load(tmp_path / "d" / "trajectories" / "run-000001.npz")
    keep = np.unique(np.r_[np.arange(0, len(alone[1].t), 7), len(alone[1].t) - 1])
    np.testing.assert_array_equal(saved["t"], alone[1].t[keep])
    np.testing.assert_array_equal(saved["eta"], alone[1].eta[keep])
    np.testing.assert_array_equal(saved["tau"], alone[1].outputs["tau"][keep])
    assert str(saved["status"]) == "diverged"


@pytest.mark.parametrize("fields, key, reason", [
    ({"grid": {"controller.Kvv": [1, 2]}}, "grid.controller.Kvv", "unknown key 'Kvv'"),
    ({"grid": {"controller.Kv[0]": [100, -5]}}, "controller.Kv[0]", "greater than 0"),
    ({"random": {"regions[5].kp": {"normal": {"mean": 1, "std": 1}}}}, "random.regions[5].kp", "out of range"),
    ({"random": {"initial_state.eta": {"uniform": {"low": [0] * 6, "high": [1] * 5}}}},
     "random.initial_state.eta.uniform", "same number of entries"),
    ({"random": {"controller.alpha": {"log_uniform": {"low": 0, "high": 1}}}},
     "random.controller.alpha", "must be > 0"),
    ({"zip": {"controller.alpha": [1, 2], "regions[0].kp": [1]}}, "zip", "one length"),
    ({"runz": 3}, "runz", "unknown key"),
    ({"overrides": {"plant.current.velocity": [0, 0.1, 0]}}, "overrides.plant.current.velocity", "not set"),
])
def test_bad_sweep_files_exit_2_naming_the_key_path(tmp_path, capsys, fields, key, reason):
    path = _sweep(tmp_path, **fields)
    for command in (["validate", path], ["sweep", path, "--out", str(tmp_path / "o")]):
        assert main(command) == 2
        err = capsys.readouterr().err
        assert f"{key}" in err and reason in err, err
    assert not (tmp_path / "o" / "runs").exists()


def test_validate_recognises_a_sweep_file(tmp_path, capsys):
    assert main(["validate", _sweep(tmp_path)]) == 0
    assert "sweep tiny, 5 runs" in capsys.readouterr().out


def test_runs_differing_in_runtime_parameters_share_one_library_and_equal_baked_runs(tmp_path, cache_dir):
    # a gain and alpha are runtime parameters p: one structure, one library, a p per run; an alpha the
    # schema refuses (<= 0) is an 'invalid' row of its own, not a failed batch
    path = _sweep(tmp_path, runs=3, seed=3, grid={"controller.Kv[0]": [200.0, 300.0]},
                  random={"controller.alpha": {"normal": {"mean": 1.0, "std": 1.5}}},
                  overrides={"simulation.duration": 1.5})
    out = rt.run_sweep(path, tmp_path / "b", workers=1, batch=6, summary=False, cache_dir=cache_dir)
    frame = out.frame
    assert out.stats["groups"] == 1 and frame["structure"].nunique() == 1
    alphas = frame["controller.alpha"]
    assert list(frame["status"]) == ["completed" if a > 0 else "invalid" for a in alphas]
    assert (alphas <= 0).any() and (alphas > 0).sum() >= 2
    assert frame["config_hash"][alphas > 0].nunique() == (alphas > 0).sum()   # a run's own values
    run_id = int(np.flatnonzero((alphas > 0) & (frame["controller.Kv[0]"] == 300.0))[0])
    oracle = _oracle_row(path, run_id)      # the numbers baked into the C instead (an independent build)
    row = frame.iloc[run_id]
    for k, v in oracle.items():
        if isinstance(v, float) and np.isfinite(v):
            assert row[k] == pytest.approx(v, rel=1e-9, abs=1e-12), k
        else:
            assert _same(v, row[k]), k


@pytest.mark.parametrize("fields, key", [
    ({"base": str(CONFIGS / "fleet_sphere.yaml"), "overrides": {}, "random": {}}, "fleet"),
    ({"overrides": {"fleet": {"vehicles": [{}, {}]}}}, "overrides.fleet"),
])
def test_fleet_configs_are_refused_naming_the_key(tmp_path, capsys, fields, key):
    path = _sweep(tmp_path, **fields)
    for command in (["validate", path], ["sweep", path, "--out", str(tmp_path / "o")]):
        assert main(command) == 2
        err = capsys.readouterr().err
        assert f"{key}: the sweep engine runs single-vehicle configs" in err, err
    assert not (tmp_path / "o").exists()


def test_true_parameters_in_a_current_are_runtime_parameters_equal_to_baked_builds(tmp_path):
    # configs/sweeps/pipe_currents.yaml: theta_true per run with plant.current, thrusters and absolute
    # projection bounds; one library per (current speed, Gauss-Markov seed), not one per run
    data = yaml.safe_load((CONFIGS / "sweeps" / "pipe_currents.yaml").read_text())
    data["base"] = str(CONFIGS / "pipe_ocean.yaml")
    sweep = load_sweep_file(data)
    from regiontrack.sweep.engine import group_runs

    groups = group_runs(sweep, sweep.runs())
    assert len(sweep) == 40 and len(groups) == 4 and all(len(g.runs) == 10 for g in groups)
    assert all(g.parametric == list(data["random"]) for g in groups)
    # the group's closed loop at a run's p against the same run with its numbers baked in (CasADi VM)
    group, run = groups[1], groups[1].runs[3]
    system = rt.build(group.config)
    p = system.parameter_vector({k: run.overrides[k] for k in group.parametric})
    baked = rt.build(sweep.config_dict(run))
    rng = np.random.default_rng(0)
    np.testing.assert_array_equal(system.x0_for(p), baked.x0)
    for _ in range(3):
        x = baked.x0 + rng.normal(0, 0.2, baked.nx)
        t = rng.uniform(0, 60)
        np.testing.assert_allclose(np.array(system.closed_loop(t, x, p)).ravel(),
                                   np.array(baked.closed_loop(t, x)).ravel(), rtol=1e-12, atol=1e-12)


def test_a_study_clears_only_its_own_sweep_folder(tmp_path):
    from regiontrack.sweep.store import clear_sweep_folder

    mine, other, plain = tmp_path / "mine", tmp_path / "other", tmp_path / "plain"
    for folder, name in ((mine, "energy_cube"), (other, "someone_else")):
        (folder / "runs").mkdir(parents=True)
        (folder / "sweep.json").write_text(f'{{"name": "{name}"}}')
    plain.mkdir()
    (plain / "notes.txt").write_text("keep")
    assert clear_sweep_folder(mine, "energy_cube") and not mine.exists()
    assert clear_sweep_folder(mine, "energy_cube") is False                 # nothing there: nothing to do
    for folder in (other, plain):
        with pytest.raises(rt.ConfigError, match="is not the folder of sweep 'energy_cube'"):
            clear_sweep_folder(folder, "energy_cube")
    assert (other / "sweep.json").is_file() and (plain / "notes.txt").read_text() == "keep"


def test_the_batched_checks_flag_exactly_the_chunks_the_simulator_rejects():
    # regiontrack.sweep.batch.flagged_runs runs the Simulator's checks over a batch's chunks at once; only
    # flagged runs go through Simulator.check_chunk, so it must flag every chunk that rejects, and no other
    from regiontrack.sweep.batch import flagged_runs

    system = rt.build(rt.load_config(CONFIGS / "cube.yaml"))
    sim = Simulator(system, progress=False)
    sanity, k, nx = sim.sim.sanity, sim.samples_per_chunk, system.nx
    rng = np.random.default_rng(5)
    times = 3.0 + 0.01 * np.arange(1, k + 1)
    eta_o = sim.reference_at(times)
    faults = ["none", "nan", "speed", "theta_hat", "far", "pitch", "crossing", "first_crossing", "watch"] * 5
    chunks = np.empty((len(faults), k, nx + 1))
    previous = np.empty((len(faults), nx + 1))
    watches = np.zeros((len(faults), k, nx + 2))
    for j, fault in enumerate(faults):
        x = system.x0 + rng.normal(0, 0.05, nx)
        x[:3] = eta_o[0, :3] + rng.normal(0, 0.5, 3)
        chunks[j] = np.c_[np.tile(x, (k, 1)) + rng.normal(0, 1e-3, (k, nx)), times]
        previous[j] = np.r_[x, 3.0]
        row = int(rng.integers(k))
        if fault == "nan":
            chunks[j, row, int(rng.integers(nx))] = np.nan
        elif fault == "speed":
            chunks[j, row, 6 + int(rng.integers(6))] = 1.01 * sanity.max_speed
        elif fault == "theta_hat":
            chunks[j, row, 12 + int(rng.integers(nx - 12))] = -1.01 * sanity.max_parameter
        elif fault == "far":
            chunks[j, row:, 0] = eta_o[row:, 0] + 1.01 * sanity.max_position_error
        elif fault == "pitch":
            chunks[j, row, 4] = np.pi / 2 - 1e-4
        elif fault == "crossing":
            chunks[j, row:, 4] = np.pi / 2 + 0.1
        elif fault == "first_crossing":   # between the sample before the chunk and its first sample
            chunks[j, :, 4] = np.pi / 2 + 0.1
            previous[j, 4] = np.pi / 2 - 0.1
        elif fault == "watch":
            watches[j, row, :2] = [times[row], 3]
    flagged = flagged_runs(sim, chunks, previous, watches, eta_o)
    rejected = [j for j in range(len(faults))
                if sim.check_chunk(chunks[j], previous_pitch=previous[j, 4], step_watch=watches[j]) is not None]
    assert rejected == [j for j, f in enumerate(faults) if f != "none"]
    assert flagged.tolist() == rejected


def test_sweep_overrides_and_run_set_walk_key_paths_alike():
    # one walker (parametric.walk_key_path) serves sweep key paths and `regiontrack run --set`: every leaf
    # of a resolved config set both ways gives the same config; a missing key fails both ways, naming it
    from regiontrack.config.overrides import apply_overrides
    from regiontrack.sweep.spec import get_key_path, set_key_path

    base = rt.load_config(CONFIGS / "pipe_ocean.yaml").model_dump(mode="json")

    def leaves(node, path=""):
        if isinstance(node, dict):
            return [p for k, v in node.items() for p in leaves(v, f"{path}.{k}" if path else k)]
        if isinstance(node, list) and node:
            return [p for i, v in enumerate(node) for p in leaves(v, f"{path}[{i}]")]
        return [path] if isinstance(node, (int, float)) and not isinstance(node, bool) else []

    paths = leaves(base)
    assert len(paths) > 100
    for path in paths[::7]:
        value = get_key_path(base, path) + 1
        mine = copy.deepcopy(base)
        set_key_path(mine, path, value)
        assert apply_overrides(base, [f"{path}={value!r}"]) == mine, path
    for path in ("controller.Kvv", "regions[7].radius"):
        with pytest.raises(KeyError, match=re.escape(path.split(".")[-1].split("[")[0])):
            set_key_path(copy.deepcopy(base), path, 1)
        with pytest.raises(rt.ConfigError, match="--set"):
            apply_overrides(base, [f"{path}=1"])
