#!/usr/bin/env bash
# The peers' venvs for bench/bench_torque.py, from the package index only (binary wheels,
# never a source build): bench/.venvs/tsid and bench/.venvs/placo. Idempotent: a venv that
# already imports its peer is left as it is (pass --force to make it again).
#
#   bench/peers/setup.sh [--force] [tsid] [placo]      (both when none is named)
#
# Neither peer can share the project's venv (pin >= 4.1):
# * tsid 1.10.0 needs pin 4.0.0 (built against it: with pin 4.1 it aborts in RobotWrapper),
#   and its libtsid wheels on PyPI are tagged cp313/cp314 only although they hold no Python
#   extension (just libtsid.so): pip on 3.11 would fall back to a long C++ source build. The
#   cp314 wheel is downloaded and retagged py3-none, then installed next to tsid==1.10.0 and
#   pin==4.0.0.
# * placo 0.10.2 pins pin==3.8.0 (and boost, urdfdom versions of its own).
# PYTHON (default python3.11) is the interpreter the venvs are made from.
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
VENVS="$(cd "$HERE/.." && pwd)/.venvs"
PYTHON="${PYTHON:-python3.11}"
TSID_VERSION=1.10.0
TSID_PIN=4.0.0
PLACO_VERSION=0.10.2
PLATFORM="manylinux_2_28_$(uname -m)"

force=0
peers=()
for arg in "$@"; do
    case "$arg" in
        --force) force=1 ;;
        tsid | placo) peers+=("$arg") ;;
        -h | --help) sed -n '2,15p' "$0"; exit 0 ;;
        *) echo "unknown argument: $arg (expected --force, tsid, placo)" >&2; exit 2 ;;
    esac
done
[ ${#peers[@]} -eq 0 ] && peers=(tsid placo)

works() {  # works VENV IMPORTS NAME==VERSION...: it imports them and has those versions
    local venv="$1" imports="$2"
    shift 2
    [ -x "$venv/bin/python" ] && "$venv/bin/python" -c "import $imports
import sys
from importlib.metadata import version
sys.exit(any(version(n) != v for n, v in (r.split('==') for r in sys.argv[1:])))" "$@" \
        >/dev/null 2>&1
}

versions() {  # versions VENV PACKAGE...: "name version" of each, as installed there
    local venv="$1"
    shift
    "$venv/bin/python" -c 'import sys; from importlib.metadata import version
print(", ".join(f"{p} {version(p)}" for p in sys.argv[1:]))' "$@"
}

fresh_venv() {  # fresh_venv DIR: a new venv with an up-to-date pip and wheel
    rm -rf "$1"
    "$PYTHON" -m venv "$1"
    "$1/bin/python" -m pip install --quiet --only-binary :all: --upgrade pip wheel
}

setup_tsid() {
    local venv="$VENVS/tsid" wheels="$VENVS/wheels"
    if [ "$force" -eq 0 ] && works "$venv" "pinocchio, tsid" "tsid==$TSID_VERSION" "pin==$TSID_PIN"; then
        echo "tsid: $venv already works, skipped"
        return
    fi
    echo "tsid: making $venv"
    fresh_venv "$venv"
    mkdir -p "$wheels"
    "$venv/bin/python" -m pip download --quiet --no-deps --only-binary :all: \
        --python-version 3.14 --platform "$PLATFORM" -d "$wheels" "libtsid==$TSID_VERSION"
    local original
    original="$(ls "$wheels"/libtsid-"$TSID_VERSION"-*-cp314-cp314-"$PLATFORM".whl | head -n 1)"
    # the retagged copy is written next to the original (py3-none-<platform>)
    rm -f "$wheels"/libtsid-"$TSID_VERSION"-*-py3-none-"$PLATFORM".whl
    "$venv/bin/python" -m wheel tags --python-tag py3 --abi-tag none "$original" >/dev/null
    local retagged
    retagged="$(ls "$wheels"/libtsid-"$TSID_VERSION"-*-py3-none-"$PLATFORM".whl | head -n 1)"
    "$venv/bin/python" -m pip install --quiet --only-binary :all: \
        "$retagged" "tsid==$TSID_VERSION" "pin==$TSID_PIN"
    works "$venv" "pinocchio, tsid" "tsid==$TSID_VERSION" "pin==$TSID_PIN" || { echo "tsid: the venv does not import tsid" >&2; exit 1; }
    echo "tsid: ready ($(versions "$venv" tsid pin))"
}

setup_placo() {
    local venv="$VENVS/placo"
    if [ "$force" -eq 0 ] && works "$venv" "placo" "placo==$PLACO_VERSION"; then
        echo "placo: $venv already works, skipped"
        return
    fi
    echo "placo: making $venv"
    fresh_venv "$venv"
    "$venv/bin/python" -m pip install --quiet --only-binary :all: "placo==$PLACO_VERSION"
    works "$venv" "placo" "placo==$PLACO_VERSION" || { echo "placo: the venv does not import placo" >&2; exit 1; }
    echo "placo: ready ($(versions "$venv" placo pin))"
}

command -v "$PYTHON" >/dev/null || { echo "no $PYTHON (set PYTHON=...)" >&2; exit 1; }
mkdir -p "$VENVS"
for peer in "${peers[@]}"; do
    "setup_$peer"
done
