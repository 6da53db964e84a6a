"""The README's commands, verbatim, from the root of a fresh clone (issue 9).

The commands are extracted from README.md (scripts/readme_commands.py), so this test follows the
README: a command added there fails the test until it is run here or listed in ``SCRIPT_ONLY``
(with why). Every command's text is unchanged; three things make the run fit the suite's time:

- ``$REGIONTRACK_MAX_DURATION`` caps ``simulation.duration`` of every config loaded (an environment
  knob; the command text stays as the README prints it). The compiled C does not depend on the
  duration, so the libraries are the suite's cached ones.
- the ``regiontrack`` commands run in this process (``main(argv)``, argv split as sh splits the line,
  in the clone's root) instead of one new interpreter each; ``regiontrack --help`` runs through the
  installed entry point to check that it exists.
- figures are not rendered: ``plotting.plot_run`` (the one entry of ``run`` and ``plot``) records
  what it was asked to draw (formats, style, animation); rendering is tested in test_plotting.py.

``make demo`` runs its recipe's commands (read from the Makefile); ``make test`` cannot run inside
the suite. ``scripts/readme_verbatim.sh`` runs everything, uncapped and with every figure, through a
real shell from a fresh clone, as CI would.
"""

from __future__ import annotations

import importlib.util
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from regiontrack.cli import main

from conftest import ROOT

#: commands of the README's sh blocks that only scripts/readme_verbatim.sh runs, and why
SCRIPT_ONLY = {
    "make test": "runs this suite (recursion)",
    "make demo": "installs a venv; its recipe's commands run here",
    ".venv/bin/python benchmarks/derivatives.py [--quick]": "a benchmark (minutes)",
    ".venv/bin/python benchmarks/speed.py [--quick]": "a benchmark (minutes)",
    ".venv/bin/python benchmarks/energy.py [--quick]": "a benchmark (minutes)",
    ".venv/bin/regiontrack study energy [--quick]": "a 300-run study (minutes)",
    "regiontrack study energy": "a 300-run study (minutes)",
    ".venv/bin/python benchmarks/sweep.py [--quick]": "a benchmark (minutes)",
    ".venv/bin/python benchmarks/sweep.py --scale 10000": "a benchmark (minutes)",
    "python benchmarks/bluerov2.py": "a benchmark (minutes)",
    "regiontrack run configs/bluerov2_cube.yaml": "the tour's run path; compiles a 23-parameter model (~6 s)",
    "regiontrack run configs/bluerov2_station_current.yaml": "as bluerov2_cube",
    "regiontrack sweep configs/sweeps/cube_initial_poses.yaml --out results/sweeps/cube_initial_poses":
        "1,000 runs",
    "regiontrack sweep configs/sweeps/pipe_currents.yaml --out results/sweeps/pipe_currents": "a sweep",
    "regiontrack sweep configs/sweeps/cube_initial_poses.yaml --out results/sweeps/cube_dask --dask local":
        "1,000 runs on a Dask cluster",
}
#: the README's `regiontrack validate my.yaml` names the user's config: here one with two problems
MY_YAML_PROBLEMS = {"controller.alpha": -1.0, "simulation.step": "fast"}


def _readme_tools():
    spec = importlib.util.spec_from_file_location("readme_commands", ROOT / "scripts/readme_commands.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _fresh_clone(tmp_path: Path) -> Path:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    clone = tmp_path / "clone"
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True,
                          check=True).stdout.strip()
    subprocess.run(["git", "clone", "--quiet", "--shared", "--no-checkout", str(ROOT), str(clone)], check=True)
    subprocess.run(["git", "-C", str(clone), "checkout", "--quiet", head], check=True)
    return clone


def _my_yaml(clone: Path) -> None:
    cfg = yaml.safe_load((clone / "configs/cube.yaml").read_text())
    for key, value in MY_YAML_PROBLEMS.items():
        section, name = key.split(".")
        cfg[section][name] = value
    (clone / "my.yaml").write_text(yaml.safe_dump(cfg))


def _record_figures(monkeypatch) -> list[dict]:
    import regiontrack.plotting as plotting

    drawn: list[dict] = []

    def plot_run(results, out_dir, only=None, formats=("png",), style="screen", animate=False, **kwargs):
        assert results.config is not None and len(results.t) > 1
        drawn.append({"out": Path(out_dir).resolve(), "formats": tuple(formats), "style": style, "animate": animate})
        return []

    monkeypatch.setattr(plotting, "plot_run", plot_run)
    return drawn


def test_readme_commands_run_verbatim_from_a_fresh_clone(tmp_path, cache_dir, capsys, monkeypatch):
    tools = _readme_tools()
    clone = _fresh_clone(tmp_path)
    drawn = _record_figures(monkeypatch)
    readme = (clone / "README.md").read_text()
    commands = tools.shell_commands(readme)
    assert "regiontrack codegen configs/cube.yaml --out build/ctrl --precision float --target cortex-m4f" in commands
    in_suite = [c for c in commands if c not in SCRIPT_ONLY]
    assert set(SCRIPT_ONLY) <= set(commands), f"stale SCRIPT_ONLY entries: {set(SCRIPT_ONLY) - set(commands)}"
    assert all(c.startswith("regiontrack ") for c in in_suite), "a README command this test cannot run yet"
    _my_yaml(clone)
    monkeypatch.chdir(clone)
    monkeypatch.setenv("REGIONTRACK_MAX_DURATION", "0.5")
    monkeypatch.setenv("REGIONTRACK_CACHE", str(cache_dir))

    statuses = {}
    # make demo's cube run (its paper_cube run, which the Python snippet loads, is in the next test)
    demo = [c for c in tools.makefile_recipe((clone / "Makefile").read_text(), "demo") if "paper_cube" not in c]
    for command in demo + in_suite:
        argv = shlex.split(command)
        start = time.perf_counter()
        if argv == ["regiontrack", "--help"]:
            bin_dir = Path(sys.executable).parent
            done = subprocess.run([str(bin_dir / "regiontrack"), "--help"], capture_output=True, text=True,
                                  timeout=120)
            statuses[command], err = done.returncode, done.stderr
            assert "codegen" in done.stdout and "validate" in done.stdout
        else:
            statuses[command] = main(argv[1:])
            err = capsys.readouterr().err
        assert "Traceback" not in err, (command, err)
        print(f"{time.perf_counter() - start:6.1f} s  {command}", file=sys.__stderr__)
        if command == "regiontrack validate my.yaml":
            assert [line.split(":")[0].strip() for line in err.splitlines()[1:]] == list(MY_YAML_PROBLEMS), err
    assert statuses.pop("regiontrack validate my.yaml") == 2   # every problem at once, with key paths
    assert statuses == {c: 0 for c in statuses}, statuses

    # what the commands promise
    for run in ("results/cube", "results/pipe", "results/paper_pipe"):
        saved = np.load(clone / run / "results.npz")
        assert saved["t"][-1] == pytest.approx(0.5) and str(saved["status"]) == "completed"
    assert (clone / "build/ctrl/export.json").exists() and (clone / "build/ctrl/build/host/eval").exists()
    pipe, paper_pipe = (clone / "results/pipe").resolve(), (clone / "results/paper_pipe").resolve()
    assert {"out": paper_pipe, "formats": ("png", "pdf"), "style": "screen", "animate": False} in drawn   # --pdf
    assert {"out": pipe, "formats": ("pdf",), "style": "paper", "animate": True} in drawn   # regiontrack plot
    resolved = yaml.safe_load((clone / "results/cube/config.resolved.yaml").read_text())
    assert resolved["controller"]["Kv"][0] == 300 and "controller.Kv[0]=300" in resolved["overrides"]


def test_readme_python_snippets_run_from_a_fresh_clone(tmp_path, cache_dir, monkeypatch):
    """The README's first Python snippet as written (after `make demo`'s paper_cube run it loads), and
    the runtime-parameters snippet on a config with the README's YAML block above it."""
    tools = _readme_tools()
    clone = _fresh_clone(tmp_path)
    readme = (clone / "README.md").read_text()
    first, parametric = tools.python_snippets(readme)
    _record_figures(monkeypatch)
    monkeypatch.chdir(clone)
    monkeypatch.setenv("REGIONTRACK_MAX_DURATION", "6")   # the snippet reads the samples from 5 to 20 s
    monkeypatch.setenv("REGIONTRACK_CACHE", str(cache_dir))
    demo = tools.makefile_recipe((clone / "Makefile").read_text(), "demo")
    paper_cube = [c for c in demo if "configs/paper_cube.yaml" in c]
    assert paper_cube and main(shlex.split(paper_cube[0])[1:]) == 0   # make demo's run that the snippet loads
    namespace: dict = {}
    exec(compile(first, "README.md (python)", "exec"), namespace)
    results, saved, system = namespace["results"], namespace["saved"], namespace["system"]
    assert results.status == "completed" and results.t[-1] == pytest.approx(6.0)
    np.testing.assert_array_equal(saved.x, results.x)   # the run's folder holds the same samples
    assert saved["psi"].shape == saved.t.shape

    # the YAML block just before the parametric snippet, applied to the tuned cube
    block = yaml.safe_load(readme.split("```yaml\n", 1)[1].split("```", 1)[0])
    cfg = yaml.safe_load((clone / "configs/cube.yaml").read_text())
    del cfg["reference"]["eta_o"]
    cfg["reference"].update(block["reference"])
    cfg["parameters"] = block["parameters"]
    namespace["cfg"] = cfg
    exec(compile(parametric, "README.md (python, parameters)", "exec"), namespace)
    assert namespace["results"].status == "completed"
    p, layout = np.asarray(namespace["p"]).ravel(), namespace["system"].parameter_layout
    values = {path: p[e.slice][i] for e in layout.entries for i, path in enumerate(e.element_paths)}
    assert values["controller.Kv[0]"] == 300 and values["controller.Kv[1]"] == cfg["controller"]["Kv"][1]
    assert [values[f"reference.waypoints.poses[2][{j}]"] for j in range(6)] == [5.8, -3.2, 3.3, 0, 0, 0.15]
