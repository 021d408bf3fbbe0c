#!/usr/bin/env bash
# The package as a library user gets it: build the wheel, install it into a fresh virtual environment outside the
# checkout, and run from an empty folder there: doctor, the cabinet and robot lists, a smoke train-rl and eval.
#   scripts/wheel_check.sh        (CI runs it after the tests; WORK=path keeps the folder it uses)
set -euo pipefail
cd "$(dirname "$0")/.."
REPO=$(pwd)
PY=${PYTHON:-python3}
WORK=${WORK:-$(mktemp -d)}
say() { printf '[wheel] %s\n' "$*"; }

say "building the wheel in $WORK/dist"
rm -rf "$WORK/dist" && mkdir -p "$WORK/dist"
"$PY" -m pip wheel -q --no-deps --no-build-isolation -w "$WORK/dist" "$REPO" 2>/dev/null \
  || "$PY" -m pip wheel -q --no-deps -w "$WORK/dist" "$REPO"
wheel=$(ls "$WORK"/dist/decoup-*.whl)
"$PY" - "$wheel" <<'PY' || exit 1
import sys, zipfile
names = set(zipfile.ZipFile(sys.argv[1]).namelist())
missing = [m for m in ("decoup/conf/config.yaml", "decoup/conf/robot/mobile_panda.yaml",
                       "decoup/conf/experiment/default.yaml", "decoup/data/cabinets/default.json") if m not in names]
if missing:
    sys.exit(f"[wheel] error: {', '.join(missing)} not in {sys.argv[1]}")
PY

say "installing it into a fresh virtual environment ($WORK/venv)"
rm -rf "$WORK/venv"
"$PY" -m venv "$WORK/venv"
VPY="$WORK/venv/bin/python"
"$VPY" -m pip install -q --upgrade pip
# the CPU build of torch, as scripts/setup.sh takes it (plain 'torch' would pull a CUDA build)
"$VPY" -m pip install -q 'torch==2.13.0' \
  || "$VPY" -m pip install -q 'torch>=2.11' --index-url https://download.pytorch.org/whl/cpu
"$VPY" -m pip install -q "$wheel"

mkdir -p "$WORK/run" && cd "$WORK/run"  # outside the checkout: nothing of it on the path
where=$("$VPY" -c 'import decoup, pathlib; print(pathlib.Path(decoup.__file__).parent)')
case "$where" in "$REPO"*) say "error: decoup imports from the checkout ($where)"; exit 1 ;; esac
say "decoup from $where"
D="$WORK/venv/bin/decoup"
"$D" doctor
"$D" cabinets list > /dev/null
"$D" robots list > /dev/null
SMOKE=(preset=smoke sim.max_episode_steps=20 outputs_dir=out)  # seconds, as the suite's smoke runs
"$D" train-rl "${SMOKE[@]}" rl.workers=1
"$D" eval "${SMOKE[@]}"
say "ok: the wheel runs outside the checkout"
