#!/usr/bin/env python3
"""Config fuzzer: mutate every shipped config and check how the command line fails.

Each case is one mutation (or a few) of a config in ``configs/``: a leaf of the
wrong type, an extreme or non-finite number, a list of the wrong length, a missing
or unknown key, deep nesting, Unicode, long strings, hostile expressions and
names, or raw-text damage (not UTF-8, YAML anchor bombs).  The case runs
``regiontrack validate`` in process and, when the config is valid and the case
asks for it, a short ``regiontrack run`` (duration cut to ``--run-duration``)
into a fresh folder.  A case passes when

- no exception escapes the command line and nothing prints a traceback,
- the exit status is one of the documented ones (0, 1, 2, 130),
- an exit 2 prints ``error: ...`` first,
- an exit 1 of ``run`` leaves a loadable ``results.npz`` whose status is not
  ``completed``.

Usage::

    .venv/bin/python scripts/fuzz_configs.py --cases 3000 --seed 1        # long mode
    .venv/bin/python scripts/fuzz_configs.py --cases 200 --seed 0 --no-run  # what the suite runs

It prints a table of outcomes and the failing cases (written with their YAML to
``--keep`` when given).  Exit status 0 when every case passed.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import copy
import io
import json
import math
import random
import signal
import sys
import tempfile
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
DOCUMENTED_EXITS = (0, 1, 2, 3, 130)   # regiontrack.cli: 3 is the machine (compiler, disk)

# ----------------------------------------------------------------------------- mutations
EXTREME_NUMBERS = [0, -1, -0.0, 1e308, -1e308, 1e-320, 1e-300, 1.35e154, 1e300, 1e5, 10 ** 400, -(10 ** 30),
                   float("nan"), float("inf"), float("-inf"), 2 ** 63, 0.5, 3, 7.0e-9]
STRANGE_VALUES = ["", "nan", "inf", "-inf", "1e999", "true", True, False, None, [], {}, [[]], {"a": 1},
                  "\u0661\u0662\u0663", "\uff11\uff12", "12\u00a0", "x" * 5000, "\u00e9t\u00e9", "1_000",
                  "0x1f", "1e5", "  3 ", "\x00", "t" * 3, "*/ int x; /*"]
HOSTILE_EXPRESSIONS = [
    "__import__('os').system('echo pwned')", "t**t**t**t", "1/(t-1.2345)", "tan(t)", "1e308*1e308",
    "log(t - 1)", "sqrt(t - 3)", "1/t", "exp(1000*t)", "abs(t - 2.5)", "sin(" * 50 + "t" + ")" * 50,
    "(" * 200 + "t" + ")" * 200, "-" * 300 + "t", "t" + "+t" * 3000, "2*t", "1/(1 - 0.1*t)",
    "t if t else 0", "t; import os", "\u00b2", "t\u00b2", "sin(t)(t)", "pi pi", "exp(exp(exp(t)))",
    "0*t", "1e-300*t", "tanh(1e308*t)",
]
HOSTILE_NAMES = ["../../x", "/abs/dir", "a*/b", "*/ int pwn; /*", "a b", "my-run", "\u540d\u524d", "", ".", "..",
                 "x" * 300, "a\nb", "con", "-rf", "a.b", "nul\x00l", "\u00e9t\u00e9"]
RAW_TEXTS = {
    "not_utf8": b"name: \xff\xfe\xfa\n",
    "latin1_comment": "# caf\u00e9\nname: x\n".encode("latin-1"),
    "deep_yaml_lists": ("a: " + "[" * 300 + "]" * 300 + "\n").encode(),
    "deep_yaml_maps": ("".join(f"{' ' * i}k{i}:\n" for i in range(300)) + " " * 300 + "v: 1\n").encode(),
    "yaml_bomb": (b"a: &a [1,1,1,1,1,1,1,1,1,1]\nb: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a,*a]\n"
                  b"c: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b,*b]\nd: &d [*c,*c,*c,*c,*c,*c,*c,*c,*c,*c]\n"
                  b"e: &e [*d,*d,*d,*d,*d,*d,*d,*d,*d,*d]\nregions: [*e,*e,*e,*e,*e,*e,*e,*e,*e,*e]\n"),
    "empty": b"",
    "only_comment": b"# nothing\n",
    "a_list": b"- 1\n- 2\n",
    "a_scalar": b"42\n",
    "tabs": b"name:\tx\n\tcontroller: 1\n",
    "duplicate_keys": b"name: a\nname: b\n",
    "binary_noise": bytes(range(256)),
    "bom": "\ufeffname: x\n".encode("utf-8"),
    "python_tag": b"name: !!python/object/apply:os.system ['echo pwned']\n",
}


def shipped_configs() -> dict[str, dict]:
    return {p.stem: yaml.safe_load(p.read_text()) for p in sorted(CONFIGS.glob("*.yaml"))}


def _paths(node, prefix=()):
    """Every (path, value) in a nested dict/list, containers included."""
    yield prefix, node
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _paths(value, prefix + (key,))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield from _paths(value, prefix + (i,))


def _get(node, path):
    for key in path:
        node = node[key]
    return node


def _set(node, path, value):
    _get(node, path[:-1])[path[-1]] = value


def _delete(node, path):
    parent = _get(node, path[:-1])
    del parent[path[-1]]


def _nest(value, depth: int):
    for _ in range(depth):
        value = [value]
    return value


def mutate(cfg: dict, rng: random.Random) -> tuple[dict, str]:
    """One random mutation of ``cfg`` (in place); returns the config and a description."""
    paths = [p for p, _ in _paths(cfg) if p]
    path = rng.choice(paths)
    at = At(path, ".".join(map(str, path)), _get(cfg, path))
    kind = rng.choice(list(MUTATIONS))
    return MUTATIONS[kind](cfg, rng, at)


@dataclass(frozen=True)
class At:
    """Where a mutation acts: the key path of a random node, as text, and the node's value."""

    path: tuple
    where: str
    value: object


def _extreme(cfg, rng, at):
    new = rng.choice(EXTREME_NUMBERS)
    _set(cfg, at.path, new)
    return cfg, f"{at.where} = {new!r}"


def _strange(cfg, rng, at):
    new = rng.choice(STRANGE_VALUES)
    _set(cfg, at.path, new)
    return cfg, f"{at.where} = {str(new)[:40]!r}"


def _expression(cfg, rng, at):
    """A hostile expression into reference.eta_o or .scaling (or at the node, for other shapes)."""
    ref = cfg.setdefault("reference", {})
    key = rng.choice(["eta_o", "scaling"])
    entries = ref.get(key) if isinstance(ref, dict) else None
    expr = rng.choice(HOSTILE_EXPRESSIONS)
    if isinstance(entries, list) and entries and not isinstance(entries[0], list):
        i = rng.randrange(len(entries))
        entries[i] = expr
        return cfg, f"reference.{key}[{i}] = {expr[:40]!r}"
    _set(cfg, at.path, expr)
    return cfg, f"{at.where} = {expr[:40]!r}"


def _length(cfg, rng, at):
    value = at.value
    if isinstance(value, list):
        if value and rng.random() < 0.5:
            value.pop(rng.randrange(len(value)))
        else:
            value.extend(copy.deepcopy(value[:1]) * rng.choice([1, 5]) if value else [1])
        return cfg, f"{at.where}: length now {len(value)}"
    _set(cfg, at.path, [value] * rng.choice([0, 2, 7]))
    return cfg, f"{at.where} = list of copies"


def _delete_node(cfg, rng, at):
    _delete(cfg, at.path)
    return cfg, f"del {at.where}"


def _unknown(cfg, rng, at):
    parent = _get(cfg, at.path[:-1])
    if isinstance(parent, dict):
        typo = str(at.path[-1])[:-1] + "_" if len(str(at.path[-1])) > 1 else "zz"
        parent[typo] = parent.pop(at.path[-1])
        return cfg, f"rename {at.where} -> {typo}"
    cfg["unknown_key"] = 1
    return cfg, "unknown top-level key"


def _nested(cfg, rng, at):
    depth = rng.choice([2, 50, 300])
    _set(cfg, at.path, _nest(at.value, depth))
    return cfg, f"{at.where} nested {depth} deep"


def _name(cfg, rng, at):
    new = rng.choice(HOSTILE_NAMES)
    cfg["name"] = new
    return cfg, f"name = {new[:40]!r}"


def _swap_type(cfg, rng, at):
    new = {"dict": [1, 2], "list": {"k": 1}, "str": 1.5, "int": "one", "float": [1.0], "bool": "yes"}.get(
        type(at.value).__name__, "x")
    _set(cfg, at.path, new)
    return cfg, f"{at.where}: type swapped to {type(new).__name__}"


def _key_unicode(cfg, rng, at):
    parent = _get(cfg, at.path[:-1])
    if isinstance(parent, dict):
        parent["\u00e9" + str(at.path[-1])] = parent.pop(at.path[-1])
        return cfg, f"unicode-renamed {at.where}"
    return cfg, "no-op"


def _simulation(cfg, rng, at):
    sim = cfg.setdefault("simulation", {})
    if not isinstance(sim, dict):
        return cfg, "no-op"
    key = rng.choice(["duration", "step", "output_step", "chunk", "rtol", "atol", "max_num_steps",
                      "integrator"])
    new = rng.choice([1e308, 1e-320, 1e-300, 1e300, 1e5, 0.0, -1.0, float("nan"), "fast", 3, 1e-7, True])
    sim[key] = new
    return cfg, f"simulation.{key} = {new!r}"


def _region_size(cfg, rng, at):
    regions = cfg.get("regions")
    if isinstance(regions, list) and regions and isinstance(regions[0], dict):
        r = regions[0]
        new = rng.choice([1.35e154, 1e200, 1e-200, 0.0, -0.3])
        for key in ("half_widths", "radius", "semi_axes"):
            if key in r:
                r[key] = [new] * len(r[key]) if isinstance(r[key], list) else new
                return cfg, f"regions[0].{key} = {new!r}"
        if "kp" in r:
            r["kp"] = new
            return cfg, f"regions[0].kp = {new!r}"
    return cfg, "no-op"


def _parameter(cfg, rng, at):
    vehicle = cfg.setdefault("vehicle", {})
    if not isinstance(vehicle, dict):
        return cfg, "no-op"
    params = vehicle.setdefault("parameters", {})
    if not isinstance(params, dict):
        return cfg, "no-op"
    key, new = rng.choice([("m_t", 100.0), ("m", -5.0), ("m", 0.0), ("I_x", -1.0), ("m", "heavy"),
                           ("m", True), ("m", 1e308), ("W", float("nan"))])
    params[key] = new
    return cfg, f"vehicle.parameters.{key} = {new!r}"


def _empty_list(cfg, rng, at):
    key = rng.choice([("reference", "scaling"), ("adaptation", "parameters"), ("pipe", "center"),
                      ("regions",), ("controller", "Kv"), ("reference", "eta_o")])
    node = cfg
    for k in key[:-1]:
        if not isinstance(node, dict):
            return cfg, "no-op"
        node = node.setdefault(k, {})
    if isinstance(node, dict):
        node[key[-1]] = []
    return cfg, f"{'.'.join(key)} = []"


#: kind -> mutation(cfg, rng, At) -> (cfg, description); the order is part of a seed's cases
MUTATIONS = {
    "extreme": _extreme, "strange": _strange, "expression": _expression, "length": _length,
    "delete": _delete_node, "unknown": _unknown, "nest": _nested, "name": _name, "swap_type": _swap_type,
    "key_unicode": _key_unicode, "simulation": _simulation, "region_size": _region_size,
    "parameter": _parameter, "empty_list": _empty_list,
}


@dataclass
class Case:
    index: int
    base: str
    description: str
    text: bytes
    run: bool = False


def generate_cases(n: int, seed: int, run_fraction: float = 0.1) -> list[Case]:
    """``n`` cases from ``seed``: raw-text cases first, then 1-3 mutations of a shipped config."""
    rng = random.Random(seed)
    configs = shipped_configs()
    cases = []
    for name, raw in RAW_TEXTS.items():
        if len(cases) < n:
            cases.append(Case(len(cases), "-", f"raw: {name}", raw))
    names = sorted(configs)
    while len(cases) < n:
        base = names[len(cases) % len(names)]
        cfg = copy.deepcopy(configs[base])
        descriptions = []
        for _ in range(rng.choice([1, 1, 1, 2, 3])):
            try:
                cfg, what = mutate(cfg, rng)
            except (KeyError, IndexError, TypeError):
                what = "no-op"
            descriptions.append(what)
        try:
            text = yaml.safe_dump(cfg, allow_unicode=True, sort_keys=False).encode("utf-8", "surrogatepass")
        except (yaml.YAMLError, RecursionError, UnicodeEncodeError) as exc:
            text = repr(exc).encode()
        cases.append(Case(len(cases), base, "; ".join(descriptions), text, run=rng.random() < run_fraction))
    return cases


# ----------------------------------------------------------------------------- running
@dataclass
class Outcome:
    case: Case
    command: str
    exit: int | None
    stderr: str
    problem: str = ""     # empty: the case passed
    seconds: float = 0.0
    extra: dict = field(default_factory=dict)


class _Timeout(Exception):
    pass


def _alarm(signum, frame):
    raise _Timeout()


def _call_cli(argv: list[str], timeout: float) -> tuple[int | None, str, str]:
    """(exit status, stderr, traceback or '') of ``regiontrack argv`` in process."""
    from regiontrack.cli import main

    err, out = io.StringIO(), io.StringIO()
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, timeout)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            code = main(argv)
        return code, err.getvalue(), ""
    except SystemExit as exc:
        return (exc.code if isinstance(exc.code, int) else 2), err.getvalue(), ""
    except _Timeout:
        return None, err.getvalue(), f"timed out after {timeout:g} s"
    except BaseException:   # noqa: BLE001 - a traceback is exactly what we look for
        return None, err.getvalue(), traceback.format_exc(limit=6)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _judge(command: str, code, stderr: str, tb: str, out_dir: Path | None) -> str:
    if tb:
        return "traceback: " + tb.strip().splitlines()[-1][:200]
    if "Traceback (most recent call last)" in stderr:
        return "traceback printed: " + stderr.strip().splitlines()[-1][:200]
    if code not in DOCUMENTED_EXITS:
        return f"undocumented exit status {code!r}"
    if code == 2 and not stderr.startswith("error:"):
        return f"exit 2 without an 'error:' line: {stderr[:200]!r}"
    if command == "run" and code in (1, 130):
        try:
            import numpy as np

            with np.load(out_dir / "results.npz") as data:
                status = str(data["status"])
                len(data["t"])
        except Exception as exc:   # noqa: BLE001
            return f"exit {code} without a loadable results.npz: {exc}"
        if status == "completed":
            return f"exit {code} but results.npz says completed"
    return ""


def run_case(case: Case, workdir: Path, *, allow_run: bool, run_duration: float, timeout: float) -> list[Outcome]:
    path = workdir / f"case{case.index}.yaml"
    path.write_bytes(case.text)
    outcomes = []
    start = time.perf_counter()
    code, err, tb = _call_cli(["validate", str(path)], timeout)
    outcomes.append(Outcome(case, "validate", code, err, _judge("validate", code, err, tb, None),
                            time.perf_counter() - start))
    if code == 0 and case.run and allow_run:
        cfg = yaml.safe_load(case.text)
        sim = cfg["simulation"]
        output_step = float(sim.get("output_step", 0.01))
        if float(sim["duration"]) > run_duration:
            sim["duration"] = max(output_step, round(run_duration / output_step) * output_step)
        path.write_text(yaml.safe_dump(cfg, sort_keys=False))
        out = workdir / f"out{case.index}"
        start = time.perf_counter()
        code, err, tb = _call_cli(["run", str(path), "--out", str(out), "--quiet"], timeout)
        if code == 2 and err.startswith("error:"):
            pass   # e.g. the cut duration is not a whole number of steps: still a clean refusal
        outcomes.append(Outcome(case, "run", code, err, _judge("run", code, err, tb, out),
                                time.perf_counter() - start))
    return outcomes


def campaign(n: int, seed: int, *, allow_run: bool = True, run_fraction: float = 0.1, run_duration: float = 1.0,
             timeout: float = 120.0, keep: Path | None = None, progress: bool = True) -> list[Outcome]:
    cases = generate_cases(n, seed, run_fraction)
    outcomes = []
    with tempfile.TemporaryDirectory(prefix="rt-fuzz-") as tmp:
        for i, case in enumerate(cases):
            outcomes += run_case(case, Path(tmp), allow_run=allow_run, run_duration=run_duration, timeout=timeout)
            if progress and (i + 1) % 100 == 0:
                bad = sum(1 for o in outcomes if o.problem)
                print(f"  {i + 1}/{n} cases, {bad} problems", file=sys.stderr, flush=True)
    if keep is not None:
        keep.mkdir(parents=True, exist_ok=True)
        for o in outcomes:
            if o.problem:
                (keep / f"case{o.case.index}.yaml").write_bytes(o.case.text)
    return outcomes


def summarize(outcomes: list[Outcome]) -> dict:
    by_exit = collections.Counter((o.command, o.exit) for o in outcomes)
    first_lines = collections.Counter()
    for o in outcomes:
        if o.exit == 2 and o.stderr:
            lines = o.stderr.strip().splitlines()
            first_lines[(lines[1] if len(lines) > 1 else lines[0]).strip().split(":")[0][:60]] += 1
    return {
        "cases": len({o.case.index for o in outcomes}),
        "commands": len(outcomes),
        "outcomes": {f"{cmd} exit {code}": count for (cmd, code), count in sorted(by_exit.items(), key=str)},
        "problems": [{"case": o.case.index, "base": o.case.base, "mutation": o.case.description[:200],
                      "command": o.command, "exit": o.exit, "problem": o.problem} for o in outcomes if o.problem],
        "median_seconds": sorted(o.seconds for o in outcomes)[len(outcomes) // 2] if outcomes else math.nan,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", type=int, default=3000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--no-run", action="store_true", help="validate only (no simulations)")
    parser.add_argument("--run-fraction", type=float, default=0.1, help="share of cases also run when valid")
    parser.add_argument("--run-duration", type=float, default=1.0, help="s of simulated time per run")
    parser.add_argument("--timeout", type=float, default=120.0, help="s per command")
    parser.add_argument("--keep", type=Path, help="write failing cases' YAML here")
    parser.add_argument("--json", type=Path, help="write the summary as JSON here")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    outcomes = campaign(args.cases, args.seed, allow_run=not args.no_run, run_fraction=args.run_fraction,
                        run_duration=args.run_duration, timeout=args.timeout, keep=args.keep)
    summary = summarize(outcomes)
    summary["wall_seconds"] = time.perf_counter() - start
    print(f"{summary['cases']} cases, {summary['commands']} commands in {summary['wall_seconds']:.0f} s")
    for key, count in summary["outcomes"].items():
        print(f"  {key:24s} {count}")
    print(f"problems: {len(summary['problems'])}")
    for p in summary["problems"][:50]:
        print(f"  case {p['case']} ({p['base']}: {p['mutation'][:80]}) {p['command']}: {p['problem']}")
    if args.json:
        args.json.write_text(json.dumps(summary, indent=2, default=str))
    return 1 if summary["problems"] else 0


if __name__ == "__main__":
    sys.exit(main())
