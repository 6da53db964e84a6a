"""The runtime modules became packages (issue 10): every name they had still imports from its old path.

``regiontrack.compiled`` and ``regiontrack.simulation`` were one file each; their names now live in
submodules by concept and are re-exported.  A name that stops importing from the old path breaks
user code, benchmarks and the other packages of the project, so each one is listed here.
"""

import importlib

import pytest

OLD_NAMES = {
    "regiontrack.compiled": [
        "CACHE_FORMAT_VERSION", "DEFAULT_COMPILER_CANDIDATES", "MAX_DIAGNOSTIC_LINES", "STALE_TEMPORARY_SECONDS",
        "EnvironmentProblem", "CompilationError", "CompiledLibrary", "CacheLookup",
        "default_cache_dir", "generate_source", "find_compiler", "compiler_version", "cache_key", "file_sha256",
        "read_checksum_record", "write_checksum_record", "compile_shared_library", "compile_and_link",
        "load_functions", "check_scalar_types", "look_up_cached_library", "compile_functions", "remove_orphans",
        "cache_info", "prune_cache",
    ],
    "regiontrack.simulation": [
        "VELOCITY_NAMES", "BUILD_FLAGS", "STOP_SIGNALS", "Results", "Simulator", "ZeroCopyCall",
        "state_names", "rk4_update", "rk4_step", "step_watch", "rollout_function", "output_function",
        "cvodes_rhs", "simulate",
    ],
}


@pytest.mark.parametrize("module_name", sorted(OLD_NAMES))
def test_every_name_still_imports_from_its_old_path(module_name):
    module = importlib.import_module(module_name)
    missing = [name for name in OLD_NAMES[module_name] if not hasattr(module, name)]
    assert missing == [], f"{module_name} lost {missing}"
    # __all__ names only what the module really has
    assert [name for name in module.__all__ if not hasattr(module, name)] == []


def test_reexports_are_the_objects_of_their_new_homes():
    """One object per name (a re-export, not a copy): the cache's loaded-path registry and the
    monkeypatchable builder live in exactly one module each."""
    from regiontrack import compiled, simulation
    from regiontrack.compiled import build, cache, library, loading
    from regiontrack.simulation import functions, simulator

    assert compiled.compile_functions is library.compile_functions
    assert compiled.compile_shared_library is build.compile_shared_library is library.compile_shared_library
    assert cache._paths_loaded_in_this_process is loading._paths_loaded_in_this_process
    assert simulation.Simulator is simulator.Simulator
    assert simulation.rk4_step is functions.rk4_step is simulator.rk4_step
