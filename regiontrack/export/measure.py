"""Build what an export wrote and measure it: on the host (make, eval, nm, bench) and on an
emulated Cortex-M4F (arm-none-eabi-gcc, size, -fstack-usage, QEMU mps2-an386)."""

from __future__ import annotations

import re
import shlex
import shutil
import struct
import subprocess
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .accuracy import (
    compare_tau,
    compare_trajectories,
    python_trajectory,
    random_states,
    read_csv,
    reference_outputs,
    round_states,
)
from .errors import EmbeddedExportError
from .functions import CONTROLLER
from .report import ExportReport

__all__ = ["MPS2_AN386_INSTRUCTIONS_PER_TICK", "make", "measure", "read_m4_output", "run_eval", "run_m4"]

#: Instructions per SysTick tick with ``-icount shift=0`` on mps2-an386 (25 MHz core clock, 1 ns per insn).
MPS2_AN386_INSTRUCTIONS_PER_TICK = 40


def run_tool(command: Sequence[str], cwd: Path, timeout: float, check: bool = True,
             input_text: str | None = None) -> subprocess.CompletedProcess:
    """Run a build or measuring tool; :class:`EmbeddedExportError` with its last output lines if it fails."""
    try:
        completed = subprocess.run(list(command), cwd=cwd, capture_output=True, text=True, timeout=timeout,
                                   input=input_text, stdin=None if input_text is not None else subprocess.DEVNULL)
    except subprocess.TimeoutExpired as exc:
        raise EmbeddedExportError(f"timed out after {timeout:g} s: {shlex.join(command)} (in {cwd})") from exc
    if check and completed.returncode != 0:
        raise EmbeddedExportError(
            f"{shlex.join(command)} (in {cwd}) failed with status {completed.returncode}:\n"
            + "\n".join((completed.stdout + completed.stderr).splitlines()[-40:]))
    return completed


def make(out: Path, goals: Sequence[str], timeout: float, variables: Mapping[str, str] | None = None,
         check: bool = True) -> subprocess.CompletedProcess:
    """GNU make of ``goals`` in the export ``out`` with ``variables`` on the command line."""
    make_path = shutil.which("make")
    if make_path is None:
        raise EmbeddedExportError("GNU make is needed to build the export and was not found on PATH")
    args = [make_path, "--no-print-directory", *goals] + [f"{k}={v}" for k, v in (variables or {}).items()]
    return run_tool(args, out, timeout, check=check)


def run_eval(out: Path, states: Mapping[str, np.ndarray], n_theta: int, timeout: float = 60.0) -> dict[str, np.ndarray]:
    """Run the export's host ``build/host/eval`` at ``states``; rows are states."""
    rows = np.column_stack([states["t"], states["eta"], states["v"], states["theta_hat"]])
    text = "\n".join(" ".join(repr(float(x)) for x in row) for row in rows) + "\n"
    completed = run_tool([str(out / "build/host/eval")], out, timeout, input_text=text)
    data = np.array([[float(x) for x in line.split()] for line in completed.stdout.splitlines() if line.strip()])
    data = data.reshape(len(rows), -1)
    n = n_theta
    return {"status": data[:, 0].astype(int), "tau": data[:, 1:7], "theta_hat_dot": data[:, 7:7 + n],
            "dxi": data[:, 7 + n:13 + n], "s": data[:, 13 + n:19 + n]}


def read_m4_output(text: str, precision: str) -> dict[str, Any]:
    """Parse the output of m4/m4_main.c (see its header comment)."""
    fmt = ">f" if precision == "float" else ">d"
    taus, statuses = [], []
    result: dict[str, Any] = {}
    for line in text.splitlines():
        words = line.split()
        if not words:
            continue
        if words[0] == "tau" and len(words) == 9:
            statuses.append(int(words[2]))
            taus.append([struct.unpack(fmt, bytes.fromhex(w))[0] for w in words[3:9]])
        elif words[0] == "sizeof":
            for word in words[1:]:
                key, _, value = word.partition("=")
                result[f"sizeof_{key}"] = int(value)
        else:
            for word in words:
                key, sep, value = word.partition("=")
                if sep and re.fullmatch(r"-?\d+", value):
                    result[key] = int(value)
        if words[0] in ("PASS", "FAIL"):
            result["verdict"] = words[0]
    result["tau"] = np.array(taus)
    result["status"] = statuses
    return result


def _parse_size(text: str) -> dict[str, dict[str, int]]:
    sizes = {}
    for line in text.splitlines():
        words = line.split()
        if len(words) >= 6 and words[0].isdigit():
            sizes[Path(words[5]).name] = {"text": int(words[0]), "data": int(words[1]), "bss": int(words[2])}
    return sizes


def _parse_stack_usage(paths: Sequence[Path]) -> dict[str, int]:
    usage = {}
    for path in paths:
        if not path.exists():
            continue
        for line in path.read_text().splitlines():
            parts = line.split("\t")
            if len(parts) >= 2:
                usage[parts[0].rsplit(":", 1)[-1]] = int(parts[1])
    return usage


def measure(report: ExportReport, system, cfg, out: Path, *, states: int, seed: int, cc: str | None,
            emulate: bool, verify_trajectory: bool, vector_tau, timeout: float, cache_dir=None) -> None:
    """Build the export in ``out`` and fill ``report`` with what the host and the Cortex-M4F tools measure."""
    from ..compiled import find_compiler

    try:
        compiler = find_compiler(cc)
    except RuntimeError as exc:
        report.messages.append(f"host build not measured: {exc}")
    else:
        _measure_host(report, system, out, shlex.join(compiler), states=states, seed=seed, timeout=timeout)
        if verify_trajectory:
            report.trajectory = _verify_trajectory(system, cfg, out, report.precision, timeout, cache_dir)
    _measure_m4(report, out, emulate=emulate, vector_tau=vector_tau, timeout=timeout)


def _measure_host(report: ExportReport, system, out: Path, cc_text: str, *, states: int, seed: int,
                  timeout: float) -> None:
    """Host build, tau at random states against system.controller, nm symbol check, time per call."""
    report.host_compiler = cc_text
    make(out, ["host"], timeout, {"CC": cc_text})
    report.host_build = True
    sample = round_states(random_states(system, states, seed=seed), report.precision)
    result = run_eval(out, sample, system.n_theta, timeout)
    reference = reference_outputs(system, sample)
    check = compare_tau(result["tau"], reference["tau"])
    check["statuses_ok"] = bool(np.all(result["status"] == 0))
    check["theta_hat_dot_max_rel"] = compare_tau(result["theta_hat_dot"], reference["theta_hat_dot"])["max_rel"]
    report.tau_check = check
    nm = shutil.which("nm")
    if nm:
        symbols = make(out, ["check-symbols"], timeout, {"CC": cc_text, "NM": nm}, check=False)
        report.symbols_ok = symbols.returncode == 0
        if not report.symbols_ok:
            report.messages.append("check-symbols failed: " + symbols.stdout.strip()[-500:])
    bench = run_tool([str(out / "build/host/bench")], out, timeout)
    found = re.search(r"ns_per_call_median=([\d.]+)", bench.stdout)
    report.host_ns_per_call = float(found.group(1)) if found else None


def _measure_m4(report: ExportReport, out: Path, *, emulate: bool, vector_tau, timeout: float) -> None:
    """Cortex-M4F objects: sizes, linked footprint, static stack, symbols; then QEMU (:func:`run_m4`)."""
    arm_cc = shutil.which("arm-none-eabi-gcc")
    if arm_cc is None:
        report.messages.append("Cortex-M4F not measured: arm-none-eabi-gcc not found "
                               "(Debian: apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi)")
        return
    version = run_tool([arm_cc, "--version"], out, 60).stdout.splitlines()
    report.arm_compiler = version[0] if version else arm_cc
    make(out, ["m4"], timeout)
    sizes = make(out, ["m4-size"], timeout)
    report.arm_sizes = _parse_size(sizes.stdout)
    objects = [f"{name}.o" for name in (CONTROLLER, "regiontrack_controller")]
    report.arm_controller_size = {key: sum(report.arm_sizes[o][key] for o in objects if o in report.arm_sizes)
                                  for key in ("text", "data", "bss")}
    if "probe.elf" in report.arm_sizes and "probe_baseline.elf" in report.arm_sizes:
        probe, base = report.arm_sizes["probe.elf"], report.arm_sizes["probe_baseline.elf"]
        report.arm_footprint = {key: probe[key] - base[key] for key in ("text", "data", "bss")}
    stack = _parse_stack_usage([out / "build/m4" / f"{name}.su" for name in (CONTROLLER, "regiontrack_controller")])
    chain = sum(stack.get(name, 0) for name in ("rt_controller_eval", CONTROLLER, f"{CONTROLLER}_f0"))
    report.arm_stack = dict(stack, call_chain_static=chain)
    symbols = make(out, ["m4-check-symbols"], timeout, check=False)
    report.arm_symbols_ok = symbols.returncode == 0
    if not report.arm_symbols_ok:
        report.messages.append("m4-check-symbols failed: " + symbols.stdout.strip()[-500:])
    if not emulate:
        return
    if shutil.which("qemu-system-arm") is None:
        report.messages.append("not emulated: qemu-system-arm not found (Debian: apt-get install qemu-system-arm)")
        return
    report.m4 = run_m4(out, report.precision, vector_tau, timeout)


def run_m4(out: Path, precision: str, vector_tau: np.ndarray | None = None, timeout: float = 120.0,
           trace: bool = True) -> dict[str, Any]:
    """``make m4-run`` (and ``m4-trace``) in an export; parsed results."""
    run = make(out, ["m4-run"], timeout, check=False)
    parsed = read_m4_output(run.stdout, precision)
    result: dict[str, Any] = {
        "exit_status": run.returncode,
        "verdict": parsed.get("verdict"),
        "tau": parsed["tau"].tolist(),
        "status": parsed["status"],
        "stack_bytes": parsed.get("stack_bytes"),
        "sizeof_rt_controller_t": parsed.get("sizeof_rt_controller_t"),
        "sizeof_rt_controller_output_t": parsed.get("sizeof_rt_controller_output_t"),
        "stderr": run.stderr.strip()[-500:],
    }
    if "systick_ticks" in parsed and parsed.get("calls"):
        result["instructions_per_call_systick"] = (parsed["systick_ticks"] * MPS2_AN386_INSTRUCTIONS_PER_TICK
                                                   / parsed["calls"])
    if vector_tau is not None and len(parsed["tau"]) == len(vector_tau):
        result["max_rel_vs_reference"] = compare_tau(parsed["tau"], vector_tau)["max_rel"]
    if trace:
        traced = make(out, ["m4-trace"], timeout, check=False)
        found = re.search(r"instructions_per_call=(\d+)", traced.stdout)
        result["instructions_per_call_exact"] = int(found.group(1)) if found else None
        if not found:
            result["trace_error"] = (traced.stdout + traced.stderr).strip()[-500:]
    return result


def _verify_trajectory(system, cfg, out: Path, precision: str, timeout: float, cache_dir=None) -> dict[str, Any]:
    """The example's CSV (``make run``, and ``make run-plain`` in float) against the Python runner."""
    results = python_trajectory(system, cache_dir)
    csv_path = out / "build/host/trajectory.csv"
    keep = {"EXAMPLE_ARGS": "--keep-params"} if cfg.parameters else None   # the config's values throughout
    make(out, ["run"], timeout, variables=keep)
    _, csv_data = read_csv(csv_path)
    comparison = compare_trajectories(csv_data, results.t, results.x)
    comparison["python_status"] = results.status
    comparison["duration"] = float(cfg.simulation.duration)
    if precision == "float":
        make(out, ["run-plain"], timeout, variables=keep)
        _, plain = read_csv(out / "build/host/trajectory_plain.csv")
        comparison["plain"] = compare_trajectories(plain, results.t, results.x)
    return comparison
