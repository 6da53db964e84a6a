"""Processor-in-the-loop: ``regiontrack pil CONFIG``.

The exported controller (:mod:`regiontrack.export`) runs on QEMU's emulated Cortex-M4F
(mps2-an386) at every control step; the plant runs on the host.  Each step the host sends
(t, dt, eta, v) over a semihosting file (a named pipe), the firmware (``m4/pil_main.c``) calls
``rt_controller_step`` once - tau, then theta_hat += dt theta_hat_dot - and answers with tau,
theta_hat and the SysTick count of the call; the host advances the plant one RK4 step with
tau held (zero-order hold, as on a vehicle).  Numbers cross as IEEE bits, so nothing is lost
in transit.

The desktop reference is the same loop on the host with ``system.controller`` (CasADi,
double) and the same explicit-Euler adaptation, so the trajectory difference measures what
the target's arithmetic (its precision, its libm) does to the closed loop.  Instructions per
call come from SysTick under ``-icount shift=0`` (QEMU instructions, not Cortex-M4 cycles).
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..state import ETA, V

__all__ = ["PilReport", "run_pil", "build_parser", "run_args"]


@dataclass
class PilReport:
    config_name: str
    precision: str
    steps: int
    step: float
    t: np.ndarray = field(repr=False)
    x_pil: np.ndarray = field(repr=False)           # eta, v, theta_hat per sample (rows)
    x_desktop: np.ndarray = field(repr=False)
    tau_pil: np.ndarray = field(repr=False)
    tau_desktop: np.ndarray = field(repr=False)
    instructions_per_call: list[int] = field(repr=False)
    seconds: float = 0.0
    statuses: list[int] = field(default_factory=list, repr=False)

    @property
    def max_position_difference(self) -> float:
        return float(np.max(np.abs(self.x_pil[:, :3] - self.x_desktop[:, :3])))

    @property
    def max_tau_relative_difference(self) -> float:
        return float(np.max(np.abs(self.tau_pil - self.tau_desktop)) / max(np.max(np.abs(self.tau_desktop)), 1e-300))

    def summary(self) -> str:
        ipc = self.instructions_per_call
        return "\n".join([
            f"processor-in-the-loop {self.config_name!r} ({self.precision}): {self.steps} control steps of "
            f"{self.step:g} s on the emulated Cortex-M4F, plant on the host, in {self.seconds:.1f} s",
            f"  instructions per rt_controller_step: median {statistics.median(ipc):.0f} "
            f"(min {min(ipc)}, max {max(ipc)}; QEMU -icount, not cycles)",
            f"  vs desktop (same loop, CasADi double): max |position difference| "
            f"{self.max_position_difference:.3g} m, max tau difference {self.max_tau_relative_difference:.3g} "
            "(relative to max |tau|)",
            f"  statuses: {'all RT_OK' if not any(self.statuses) else sorted(set(self.statuses))}",
        ])

    def to_dict(self) -> dict:
        data = {k: v for k, v in asdict(self).items() if not isinstance(v, np.ndarray)}
        data.update(max_position_difference=self.max_position_difference,
                    max_tau_relative_difference=self.max_tau_relative_difference,
                    instructions_per_call_median=statistics.median(self.instructions_per_call))
        return data


def _bits(value: float, precision: str) -> str:
    if precision == "float":
        return struct.pack(">f", value).hex()
    return struct.pack(">d", value).hex()


def _value(text: str, precision: str) -> float:
    return struct.unpack(">f" if precision == "float" else ">d", bytes.fromhex(text))[0]


def _round(values, precision: str) -> np.ndarray:
    values = np.asarray(values, dtype=float)
    return values.astype(np.float32).astype(float) if precision == "float" else values


def run_pil(config, duration: float = 1.0, step: float | None = None, precision: str = "double",
            out_dir=None, timeout: float = 300.0) -> PilReport:
    """Run ``duration`` s of the closed loop with the controller on the emulated Cortex-M4F.

    ``step`` is the control period (default ``simulation.step``); ``out_dir`` keeps the export
    (default: a temporary folder).  Needs arm-none-eabi-gcc and qemu-system-arm (``make
    embedded-tools``); raises :class:`regiontrack.export.EmbeddedExportError` otherwise.
    """
    from ..config import load_config
    from ..system import build
    from .errors import EmbeddedExportError
    from .exporter import export_controller
    from .functions import PLANT_RK4, export_functions
    from .measure import MPS2_AN386_INSTRUCTIONS_PER_TICK, make

    for tool in ("arm-none-eabi-gcc", "qemu-system-arm"):
        if shutil.which(tool) is None:
            raise EmbeddedExportError(f"processor-in-the-loop needs {tool} (make embedded-tools)")
    cfg = load_config(config)
    system = build(cfg)
    if system.has_plant_extensions:
        raise EmbeddedExportError("processor-in-the-loop runs the nominal plant of eq. (2): the config's "
                                  "current/thrusters are not supported (drop the plant section)")
    h = float(step if step is not None else cfg.simulation.step)
    steps = int(round(duration / h))
    if steps < 1:
        raise ValueError(f"duration {duration} s is shorter than one control step ({h} s)")
    start = time.perf_counter()
    keep = out_dir is not None
    out = Path(out_dir) if keep else Path(tempfile.mkdtemp(prefix="regiontrack_pil_"))
    try:
        export_controller(cfg, out, precision=precision, measure=False)
        make(out, ["build/m4/pil.elf"], timeout)
        run_dir = out / "build/m4"
        for name in ("pil_in", "pil_out"):
            path = run_dir / name
            if path.exists():
                path.unlink()
            os.mkfifo(path)
        numeric = system.bind()
        plant = export_functions(system)[PLANT_RK4]
        theta_true = numeric.theta_true
        qemu = subprocess.Popen(
            ["qemu-system-arm", "-M", "mps2-an386", "-cpu", "cortex-m4", "-nographic", "-semihosting-config",
             "enable=on,target=native", "-icount", "shift=0", "-kernel", "pil.elf"],
            cwd=run_dir, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            to_target = open(run_dir / "pil_in", "w", buffering=1)
            from_target = open(run_dir / "pil_out")
            result = _loop(numeric, plant, theta_true, to_target, from_target, steps, h, precision)
            to_target.write("q\n")
            to_target.close()
            from_target.close()
            qemu.wait(timeout=timeout)
        finally:
            if qemu.poll() is None:
                qemu.kill()
                qemu.wait()
    finally:
        if not keep:
            shutil.rmtree(out, ignore_errors=True)
    t, x_pil, x_desk, tau_pil, tau_desk, ticks, statuses = result
    return PilReport(config_name=cfg.name, precision=precision, steps=steps, step=h, t=t, x_pil=x_pil,
                     x_desktop=x_desk, tau_pil=tau_pil, tau_desktop=tau_desk,
                     instructions_per_call=[int(k) * MPS2_AN386_INSTRUCTIONS_PER_TICK for k in ticks],
                     seconds=time.perf_counter() - start, statuses=statuses)


def _loop(system, plant, theta_true, to_target, from_target, steps: int, h: float, precision: str):
    """Both closed loops, step by step: the target's and the desktop's."""
    n = system.n_theta
    theta_hat = system.state.theta_hat            # eta, v and theta_hat: the exported controller's state
    x0 = system.x0[:theta_hat.stop]
    pil, desk = x0.copy(), x0.copy()
    rows_pil, rows_desk, taus_pil, taus_desk, ticks, statuses = [x0.copy()], [x0.copy()], [], [], [], []
    times = [0.0]
    for k in range(steps):
        t = k * h
        send = _round(np.r_[t, h, pil[:V.stop]], precision)
        to_target.write("s " + " ".join(_bits(v, precision) for v in send) + "\n")
        answer = from_target.readline().split()
        if len(answer) != 2 + 6 + n:
            raise RuntimeError(f"processor-in-the-loop: the target answered {answer!r} at step {k}")
        statuses.append(int(answer[0]))
        ticks.append(int(answer[1]))
        tau = np.array([_value(a, precision) for a in answer[2:8]])
        pil[theta_hat] = [_value(a, precision) for a in answer[8:]]
        eta_next, v_next = plant(pil[ETA], pil[V], tau, theta_true, h)
        pil[ETA], pil[V] = np.array(eta_next).ravel(), np.array(v_next).ravel()
        # the desktop: the same step with CasADi in double
        out = system.controller(t, desk[ETA], desk[V], desk[theta_hat])
        tau_d, rate = np.array(out[0]).ravel(), np.array(out[1]).ravel()
        desk[theta_hat] = desk[theta_hat] + h * rate
        eta_next, v_next = plant(desk[ETA], desk[V], tau_d, theta_true, h)
        desk[ETA], desk[V] = np.array(eta_next).ravel(), np.array(v_next).ravel()
        times.append((k + 1) * h)
        rows_pil.append(pil.copy())
        rows_desk.append(desk.copy())
        taus_pil.append(tau)
        taus_desk.append(tau_d)
    return (np.array(times), np.array(rows_pil), np.array(rows_desk), np.array(taus_pil), np.array(taus_desk),
            ticks, statuses)


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    parser = parser or argparse.ArgumentParser(prog="regiontrack pil")
    parser.description = ("Processor-in-the-loop: the exported controller on QEMU's emulated Cortex-M4F at every "
                          "control step, the plant on the host; reports the trajectory difference against the "
                          "same loop on the desktop and the instructions per call.")
    parser.add_argument("config", help="experiment config (YAML)")
    parser.add_argument("--duration", type=float, default=1.0, help="simulated seconds (default 1)")
    parser.add_argument("--step", type=float, default=None, help="control period in s (default simulation.step)")
    parser.add_argument("--precision", choices=("double", "float"), default="double")
    parser.add_argument("--out", "-o", default=None, help="keep the export and its build in this folder")
    return parser


def run_args(args: argparse.Namespace) -> int:
    from ..config import ConfigError
    from .errors import EmbeddedExportError

    try:
        report = run_pil(args.config, duration=args.duration, step=args.step, precision=args.precision,
                         out_dir=args.out)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (EmbeddedExportError, RuntimeError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(report.summary())
    return 0 if not any(report.statuses) else 1
