"""A group's compiled library: the Simulator's functions plus the batched ones, and how a worker gets it.

For RK4 a group's library holds, besides the functions of
:class:`~regiontrack.simulation.Simulator`:

- ``rollout_batch``: ``rollout_chunk`` mapped over M columns of [x; t] (and of p)
  (``casadi.Function.map`` with ``serial``, ``thread`` or ``openmp``), so M runs advance one
  chunk in one call into C;
- ``outputs_batch``: the outputs the row needs (:data:`ROW_OUTPUTS`: what ``compute_metrics`` and
  ``--save-trajectories`` read) at a chunk's samples of all M runs in one call, each
  column its own (t, x, p).  CasADi keeps only the operations those outputs need, so it is cheaper
  than the Simulator's ``outputs_chunk`` per run (which a reducer, reading any output, still uses).

A worker finds the library in the shared cache folder (its checksum must match) or writes the
bytes the client sent (Dask) into its own cache once; it never compiles per run.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path

from ..compiled import CompiledLibrary, compile_functions, default_cache_dir, file_sha256, load_functions

__all__ = ["LibrarySpec", "compile_group", "load_library", "received_library", "MAP_MODES", "ROW_OUTPUTS"]

#: how ``rollout_batch`` evaluates its M columns (casadi map parallelization)
MAP_MODES = ("serial", "thread", "openmp")

#: the outputs a row is computed from (metrics.compute_metrics, energy_metrics, saved trajectories)
ROW_OUTPUTS = ("tau", "vr", "eta_o", "V", "task_f", "task_grad_norm", "tau_applied", "thrust", "thrust_demand")


@dataclass
class LibrarySpec:
    """Where a worker finds a group's compiled library (path in a shared cache, or bytes)."""

    name: str
    path: str
    sha256: str
    functions: list[str]


def _library_name(config: dict, batch: int, map_mode: str) -> str:
    stem = re.sub(r"\W", "_", str(config.get("name", "sweep")))
    return f"rt_sweep_{stem}"[:48] + (f"_m{batch}{map_mode[0]}" if batch > 1 else "")


def _batched(function, name: str, columns: int, map_mode: str, input_names: list[str]):
    """``function`` mapped over ``columns`` columns of each input except a step ``h`` (shared)."""
    import casadi as ca

    inputs = [ca.MX.sym(label, function.size1_in(i), 1 if label == "h" else columns)
              for i, label in enumerate(input_names)]
    # CasADi's Python build has no OpenMP and warns that *its own* evaluation of the map is serial;
    # the generated C has the omp pragmas and is compiled with -fopenmp (_flags): the warning is noise
    with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
        mapped = function.map(columns, map_mode)
    outs = mapped(*inputs)
    outs = list(outs) if isinstance(outs, (list, tuple)) else [outs]
    return ca.Function(name, inputs, outs, input_names, function.name_out())


def row_outputs(simulator):
    """The system's output function reduced to :data:`ROW_OUTPUTS` (one sample: t, x[, p])."""
    import casadi as ca

    from ..simulation import output_function

    system = simulator.system
    full = output_function(system)
    names = [n for n in ROW_OUTPUTS if n in full.name_out()]
    t, x = ca.SX.sym("t"), ca.SX.sym("x", system.nx)
    p = [ca.SX.sym("p", system.n_p)] if system.n_p else []
    values = full.call({"t": t, "x": x, **({"p": p[0]} if p else {})})
    return ca.Function("row_outputs", [t, x, *p], [values[n] for n in names], ["t", "x", "p"][:2 + len(p)], names)


def _functions(simulator, batch: int, map_mode: str):
    """The Simulator's functions plus ``rollout_batch`` and ``outputs_batch`` (RK4 and batch > 1)."""
    funcs = simulator.functions()
    if simulator.sim.integrator == "rk4" and batch > 1:
        rollout = next(f for f in funcs if f.name() == "rollout_chunk")
        names = ["xt0", "h", "p"][:rollout.n_in()]
        funcs.append(_batched(rollout, "rollout_batch", batch, map_mode, names))
        outputs = row_outputs(simulator)
        funcs.append(_batched(outputs, "outputs_batch", batch * simulator.samples_per_chunk, map_mode,
                              outputs.name_in()))
    return funcs


def _flags(map_mode: str) -> tuple[str, ...]:
    return ("-O3", "-fopenmp") if map_mode == "openmp" else ("-O3",)


def compile_group(config: dict, batch: int, map_mode: str = "serial",
                  cache_dir=None) -> tuple[LibrarySpec, CompiledLibrary]:
    """Build and compile a group's library (a cache hit when it was compiled before)."""
    from ..dop853 import c_sources
    from ..simulation import Simulator
    from ..system import build

    simulator = Simulator(build(config), cache_dir=cache_dir, progress=False)
    funcs = _functions(simulator, batch, map_mode)
    name = _library_name(config, batch, map_mode)
    # dop853/auto: the hand-written DOP853 driver is part of the library (regiontrack.dop853)
    sources = c_sources() if simulator.sim.integrator in ("dop853", "auto") else None
    library = compile_functions(funcs, name, cache_dir=cache_dir, flags=_flags(map_mode), c_sources=sources)
    spec = LibrarySpec(name, str(library.path), file_sha256(library.path), [f.name() for f in funcs])
    return spec, library


def received_library(spec: LibrarySpec, data: bytes, cache_dir) -> Path:
    """Write library bytes sent by the client into this machine's cache (once) and return the path."""
    root = Path(cache_dir) if cache_dir else default_cache_dir()
    path = root.expanduser() / "sweep-received" / f"{spec.name}-{spec.sha256[:16]}" / f"{spec.name}.so"
    if not (path.is_file() and file_sha256(path) == spec.sha256):
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tmp.write_bytes(data)
        os.replace(tmp, path)
    return path


def load_library(spec: LibrarySpec, data: bytes | None, cache_dir) -> CompiledLibrary | None:
    """The library from the shared folder (checksum matches), else from ``data``; None if neither."""
    start = time.perf_counter()
    path = Path(spec.path)
    if not (path.is_file() and file_sha256(path) == spec.sha256):
        if data is None:
            return None
        path = received_library(spec, data, cache_dir)
    functions = load_functions(path, spec.name, spec.functions)
    return CompiledLibrary(name=spec.name, path=path, source_path=path.with_suffix(".c"), functions=functions,
                           cache_hit=True, generate_seconds=0.0, compile_seconds=0.0,
                           load_seconds=time.perf_counter() - start, key=spec.sha256)
