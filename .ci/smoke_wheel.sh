#!/usr/bin/env bash
# Builds a wheel of the checkout REPO, installs it (not editable, with the robots and mujoco extras) into a
# fresh venv outside the checkout and runs the installed package from outside the checkout:
# every module imports, a paper run, a packaged own-arm example, the drive's help.
set -euo pipefail
repo=${1:?usage: smoke_wheel.sh REPO}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$repo/.venv/bin/python" -m pip wheel "$repo" --no-deps --no-build-isolation --quiet -w "$work/dist"
python3 -m venv "$work/venv"
"$work/venv/bin/python" -m pip install --quiet --upgrade pip
wheel=$(ls "$work"/dist/safl-*.whl)
"$work/venv/bin/python" -m pip install --quiet "${wheel}[robots,mujoco]"
cd "$work"
"$work/venv/bin/python" - <<'PY'
import importlib, pkgutil, safl
names = set()
for pkg in ("safl", "safl.systems", "safl.models", "safl.analysis"):
    module = importlib.import_module(pkg)
    assert "site-packages" in module.__file__, module.__file__  # the wheel, not the checkout
    names |= {m.name for m in pkgutil.walk_packages(module.__path__, pkg + ".")}
for name in sorted(names):
    importlib.import_module(name)
print(f"wheel smoke: imported {len(names)} modules from {safl.__file__}")
PY
"$work/venv/bin/safl" simulate --scenario known-jacobian --duration 1 --json --no-plots --out "$work/run" > "$work/run.json"
"$work/venv/bin/python" -c "import json,sys; m=json.load(open(sys.argv[1])); assert m['int_e2'] > 0, m; print('wheel smoke: simulate ok, int_e2 =', m['int_e2'])" "$work/run.json"
example=$("$work/venv/bin/python" -c "from safl.models.scenarios.catalog import own_arm_example_path; print(own_arm_example_path('xarm7'))")
"$work/venv/bin/safl" simulate --config "$example" --duration 0.5 --json --no-plots --out "$work/arm" > "$work/arm.json"
echo "wheel smoke: own-arm example $example ok"
"$work/venv/bin/safl" show-config --config own-arm:z1 > /dev/null
echo "wheel smoke: --config own-arm:z1 ok"
"$work/venv/bin/safl" drive --help > /dev/null
echo "wheel smoke: passed"
