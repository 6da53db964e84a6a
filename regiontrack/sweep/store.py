"""A sweep's output folder: an incremental Parquet dataset, its manifest, a CSV copy.

Layout of ``DIR``::

    sweep.json            manifest: name, fingerprint of base + sweep, run count, timings
    sweep.resolved.yaml   the sweep file and its resolved base config
    runs/part-*.parquet   rows, a file per flush (written to a temporary name and renamed)
    runs.csv              every row, sorted by run_id (rewritten at the end of each invocation)

A row is written once: the store remembers the run ids it holds, so a batch that
comes back twice (a worker died after finishing it) adds nothing, and ``--resume``
runs only the ids that are missing.  Rows of interrupted runs are never written.
"""

from __future__ import annotations

import json
import os
import secrets
import time
from pathlib import Path

import yaml

from ..atomic import write_text_atomically as _write_text
from ..config import ConfigError

__all__ = ["ResultStore", "load_sweep", "read_rows", "clear_sweep_folder"]

PARTS = "runs"


def read_rows(out_dir: str | Path):
    """All rows of ``out_dir/runs`` as one pyarrow Table (None if there are none)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    parts = sorted((Path(out_dir) / PARTS).glob("part-*.parquet"))
    if not parts:
        return None
    tables = [pq.read_table(p) for p in parts]
    return pa.concat_tables(tables, promote_options="permissive")


def load_sweep(out_dir: str | Path):
    """The rows of a sweep's output folder as a pandas DataFrame, one row per run, sorted by run_id."""
    import pandas as pd

    out_dir = Path(out_dir)
    if not (out_dir / "sweep.json").is_file():
        raise FileNotFoundError(f"{out_dir} is not a sweep output folder (no sweep.json)")
    table = read_rows(out_dir)
    if table is None:
        return pd.DataFrame(columns=["run_id", "seed", "config_hash", "structure", "status", "message"])
    frame = table.to_pandas()
    frame = frame.drop_duplicates("run_id", keep="first").sort_values("run_id").reset_index(drop=True)
    return frame


def clear_sweep_folder(out_dir: str | Path, name: str) -> bool:
    """Remove ``out_dir`` if it is the output folder of a sweep called ``name`` (a study's own
    scratch, rewritten on every fresh run); True if it was removed.  A folder of another sweep,
    or one that is not a sweep's, is refused (ConfigError), never removed."""
    import shutil

    out_dir = Path(out_dir)
    if not out_dir.exists():
        return False
    manifest = out_dir / "sweep.json"
    try:
        found = json.loads(manifest.read_text()).get("name") if manifest.is_file() else None
    except (OSError, ValueError):
        found = None
    if found != name:
        raise ConfigError([("--sweep-dir", f"{out_dir} exists and is not the folder of sweep {name!r} "
                                           f"({'sweep ' + repr(found) if found else 'no sweep.json'}); "
                                           "choose another folder")])
    shutil.rmtree(out_dir)
    return True


class ResultStore:
    """Writes rows as they arrive; knows which runs are done."""

    def __init__(self, out_dir: str | Path, sweep, *, resume: bool, flush_rows: int = 500,
                 flush_seconds: float = 10.0):
        self.out_dir = Path(out_dir)
        self.parts = self.out_dir / PARTS
        self.sweep = sweep
        self.flush_rows = flush_rows
        self.flush_seconds = flush_seconds
        self.buffer: list[dict] = []
        self.last_flush = time.monotonic()
        self.done: set[int] = set()
        manifest = self.out_dir / "sweep.json"
        if manifest.is_file():
            old = json.loads(manifest.read_text())
            table = read_rows(self.out_dir)
            n_rows = 0 if table is None else table.num_rows
            if not resume and n_rows:
                raise ConfigError([("--out", f"{self.out_dir} already holds {n_rows} rows of sweep "
                                             f"{old.get('name')!r}; pass --resume to run only the missing "
                                             "runs, or choose another folder")])
            if resume and old.get("fingerprint") != sweep.fingerprint():
                raise ConfigError([("--resume", f"{self.out_dir} holds a different sweep (fingerprint "
                                                f"{old.get('fingerprint')} != {sweep.fingerprint()}: the sweep "
                                                "file or its base config changed); choose another folder")])
            if table is not None:
                self.done = set(int(i) for i in table.column("run_id").to_pylist())
        elif resume and self.parts.is_dir() and any(self.parts.glob("part-*.parquet")):
            raise ConfigError([("--resume", f"{self.out_dir} has rows but no sweep.json")])
        self.parts.mkdir(parents=True, exist_ok=True)
        self.write_manifest({})
        resolved = {"sweep": sweep.spec.model_dump(mode="json"), "resolved_base": sweep.base}
        _write_text(self.out_dir / "sweep.resolved.yaml", yaml.safe_dump(resolved, sort_keys=False))

    def write_manifest(self, extra: dict) -> None:
        from .. import __version__

        data = {"name": self.sweep.name, "fingerprint": self.sweep.fingerprint(), "runs": len(self.sweep),
                "source": str(self.sweep.source) if self.sweep.source else None, "axes": self.sweep.axes,
                "seed": self.sweep.spec.seed, "regiontrack_version": __version__, **extra}
        _write_text(self.out_dir / "sweep.json", json.dumps(data, indent=2))

    def add(self, rows: list[dict]) -> int:
        """Buffer the rows of runs not yet held (returns how many were new); flush when due."""
        new = [r for r in rows if r["run_id"] not in self.done and r["status"] != "interrupted"]
        for r in new:
            self.done.add(r["run_id"])
        self.buffer.extend(new)
        if len(self.buffer) >= self.flush_rows or time.monotonic() - self.last_flush > self.flush_seconds:
            self.flush()
        return len(new)

    def flush(self) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        self.last_flush = time.monotonic()
        if not self.buffer:
            return
        table = pa.Table.from_pylist(self.buffer)
        name = f"part-{time.time_ns():020d}-{secrets.token_hex(3)}.parquet"
        tmp = self.parts / f".{name}.tmp"
        pq.write_table(table, tmp)
        os.replace(tmp, self.parts / name)
        self.buffer = []

    def write_csv(self):
        """runs.csv: every row so far, sorted by run_id; returns the DataFrame."""
        frame = load_sweep(self.out_dir)
        tmp = self.out_dir / ".runs.csv.tmp"
        frame.to_csv(tmp, index=False)
        os.replace(tmp, self.out_dir / "runs.csv")
        return frame
