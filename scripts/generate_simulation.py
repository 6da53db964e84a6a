#!/usr/bin/env python3
"""Generate and compile the simulation library of a config into a folder.

    python scripts/generate_simulation.py configs/cube.yaml --out build/cube

writes ``<out>/<name>.c`` (the controller, the plant ``dynamics``, the
closed-loop right-hand side, ``lyapunov``, one RK4 step and the chunked
rollout, all with named inputs and outputs) and the compiled ``<name>.so``,
which ``casadi.external(fname, path)`` loads.  The same files live in the
content-hashed cache that ``regiontrack run`` uses.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

import regiontrack as rt
from regiontrack.config import ConfigError
from regiontrack.simulation import Simulator


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("config")
    parser.add_argument("--out", required=True)
    args = parser.parse_args(argv)
    try:
        system = rt.build(args.config)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    library = Simulator(system, progress=False).compile()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    shutil.copy2(library.source_path, out / library.source_path.name)
    shutil.copy2(library.path, out / f"{library.name}.so")
    print(f"wrote {out / library.source_path.name} and {out / (library.name + '.so')}")
    print(f"functions: {', '.join(sorted(library.functions))}")
    print(f"generate {library.generate_seconds:.3f} s, compile {library.compile_seconds:.3f} s "
          f"(cache hit: {library.cache_hit})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
