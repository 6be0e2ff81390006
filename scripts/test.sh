#!/usr/bin/env bash
# Install everything and run the checks: ruff (lint + format), mypy, the import contracts
# (lint-imports, see [tool.importlinter] in pyproject.toml), then the test suite.
#   scripts/test.sh [pytest args]     e.g. scripts/test.sh -m "not slow"
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh sim,dev,bench,web,ros
export MUJOCO_GL="${MUJOCO_GL:-osmesa}"
.venv/bin/ruff check cartesio_cli tests bench
.venv/bin/ruff format --check cartesio_cli tests bench
.venv/bin/mypy cartesio_cli
.venv/bin/lint-imports
.venv/bin/python -m pytest -q -rs "$@"   # -rs: say why a test was skipped
