"""Issue 9: every bad input gets a one-line error, nothing the user owns is lost or overwritten.

Each test names the defect of the issue it pins down; the fuzzer's fixed-seed subset
(scripts/fuzz_configs.py) checks the whole family.
"""

from __future__ import annotations

import copy
import importlib.util
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from regiontrack.cli import main

from conftest import CONFIGS, ROOT

CUBE = yaml.safe_load((CONFIGS / "cube.yaml").read_text())


def _write(tmp_path: Path, cfg, name="c.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(cfg, allow_unicode=True, sort_keys=False))
    return path


def _cube(**changes) -> dict:
    cfg = copy.deepcopy(CUBE)
    for dotted, value in changes.items():
        node = cfg
        keys = dotted.split("__")
        for key in keys[:-1]:
            node = node[int(key)] if isinstance(node, list) else node.setdefault(key, {})
        if isinstance(node, list):
            node[int(keys[-1])] = value
        else:
            node[keys[-1]] = value
    return cfg


def _validate(tmp_path, capsys, cfg=None, raw: bytes | None = None) -> tuple[int, str]:
    path = tmp_path / "c.yaml"
    if raw is not None:
        path.write_bytes(raw)
    else:
        _write(tmp_path, cfg)
    code = main(["validate", str(path)])
    return code, capsys.readouterr().err


# ----------------------------------------------------------------------------- defect 2: codegen --out
def test_codegen_refuses_a_folder_of_the_users_and_touches_nothing_it_did_not_write(tmp_path, capsys):
    """Into a non-empty folder that is no export, codegen rewrote README/Makefile and deleted build/."""
    config = _write(tmp_path, CUBE, "cube.yaml")
    project = tmp_path / "project"
    (project / "build").mkdir(parents=True)
    owned = {"README.md": "my readme\n", "Makefile": "all:\n\ttrue\n", "build/keep.o": "object"}
    for name, text in owned.items():
        (project / name).write_text(text)
    assert main(["codegen", str(config), "--out", str(project), "--no-measure"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and "--force" in err and "export.json" in err
    assert {n: (project / n).read_text() for n in owned} == owned
    assert sorted(p.name for p in project.iterdir()) == ["Makefile", "README.md", "build"]

    # --force writes the export's files; the user's other files and build/ stay
    (project / "notes.txt").write_text("mine")
    assert main(["codegen", str(config), "--out", str(project), "--no-measure", "--force"]) == 0
    assert (project / "export.json").exists() and (project / "src").is_dir()
    assert (project / "notes.txt").read_text() == "mine" and (project / "build/keep.o").read_text() == "object"

    # a previous export is recognised by its export.json and replaced without --force; only its own
    # build folders go, and a file the user added to it stays
    export = tmp_path / "export"
    assert main(["codegen", str(config), "--out", str(export), "--no-measure"]) == 0
    assert json.loads((export / "export.json").read_text())["generator"] == "regiontrack codegen"
    (export / "build/host").mkdir(parents=True)
    (export / "build/host/old").write_text("x")
    (export / "src/my_driver.c").write_text("int x;\n")
    assert main(["codegen", str(config), "--out", str(export), "--no-measure"]) == 0
    assert not (export / "build/host").exists()
    assert (export / "src/my_driver.c").read_text() == "int x;\n"
    # --out naming a file is refused too
    assert main(["codegen", str(config), "--out", str(config), "--no-measure"]) == 2
    capsys.readouterr()


# ----------------------------------------------------------------------------- defect 3: the name
@pytest.mark.parametrize("name", ["../../x", "/abs/dir", "a*/b", "*/ int pwn; /*", "a b", "\u540d\u524d", "",
                                  ".", "-rf", "x" * 65, "a\nb"])
def test_an_unsafe_name_is_a_config_error(tmp_path, capsys, name):
    code, err = _validate(tmp_path, capsys, _cube(name=name))
    assert code == 2 and "name:" in err and "not a safe name" in err and "Traceback" not in err


def test_a_hyphenated_name_runs(tmp_path, capsys):
    """'my-run' passed validate and then crashed run (not a C identifier)."""
    path = _write(tmp_path, _cube(name="my-run", simulation__duration=0.05))
    code = main(["run", str(path), "--out", str(tmp_path / "out"), "--no-plots", "--quiet"])
    assert code == 0, capsys.readouterr().err
    assert np.load(tmp_path / "out/results.npz")["t"].size == 6


def test_strings_entering_generated_c_are_escaped_and_compile(tmp_path):
    """A `*/` in a string must not close the comment it is written into; compiled, not pattern-matched."""
    from regiontrack.export import c_comment, c_string

    hostile = 'x */ int injected = 1; /* "q" \\ \u00e9\n??='
    source = (f"/* {c_comment(hostile)} */\n"
              f"static const char *s = {c_string(hostile)};\n"
              "int main(void) { return s[0] == 'x' ? 0 : 1; }\n")
    (tmp_path / "t.c").write_text(source)
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        pytest.skip("no C compiler")
    subprocess.run([cc, "-std=c99", "-Wall", "-Werror", "-o", str(tmp_path / "t"), str(tmp_path / "t.c")],
                   check=True, capture_output=True)
    assert "injected" not in subprocess.run(["nm", str(tmp_path / "t")], capture_output=True, text=True).stdout
    assert subprocess.run([str(tmp_path / "t")]).returncode == 0
    # the literal holds the same bytes again
    probe = tmp_path / "p.c"
    probe.write_text("#include <stdio.h>\nint main(void) { fputs(" + c_string(hostile) + ", stdout); return 0; }\n")
    subprocess.run([cc, "-std=c99", "-o", str(tmp_path / "p"), str(probe)], check=True, capture_output=True)
    assert subprocess.run([str(tmp_path / "p")], capture_output=True).stdout == hostile.encode()


# ----------------------------------------------------------------------------- tracebacks -> exit 2
DEEP_YAML = ("a: " + "[" * 300 + "]" * 300 + "\n").encode()
def _anchor_bomb(levels: int = 5) -> bytes:
    """A few hundred bytes whose aliases expand to 2 * 10**levels regions."""
    lines = ["a0: &a0 [{type: sphere, radius: 1, kp: 1}, {type: sphere, radius: 1, kp: 1}]"]
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, levels + 1)]
    return ("\n".join(lines) + f"\nregions: *a{levels}\n").encode()


BOMB = _anchor_bomb()


@pytest.mark.parametrize("label, cfg, raw, where, fragment", [
    ("not UTF-8", None, b"name: caf\xe9\n", "", "not UTF-8"),
    ("YAML nested 300 deep", None, DEEP_YAML, "", "nested"),
    ("anchors that expand past the bound", None, BOMB, "", "expands to more than"),
    ("expression nested 200 deep", _cube(reference__eta_o__0="(" * 200 + "t" + ")" * 200),
     None, "reference.eta_o[0]", "nested too deeply"),
    ("a region size whose square overflows", _cube(regions__0__half_widths=[1.35e154] * 6), None,
     "regions[0].half_widths[0]", "less than or equal to 1e+30"),
    ("duration 1e308", _cube(simulation__duration=1e308), None, "simulation.duration", "less than or equal"),
    ("step 1e-320", _cube(simulation__step=1e-320), None, "simulation.step", "RK4 steps per output_step"),
    ("step 1e-300", _cube(simulation__step=1e-300), None, "simulation.step", "RK4 steps per output_step"),
    ("output_step 1e308", _cube(simulation__output_step=1e308), None, "simulation.output_step", ""),
    ("chunk 1e300", _cube(simulation__chunk=1e300), None, "simulation.chunk", ""),
    ("chunk 1e5: 10 GB", _cube(simulation__chunk=1e5), None, "simulation.chunk", "samples per call into C"),
    ("a long run of tiny samples", _cube(simulation__duration=1e5), None, "simulation.duration", "saved samples"),
    ("reference.scaling []", _cube(reference__scaling=[]), None, "reference.scaling", "empty"),
    ("pipe.center []", _cube(pipe={"large_diameter": 3.8, "small_diameter": 2, "joint_x": 2.5, "center": []}),
     None, "pipe.center", "needs 2 entries"),
    ("rtol 1e308", _cube(simulation__rtol=1e308), None, "simulation.rtol", "less than 1"),
    ("a string as a number", _cube(simulation__duration="65"), None, "simulation.duration", "valid number"),
    ("a boolean as a number", _cube(controller__alpha=True), None, "controller.alpha", "valid number"),
    ("Unicode digits", _cube(controller__Kv__0="\u0661\u0662"), None, "controller.Kv[0]", "valid number"),
    ("Unicode digits in an expression", _cube(reference__eta_o__0="\u0661\u0662"), None, "reference.eta_o[0]",
     "unexpected character"),
    ("a misspelled parameter", _cube(vehicle={"parameters": {"m_t": 100.0}}), None, "vehicle.parameters",
     "did you mean 'm_T'"),
    ("negative mass", _cube(vehicle={"parameters": {"m_T": -5.0}}), None, "vehicle.structure", "positive definite"),
    ("a point controller whose derived gain is infinite",
     _cube(controller={"type": "point", "Kv": [20] * 6, "point": {"size": 1e-30, "transition": 1e-30}}),
     None, "controller.point", "derived point tracker"),
])
def test_each_traceback_class_is_a_one_line_exit_2(tmp_path, capsys, label, cfg, raw, where, fragment):
    code, err = _validate(tmp_path, capsys, cfg, raw)
    assert code == 2, (label, err)
    assert "Traceback" not in err and err.startswith("error: invalid config")
    lines = err.strip().splitlines()[1:]
    assert len(lines) >= 1 and all(line.startswith("  ") for line in lines), err
    matching = [line for line in lines if line.strip().startswith(f"{where}:" if where else "")]
    assert matching and any(fragment in line for line in matching), (label, err)


def test_yaml_12_floats_are_numbers(tmp_path, capsys):
    """PyYAML reads `1e-4` as a string; with strict numbers that must still be a number."""
    path = tmp_path / "c.yaml"
    text = (CONFIGS / "cube.yaml").read_text().replace("step: 0.001", "step: 5e-4")
    assert "step: 5e-4" in text
    path.write_text(text)
    from regiontrack.config import load_config

    assert load_config(path).simulation.step == 5e-4


# ----------------------------------------------------------------------------- the fuzzer's fast subset
def _fuzzer():
    spec = importlib.util.spec_from_file_location("fuzz_configs", ROOT / "scripts/fuzz_configs.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["fuzz_configs"] = module   # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def test_fuzzer_fixed_seed_subset_has_no_traceback_and_only_documented_exits():
    fuzz = _fuzzer()
    outcomes = fuzz.campaign(200, seed=0, allow_run=False, progress=False, timeout=60)
    summary = fuzz.summarize(outcomes)
    assert summary["cases"] == 200
    assert summary["problems"] == [], summary["problems"][:5]
    exits = {o.exit for o in outcomes}
    assert exits <= set(fuzz.DOCUMENTED_EXITS) and 2 in exits and 0 in exits


def test_the_fuzzers_judge_flags_what_it_must():
    """The judge itself: a traceback, an undocumented status, exit 1 without results are problems."""
    fuzz = _fuzzer()
    assert fuzz._judge("validate", None, "", "Traceback ...\nValueError: x", None).startswith("traceback")
    assert fuzz._judge("validate", 4, "", "", None).startswith("undocumented")
    assert fuzz._judge("validate", 2, "oops", "", None).startswith("exit 2 without")
    assert fuzz._judge("run", 1, "diverged", "", Path("/nonexistent")).startswith("exit 1 without a loadable")
    assert fuzz._judge("validate", 2, "error: invalid config", "", None) == ""


# ----------------------------------------------------------------------------- defect 1: a relative --out
def test_codegen_with_a_relative_out_from_the_working_directory(tmp_path, monkeypatch, capsys, cache_dir):
    """The README's `--out build/ctrl` failed at 'build/ctrl/build/host/eval' (every relative --out did);
    the README itself is run verbatim by tests/test_readme.py."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "configs").mkdir()
    shutil.copy(CONFIGS / "cube.yaml", tmp_path / "configs/cube.yaml")
    code = main(["codegen", "configs/cube.yaml", "--out", "build/ctrl", "--no-emulate"])
    assert code == 0, capsys.readouterr().err
    assert (tmp_path / "build/ctrl/export.json").exists() and (tmp_path / "build/ctrl/build/host/eval").exists()


# ----------------------------------------------------------------------------- defects 4 and 5: validate
@pytest.mark.parametrize("changes, where, fragment", [
    ({"reference__eta_o__4": "2*t"}, "reference.eta_o[4]", "reaches +-90 deg"),
    ({"reference__eta_o__0": "1/(t-1.2345)"}, "reference.eta_o[0]", "t = 1.2345 s"),
    ({"reference__eta_o__1": "tan(t)"}, "reference.eta_o[1]", "t = 1.5708 s"),
    ({"reference__scaling__0": "abs(t-2.5)"}, "reference.scaling[0]", "t = 2.5 s"),
    ({"reference__scaling__0": "1/(1 - 0.1*t)"}, "reference.scaling[0]", "t = 10 s"),
    ({"plant": {"current": {"velocity": [0.1, 0, 0], "depth_factor": "1/(z-3)"}}}, "plant.current.depth_factor",
     "z = 3 m"),
])
def test_validate_sees_poles_kinks_and_the_pitch_singularity_between_samples(tmp_path, capsys, changes, where,
                                                                             fragment):
    """All of these passed validate (the pole fell between the 2001 samples) and then diverged."""
    code, err = _validate(tmp_path, capsys, _cube(**changes))
    assert code == 2 and f"  {where}: " in err and fragment in err, err


def test_the_singularity_search_against_known_locations():
    from regiontrack.reference_checks import first_singularity

    rng = np.random.default_rng(3)
    for c in map(float, rng.uniform(0.5, 60, 8)):   # random pole and kink positions, none on the grid
        for text in (f"1/(t - {c!r})", f"abs(t - {c!r})", f"sqrt(abs(t - {c!r}))", f"tan(pi/2 + (t - {c!r})/100)"):
            found = first_singularity(text, 0.0, 65.0)
            assert found is not None and abs(found[1] - c) < 1e-6, (text, found)
    for smooth in ("5 + sin(0.1*t)", "3 + 0.05*t", "exp(0.05*t)", "sin(40*t)", "1/(1 + t^2)", "abs(t)", "t^3 - t"):
        assert first_singularity(smooth, 0.0, 65.0) is None, smooth


# ----------------------------------------------------------------------------- defect 6: the diagnosis
def test_divergence_advice_names_the_step_when_the_step_is_the_cause(cache_dir):
    """Kv = 5e4 N s/m on ~190 kg: |lambda| ~ 260 1/s, so RK4 at 20 ms is unstable (h |lambda| > 2.785)."""
    import regiontrack as rt
    from regiontrack.simulation import Simulator

    from conftest import config_dict

    cfg = config_dict("cube", step=0.02, output_step=0.02, duration=2.0)
    cfg["controller"]["Kv"] = [5e4] * 3 + [20] * 3
    results = Simulator(rt.build(cfg), cache_dir=cache_dir, progress=False).run()
    assert results.status == "diverged"
    assert "too large for the fastest mode" in results.message and "too high" not in results.message
    needed = float(results.message.split("RK4 needs step < ")[1].split(" s")[0])
    # an independent estimate: the translational mode of a mass-damper, Kv / M11
    M11 = 190.0   # ~ odin m_T plus added mass, kg (the diagnosis reads it from the model)
    assert 0.3 * 2.785 * M11 / 5e4 < needed < 3 * 2.785 * M11 / 5e4


def test_divergence_advice_names_the_gains_with_physical_numbers(cache_dir):
    """The paper's gains from the paper's start: ~2.7e4 m/s and ~1.4e7 N at t = 0; a smaller step is not
    the answer (the old advice)."""
    import regiontrack as rt
    from regiontrack.simulation import Simulator

    from conftest import config_dict

    cfg = config_dict("paper_cube", integrator="rk4", step=1e-3, output_step=1e-3, duration=0.05)
    system = rt.build(cfg)
    results = Simulator(system, cache_dir=cache_dir, progress=False).run()
    assert results.status == "diverged" and "gains are too high" in results.message
    speed = float(results.message.split("reference speed is ")[1].split(" m/s")[0])
    force = float(results.message.split("and the force ")[1].split(" N")[0])
    out = system.controller(t=0.0, eta=system.x0[:6], v=system.x0[6:12], theta_hat=system.x0[12:])
    assert speed == pytest.approx(np.linalg.norm(np.array(out["vr"]).ravel()[:3]), rel=1e-2)
    assert force == pytest.approx(np.linalg.norm(np.array(out["tau"]).ravel()[:3]), rel=1e-2)
    assert speed > 1e4 and force > 1e6


def test_validate_warns_when_the_initial_reference_is_implausible(tmp_path, capsys):
    code = main(["validate", str(CONFIGS / "paper_cube.yaml")])
    err = capsys.readouterr().err
    assert code == 0 and err.startswith("warning:") and "m/s" in err and " N " in err
    assert main(["validate", str(CONFIGS / "cube.yaml")]) == 0
    assert "warning" not in capsys.readouterr().err


# ----------------------------------------------------------------------------- nothing lost
def test_a_failed_rerun_keeps_the_previous_results(tmp_path, capsys, monkeypatch, cache_dir):
    """The previous run's files were deleted before compiling; a compile that fails must leave them."""
    path = _write(tmp_path, _cube(simulation__duration=0.05))
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet", "--no-plots"]) == 0
    before = {name: (out / name).read_bytes() for name in ("results.npz", "metrics.json", "config.resolved.yaml")}
    monkeypatch.setenv("CC", "no-such-compiler-here")
    other = _write(tmp_path, _cube(name="rerun", simulation__duration=0.05, controller__alpha=1.5), "b.yaml")
    code = main(["run", str(other), "--out", str(out), "--quiet", "--no-plots", "--cache-dir", str(tmp_path / "c")])
    err = capsys.readouterr().err
    assert code == 3 and err.startswith("error:") and "CC" in err and len(err.strip().splitlines()) == 1
    assert {name: (out / name).read_bytes() for name in before} == before
    assert sorted(p.name for p in out.iterdir()) == sorted(before)   # no staging folder left


def test_leftovers_of_killed_runs_are_cleaned_and_a_live_runs_kept(tmp_path, capsys):
    import os

    out = tmp_path / "out"
    out.mkdir()
    dead = 2 ** 22 + 12345   # beyond pid_max on Linux: no such process
    (out / f".results.npz.{dead}.tmp").write_bytes(b"partial")
    (out / f".regiontrack-run-{dead}").mkdir()
    (out / f".metrics.json.{os.getppid()}.tmp").write_text("{}")   # a live process's
    (out / "mine.txt").write_text("x")
    path = _write(tmp_path, _cube(simulation__duration=0.05))
    assert main(["run", str(path), "--out", str(out), "--quiet", "--no-plots"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(["config.resolved.yaml", "metrics.json", "mine.txt", "results.npz",
                            f".metrics.json.{os.getppid()}.tmp"])


def test_metrics_are_strict_json():
    from regiontrack.experiment import strict_json

    text = strict_json({"a": float("nan"), "b": [1.0, float("inf")], "c": {"d": -float("inf"), "e": 2}})

    def refuse(name):
        raise ValueError(name)

    data = json.loads(text, parse_constant=refuse)   # a strict parser: NaN/Infinity are errors
    assert data["a"] is None and data["b"] == [1.0, None] and data["c"] == {"d": None, "e": 2}
    assert data["non_finite"]["values"] == {"a": "nan", "b[1]": "inf", "c.d": "-inf"}


# ----------------------------------------------------------------------------- the cache
def test_cache_info_and_prune_remove_orphans_and_old_entries(tmp_path, capsys):
    import os
    import time

    from regiontrack.compiled import cache_info, compile_functions

    from test_compiled import make_rk4_step

    cache = tmp_path / "cache"
    library = compile_functions([make_rk4_step()], "rt_prune", cache_dir=cache)
    entry = library.path.parent
    orphan = entry / "rt_prune-deadbeef.so"
    orphan.write_bytes(b"old rebuild")
    stale = entry / ".rt_prune-x.so.tmp"
    stale.write_bytes(b"killed compile")
    old = time.time() - 7200
    for p in (orphan, stale):
        os.utime(p, (old, old))
    info = cache_info(cache)
    assert info["entries"] == 1 and info["orphans"] == 2 and info["bytes"] > 0
    assert main(["cache", "info", "--cache-dir", str(cache)]) == 0
    assert "1 entries" in capsys.readouterr().out
    assert main(["cache", "prune", "--cache-dir", str(cache)]) == 0
    assert not orphan.exists() and not stale.exists() and library.path.exists()
    os.utime(entry, (time.time() - 40 * 86400,) * 2)
    assert main(["cache", "prune", "--cache-dir", str(cache), "--older-than", "30"]) == 0
    assert not entry.exists() and "removed 1 entries" in capsys.readouterr().out


# ----------------------------------------------------------------------------- docs/config.md
def test_config_reference_matches_the_schema():
    """docs/config.md is generated from the pydantic schema; regenerate it when the schema changes:
    `.venv/bin/python -m regiontrack.config_docs > docs/config.md`."""
    from regiontrack import config as schema
    from regiontrack.config_docs import render, undocumented

    assert undocumented() == [], "keys without a unit/meaning in regiontrack/config_docs.NOTES"
    text = (ROOT / "docs/config.md").read_text()
    assert text == render(), "docs/config.md is stale: regenerate it"
    # independent of the renderer: every field name of every model appears as a key row
    for model in (schema.Config, schema.SimulationConfig, schema.SanityConfig, schema.BoxConfig,
                  schema.DepthBandConfig, schema.ReferenceConfig, schema.ControllerConfig):
        for name in model.model_fields:
            assert f"| `{name}` |" in text, (model.__name__, name)
    assert "scaled by S(t)" in text and "1/m^2" in text


@pytest.mark.parametrize("compiler_output, fragment", [
    ("fatal error: cannot write: No space left on device", "no space left"),
    ("cc1: internal compiler error: Segmentation fault", "the C compiler failed"),
])
def test_a_failing_compiler_is_one_line_exit_3(tmp_path, capsys, monkeypatch, compiler_output, fragment):
    """A full disk during compile, or a broken compiler: one line naming the fix, exit 3."""
    fake = tmp_path / "fakecc"
    fake.write_text(f"#!/bin/sh\necho '{compiler_output}' >&2\nexit 1\n")
    fake.chmod(0o755)
    monkeypatch.setenv("CC", str(fake))
    path = _write(tmp_path, _cube(name="fakecc", simulation__duration=0.05))
    code = main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet", "--cache-dir", str(tmp_path / "c")])
    err = capsys.readouterr().err
    assert code == 3 and err.startswith("error:") and fragment in err and len(err.strip().splitlines()) == 1, err


# ----------------------------------------------------------------------------- names of fleet vehicles
@pytest.mark.parametrize("name", ["../../x", "a b", "*/ x /*", "\u540d"])
def test_an_unsafe_fleet_vehicle_name_is_a_config_error_with_its_key_path(tmp_path, capsys, name):
    """fleet.vehicles[].name flows into paths and C like the top-level name, so the same rule applies."""
    cfg = yaml.safe_load((CONFIGS / "fleet_sphere.yaml").read_text())
    count = cfg["fleet"].pop("count", None) or 2
    cfg["fleet"]["vehicles"] = [{"name": "lead"}, {"name": name}] + [{} for _ in range(count - 2)]
    code, err = _validate(tmp_path, capsys, cfg)
    assert code == 2 and "  fleet.vehicles[1].name: " in err and "not a safe name" in err, err
    assert "fleet.vehicles[0]" not in err


# ----------------------------------------------------------------------------- runs too large to start blindly
def test_validate_and_run_warn_before_a_huge_run(tmp_path, capsys, monkeypatch, cache_dir):
    """step 1e-7 over 60 s is 6e8 RK4 steps; 2e6 samples need over a GiB: both are said before starting.
    (The estimate counts the float64 numbers per sample; the boolean 'inside' flags are left out.)"""
    steps = _write(tmp_path, _cube(simulation__step=1e-7, simulation__duration=60.0), "steps.yaml")
    assert main(["validate", str(steps)]) == 0
    err = capsys.readouterr().err
    assert "warning:" in err and "simulation.step 1e-07 s over simulation.duration 60 s is 6e+08 RK4 steps" in err

    # run warns before the simulation starts (stopped here by a Ctrl-C at the start of the run)
    import regiontrack.experiment as experiment

    started = []

    class Stop(experiment.Simulator):
        def run(self, *args, **kwargs):
            started.append(capsys.readouterr().err)
            raise KeyboardInterrupt

    monkeypatch.setattr(experiment, "Simulator", Stop)
    assert main(["run", str(steps), "--out", str(tmp_path / "o"), "--quiet", "--no-plots"]) == 130
    assert started and "6e+08 RK4 steps" in started[0]
    monkeypatch.undo()

    # the memory estimate against what a run really saves per sample (results.npz of a short run)
    capsys.readouterr()
    short = _write(tmp_path, _cube(simulation__duration=0.07), "short.yaml")   # 8 samples, 9 parameters
    assert main(["run", str(short), "--out", str(tmp_path / "s"), "--quiet", "--no-plots"]) == 0
    with np.load(tmp_path / "s/results.npz") as saved:
        per_sample = sum(saved[k].size // saved["t"].size for k in saved.files
                         if saved[k].ndim and saved[k].shape[0] == saved["t"].size and saved[k].dtype == float)
    long = _write(tmp_path, _cube(simulation__duration=20000.0), "long.yaml")
    assert main(["validate", str(long)]) == 0
    err = capsys.readouterr().err
    assert "simulation.duration 20000 s at simulation.output_step 0.01 s is 2e+06 saved samples" in err
    width = int(err.split("saved samples of ")[1].split(" numbers")[0])
    assert width == per_sample
    gib = float(err.split("about ")[1].split(" GiB")[0])
    assert gib == pytest.approx(8 * 2_000_001 * per_sample / 2**30, rel=1e-2)
    assert main(["validate", str(CONFIGS / "cube.yaml")]) == 0 and "warning" not in capsys.readouterr().err


# ----------------------------------------------------------------------------- HOME unset
def test_home_unset_cache_default_and_the_one_line_message(tmp_path, capsys, monkeypatch):
    """Without HOME the cache default comes from the password database; with no entry there either,
    `run` says in one line what to set (exit 3) instead of a traceback."""
    import os
    import pwd

    from regiontrack.compiled import default_cache_dir

    for name in ("HOME", "REGIONTRACK_CACHE", "XDG_CACHE_HOME"):
        monkeypatch.delenv(name, raising=False)
    assert default_cache_dir() == Path(pwd.getpwuid(os.getuid()).pw_dir) / ".cache/regiontrack"

    def no_entry(uid):
        raise KeyError(f"getpwuid(): uid not found: {uid}")

    monkeypatch.setattr(pwd, "getpwuid", no_entry)   # e.g. a container run with an arbitrary uid
    path = _write(tmp_path, _cube(simulation__duration=0.05))
    code = main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet", "--no-plots"])
    err = capsys.readouterr().err
    assert code == 3 and len(err.strip().splitlines()) == 1, err
    assert err.startswith("error:") and "HOME is not set" in err and "REGIONTRACK_CACHE" in err
    assert "--cache-dir" in err
