#!/usr/bin/env bash
# Install everything and run the main demo: CENTAURO's whole-body stack, headless.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh sim
.venv/bin/cartesio run stacks/centauro.yaml --duration 5
