#!/usr/bin/env bash
# Every command the README shows, verbatim, from the root of a fresh clone, as CI would run them:
# `make demo`, each command of the README's sh blocks (and of the plain blocks of regiontrack
# commands) through bash, the Python snippets, then `make test`. Uncapped and with every figure
# (tests/test_readme.py is the fast variant inside the suite).
#
#   bash scripts/readme_verbatim.sh [REPO] [LOG]     # REPO: a path or URL to clone (default: this repository)
#
# Writes the log to LOG (default: readme_verbatim.log in the current folder) and exits non-zero if a
# command failed. `[--quick]` in the README marks an optional flag: the benchmarks run with --quick.
# `regiontrack validate my.yaml` validates a my.yaml the script writes (the tuned cube with two
# problems): it must exit 2 and name both.  Takes ~20-40 minutes (the sweeps: 2,000 runs).
set -uo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
repo="${1:-$here}"
log="$(realpath -m "${2:-readme_verbatim.log}")"
work="$(mktemp -d -t rt-readme-XXXXXX)"
trap 'rm -rf "$work"' EXIT
: > "$log"
say() { echo "$*" | tee -a "$log"; }
failures=0
step() {   # step EXPECTED_STATUS COMMAND
    local expected="$1"; shift
    local start=$SECONDS
    bash -c "$1" >> "$log" 2>&1
    local status=$?
    if [ "$status" -eq "$expected" ]; then
        say "ok   ($((SECONDS - start)) s, exit $status) $1"
    else
        say "FAIL ($((SECONDS - start)) s, exit $status, expected $expected) $1"
        failures=$((failures + 1))
    fi
}

git clone --quiet "$repo" "$work/clone" || { say "cannot clone $repo"; exit 2; }
cd "$work/clone"
say "fresh clone of $repo at $(git rev-parse --short HEAD) in $work/clone"
step 0 "make demo"
export PATH="$PWD/.venv/bin:$PATH"
python - <<'EOF'
import yaml
cfg = yaml.safe_load(open("configs/cube.yaml"))
cfg["controller"]["alpha"] = -1.0
cfg["simulation"]["step"] = "fast"
yaml.safe_dump(cfg, open("my.yaml", "w"))
EOF
mapfile -t commands < <(python scripts/readme_commands.py README.md)
for command in "${commands[@]}"; do
    case "$command" in
        "make demo"|"make test") continue ;;   # first and last
        "regiontrack validate my.yaml")
            step 2 "$command"
            grep -q "controller.alpha: " "$log" && grep -q "simulation.step: " "$log" \
                || { say "FAIL validate my.yaml did not name both problems"; failures=$((failures + 1)); } ;;
        *) step 0 "${command//\[--quick\]/--quick}" ;;
    esac
done
# the Python snippets: the first as written; the runtime-parameters one on the tuned cube with the
# README's YAML block above it applied
cat > "$work/snippets.py" <<'EOF'
import sys, yaml
sys.path.insert(0, "scripts")
from readme_commands import python_snippets
readme = open("README.md").read()
first, parametric = python_snippets(readme)
namespace = {}
exec(compile(first, "README.md (python)", "exec"), namespace)
print("snippet 1: results", namespace["results"].status, "to t =", namespace["results"].t[-1])
block = yaml.safe_load(readme.split("```yaml\n", 1)[1].split("```", 1)[0])
cfg = yaml.safe_load(open("configs/cube.yaml"))
del cfg["reference"]["eta_o"]
cfg["reference"].update(block["reference"])
cfg["parameters"] = block["parameters"]
namespace["cfg"] = cfg
exec(compile(parametric, "README.md (python, parameters)", "exec"), namespace)
print("snippet 2: results", namespace["results"].status)
EOF
step 0 "python $work/snippets.py"
step 0 "make test"
say "$failures failed; log: $log"
[ "$failures" -eq 0 ]
