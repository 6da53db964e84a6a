"""Shared fixtures: one compiled-C cache for the whole session (content-hashed, so each
config is compiled once), and configs loaded from configs/ as dicts."""

from __future__ import annotations

import copy
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory):
    path = Path(os.environ.get("REGIONTRACK_TEST_CACHE") or tmp_path_factory.mktemp("c-cache"))
    os.environ["REGIONTRACK_CACHE"] = str(path)  # subprocesses (CLI tests) share it
    return path


def config_dict(name: str, **simulation) -> dict:
    """configs/<name>.yaml as a resolved dict, with simulation overrides."""
    import regiontrack as rt

    cfg = copy.deepcopy(rt.load_config(CONFIGS / f"{name}.yaml").model_dump())
    cfg["simulation"].update(simulation)
    return cfg
