"""``export_controller``: write a config's controller as self-contained C, then build and measure it."""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

from ..config import Config, ConfigError, load_config
from .accuracy import TEST_VECTOR_STATES, random_states, reference_outputs, round_states
from .csource import PRECISIONS, check_choice, generate_c
from .documents import (
    TEMPLATE_DIR,
    TEMPLATE_FILES,
    about,
    render_readme,
    sim_config_header,
    substitute,
    template_values,
    vectors_header,
)
from .errors import EmbeddedExportError, OutDirRefused
from .functions import export_functions
from .measure import measure as measure_export
from .report import EXPORT_MARKER, ExportReport

__all__ = ["TARGETS", "BUILD_DIRS", "export_controller", "prepare_out_dir", "previous_export"]

TARGETS = ("host", "cortex-m4f")
#: folders the exported Makefile builds into (removed when a previous export is replaced)
BUILD_DIRS = ("build/host", "build/m4")


def export_controller(config, out_dir, precision: str = "double", target: str = "host", *,
                      measure: bool = True, emulate: bool = True, verify_trajectory: bool = False,
                      states: int = 100, seed: int = 0, cc: str | None = None,
                      timeout: float = 300.0, cache_dir=None, force: bool = False) -> ExportReport:
    """Write the self-contained C export of a config's controller to ``out_dir``.

    Parameters
    ----------
    config : path, dict or Config
        The experiment whose controller (gains, regions, reference, adapted
        parameters) is exported.
    out_dir : path
        Folder to write; created if needed.  It must be empty, new, or a previous
        export (recognised by its ``export.json``), whose files are replaced and
        whose build folders (``build/host``, ``build/m4``) are removed; files the
        exporter did not write are never touched.
    force : bool
        Also write into a non-empty folder that is not a previous export
        (files of the export's names there are overwritten; nothing is deleted).
    precision : {"double", "float"}
        ``casadi_real`` of the generated code.  ``float`` suits an FPU with
        single precision only (Cortex-M4F).
    target : {"host", "cortex-m4f"}
        The default goal of the exported Makefile (``make`` builds the host
        programs or the Cortex-M4F images); both are always available.
    measure : bool
        Build and check the export and write the numbers into README.md.
    emulate : bool
        With ``measure``: also run the Cortex-M4F program under QEMU when
        ``qemu-system-arm`` and ``arm-none-eabi-gcc`` are installed.
    verify_trajectory : bool
        With ``measure``: run the Python runner (RK4 at ``simulation.step``)
        and the example for the config's duration and compare the trajectories.
    states, seed : int
        Number of random states for the tau check, and their seed.
    cc : str, optional
        Host C compiler (default ``$CC``, then gcc, cc).
    timeout : float
        Seconds allowed for each build or run.
    cache_dir : path, optional
        Compile cache of the Python runner (``verify_trajectory`` only).

    Returns
    -------
    ExportReport
    """
    from .. import __version__ as rt_version
    from ..system import build

    check_choice("precision", precision, PRECISIONS)
    check_choice("target", target, TARGETS)
    start = time.perf_counter()
    cfg: Config = load_config(config)
    parametric = build(cfg)
    system = parametric.bind()   # at the config's values: the Python side of every check
    _check_exportable(system, cfg, verify_trajectory)
    out = Path(out_dir).expanduser().resolve()   # the builds run with cwd = out: no relative paths
    previous = prepare_out_dir(out, force)
    report = ExportReport(out_dir=out, config_name=cfg.name, precision=precision, target=target,
                          parameter_names=system.parameter_names, about=about(system, cfg, rt_version))
    if system.has_plant_extensions:
        report.messages.append(
            "the config's ocean current / thrusters are not exported: the SIL plant (rt_plant_*) and the "
            "example are the nominal model of eq. (2); the controller is exported as configured")
    files, vector_tau = _export_files(report, parametric, system, cfg, seed, rt_version)
    _write_files(out, files, previous)
    report.files = sorted(files) + ["export.json"]

    if measure:
        measure_export(report, system, cfg, out, states=states, seed=seed, cc=cc, emulate=emulate,
                       verify_trajectory=verify_trajectory, vector_tau=vector_tau, timeout=timeout,
                       cache_dir=cache_dir)
    else:
        report.messages.append("not measured (measure=False)")
    report.seconds = time.perf_counter() - start
    data = report.json_data()
    (out / "README.md").write_text(render_readme(data))
    (out / "export.json").write_text(json.dumps(data, indent=2) + "\n")
    return report


def _check_exportable(system, cfg, verify_trajectory: bool) -> None:
    """Refuse, before anything is written, a controller with internal states and --verify with a plant
    that the export does not carry (current, thrusters)."""
    if system.n_controller_states:
        raise ConfigError([("controller.type", f"{cfg.controller.type} has internal controller states; the "
                                               "firmware export handles the stateless controllers only")], None)
    if system.has_plant_extensions and verify_trajectory:
        raise EmbeddedExportError("--verify compares with the Python runner, whose plant has the config's "
                                  "current/thrusters; the exported SIL plant does not: drop --verify "
                                  "or the plant section")


def _write_files(out: Path, files: dict[str, str], previous: list[str] | None) -> None:
    """Write ``files`` under ``out``, after removing what a previous export there wrote and this one does not."""
    if previous is not None:
        _remove_stale(out, previous, set(files) | {"export.json"})
    for relative, text in files.items():
        path = out / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    (out / "tools/check_symbols.sh").chmod(0o755)


def _export_files(report: ExportReport, parametric, system, cfg, seed: int, rt_version: str):
    """Relative path -> text of every file of the export, and the reference tau of its test vectors."""
    precision = report.precision
    files: dict[str, str] = {}
    for name, function in export_functions(parametric).items():
        source, header, work = generate_c(function, precision)
        files[f"src/{name}.c"] = source
        files[f"src/{name}.h"] = header
        report.work[name] = work
        report.operations[name] = int(function.n_instructions())
    values = template_values(system, cfg, precision, report.target, report.work, rt_version)
    values["N_P"] = str(parametric.n_p)
    if parametric.is_parametric:
        from .params import params_header

        files["src/regiontrack_params.h"] = params_header(parametric.parameter_layout, precision,
                                                           values["CONFIG_NAME"], rt_version)
        report.messages.append(f"runtime parameters: {parametric.n_p} numbers in rt_params_t "
                               "(src/regiontrack_params.h), set with rt_controller_set_params")
    for template, destination in TEMPLATE_FILES.items():
        files[destination] = substitute((TEMPLATE_DIR / template).read_text(), values, template)
    files["examples/sim_config.h"] = sim_config_header(system, cfg, precision, rt_version)
    vector_states = round_states(random_states(system, TEST_VECTOR_STATES, seed=seed + 1), precision)
    vector_tau = reference_outputs(system, vector_states)["tau"]
    files["m4/test_vectors.h"] = vectors_header(system, vector_states, vector_tau, precision, rt_version)
    files["README.md"] = render_readme(report.json_data())   # rewritten with the measurements at the end
    return files, vector_tau


def previous_export(out: Path) -> list[str] | None:
    """The files a previous export wrote to ``out`` (from its export.json), or None if it is none."""
    try:
        data = json.loads((out / "export.json").read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    if not isinstance(data, dict) or not isinstance(data.get("files"), list):
        return None
    if data.get("generator", EXPORT_MARKER) != EXPORT_MARKER or "precision" not in data:
        return None
    return [f for f in data["files"] if isinstance(f, str)]


def prepare_out_dir(out: Path, force: bool = False) -> list[str] | None:
    """Check that ``out`` may be written (see :func:`export_controller`) and create it.

    Returns the file list of a previous export there (None when there is none).
    Raises :class:`OutDirRefused` instead of touching a folder of the user's.
    """
    if out.exists() and not out.is_dir():
        raise OutDirRefused(f"--out {out} is a file, not a folder")
    previous = previous_export(out) if out.is_dir() else None
    if out.is_dir() and previous is None and any(out.iterdir()) and not force:
        raise OutDirRefused(
            f"--out {out} is not empty and is not a previous export (no export.json of regiontrack codegen): "
            "choose a new or empty folder, or pass --force to write the export's files into it "
            "(same-named files are overwritten, nothing else is touched)")
    out.mkdir(parents=True, exist_ok=True)
    return previous


def _remove_stale(out: Path, previous: list[str], current: set[str]) -> None:
    """Remove what a previous export wrote and this one will not, and its build folders."""
    root = out.resolve()
    for relative in previous:
        path = (out / relative).resolve()
        if relative not in current and root in path.parents and path.is_file():
            path.unlink()
    for relative in BUILD_DIRS:
        path = out / relative
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)

