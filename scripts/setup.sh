#!/usr/bin/env bash
# Create .venv (if missing) and install cartesio with the pinned dependency versions.
#   scripts/setup.sh [extras]      extras default: sim  (e.g. "sim,dev,bench")
set -euo pipefail
cd "$(dirname "$0")/.."
extras="${1:-sim}"
python="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  "$python" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -c constraints.txt -e ".[${extras}]"
# Offscreen rendering (MuJoCo snapshots and videos) needs OSMesa on a headless machine.
if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null && ! ldconfig -p | grep -q libOSMesa; then
  (apt-get update -qq && apt-get install -y -qq libosmesa6 >/dev/null) \
    || echo "warning: could not install libosmesa6: offscreen rendering tests will be skipped" >&2
fi
