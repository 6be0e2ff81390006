#!/usr/bin/env bash
# Install everything and run the main demo, headless: CENTAURO picks a 4 kg box from the
# ground in MuJoCo, turns 90 degrees on its wheels carrying it, and puts it down. Prints a
# summary and where the recording (rosbag2) and the video are.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh sim
mkdir -p out
.venv/bin/cartesio behave behaviors/pick_box.py --video out/pick_box.mp4   # records to bags/pick_box-<time>
