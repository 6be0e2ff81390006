#!/usr/bin/env bash
# Create .venv (if missing) and install cartesio with the pinned dependency versions.
#   scripts/setup.sh [extras]      extras default: sim  (e.g. "sim,dev,bench,web,ros")
set -euo pipefail
cd "$(dirname "$0")/.."
extras="${1:-sim}"
python="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  "$python" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
# "ros" is not a pip extra: ROS 2 wheels and the project's interfaces come from setup_ros.sh.
pip_extras="$(echo ",$extras," | sed 's/,ros,/,/g; s/^,//; s/,$//')"
.venv/bin/python -m pip install --quiet -c constraints.txt -e ".[${pip_extras}]"
case ",$extras," in *,ros,*) scripts/setup_ros.sh;; esac
# System packages: OSMesa for offscreen MuJoCo rendering on a headless machine; with the
# "web" extra, Debian's Chromium for the web page's browser test (no browser download).
apt_packages=""
ldconfig -p | grep -q libOSMesa || apt_packages="libosmesa6"
case ",$extras," in *,web,*) command -v chromium >/dev/null || apt_packages="$apt_packages chromium";; esac
if [ -n "$apt_packages" ]; then
  if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null; then
    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $apt_packages >/dev/null) \
      || echo "warning: could not install $apt_packages: the tests needing them will be skipped" >&2
  else
    echo "note: install $apt_packages for offscreen rendering / browser tests" >&2
  fi
fi
