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
    from regiontrack.embedded import c_comment, c_string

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
    assert fuzz._judge("validate", 3, "", "", None).startswith("undocumented")
    assert fuzz._judge("validate", 2, "oops", "", None).startswith("exit 2 without")
    assert fuzz._judge("run", 1, "diverged", "", Path("/nonexistent")).startswith("exit 1 without a loadable")
    assert fuzz._judge("validate", 2, "error: invalid config", "", None) == ""


# ----------------------------------------------------------------------------- the README, verbatim
def test_readme_commands_run_verbatim_from_a_fresh_clone(tmp_path, cache_dir):
    """From the root of a `git clone` of this worktree (committed state): `regiontrack validate`, the
    README's codegen command with its relative --out (it failed: build/ctrl/build/host/eval), and
    `regiontrack run` of the README's tour on a config cut to 0.5 s (a full 65 s run is left to make demo)."""
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    clone = tmp_path / "clone"
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True,
                          check=True).stdout.strip()
    subprocess.run(["git", "clone", "--quiet", "--shared", "--no-checkout", str(ROOT), str(clone)], check=True)
    subprocess.run(["git", "-C", str(clone), "checkout", "--quiet", head], check=True)
    readme = (clone / "README.md").read_text()
    codegen = "regiontrack codegen configs/cube.yaml --out build/ctrl --precision float --target cortex-m4f"
    assert codegen in readme and "regiontrack validate" in readme and "regiontrack run configs/pipe.yaml" in readme
    bin_dir = Path(sys.executable).parent

    def sh(command: str, timeout=600):
        return subprocess.run(command, shell=True, cwd=clone, capture_output=True, text=True, timeout=timeout,
                              env={"PATH": f"{bin_dir}:/usr/bin:/bin", "HOME": str(tmp_path),
                                   "REGIONTRACK_CACHE": str(cache_dir), "CI": "1"})

    validate = sh("regiontrack validate configs/cube.yaml")
    assert validate.returncode == 0 and "ok" in validate.stdout, validate.stderr
    exported = sh(codegen + " --no-emulate")
    assert exported.returncode == 0, exported.stderr[-2000:]
    assert (clone / "build/ctrl/export.json").exists() and (clone / "build/ctrl/build/host/eval").exists()
    short = yaml.safe_load((clone / "configs/pipe.yaml").read_text())
    short["simulation"]["duration"] = 0.5
    (clone / "configs/pipe.yaml").write_text(yaml.safe_dump(short))
    ran = sh("regiontrack run configs/pipe.yaml --out results/pipe")
    assert ran.returncode == 0, ran.stderr[-2000:]
    assert np.load(clone / "results/pipe/results.npz")["t"][-1] == pytest.approx(0.5)
