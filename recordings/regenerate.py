"""Regenerate the golden recordings of the shipped demos (kinematic backend, 1 kHz).

Run from the repository root after a deliberate change of the controller's behaviour or of
the recording format:  .venv/bin/python recordings/regenerate.py [name ...]
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

from cartesio_cli.record import attach_recorder
from cartesio_cli.session import Session

ROOT = Path(__file__).resolve().parents[1]
#: demo -> seconds recorded (each bag stays under 5 MB)
GOLDENS = {"centauro": 2.3, "g1": 3.0, "panda": 3.0}


def regenerate(name: str) -> Path:
    """Record ``stacks/<name>.yaml`` into ``recordings/<name>``."""
    out = ROOT / "recordings" / name
    shutil.rmtree(out, ignore_errors=True)
    session = Session.build(ROOT / "stacks" / f"{name}.yaml")
    recorder = attach_recorder(session, out)
    session.run(GOLDENS[name])
    stats = recorder.stats
    assert stats is not None and stats.dropped == 0, stats
    size = sum(p.stat().st_size for p in out.iterdir())
    name_ = out.relative_to(ROOT)
    print(f"{name_}: {stats.rows} ticks, {stats.messages} messages, {size / 1e6:.2f} MB")
    return out


if __name__ == "__main__":
    for demo in sys.argv[1:] or list(GOLDENS):
        regenerate(demo)
