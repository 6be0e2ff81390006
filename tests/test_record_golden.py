"""Golden recordings of the shipped demos: each replays identically (kinematic, 1e-9)."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import ROOT

from cartesio_cli.record.bag import is_finished, recording_metadata
from cartesio_cli.record.diff import diff_bags
from cartesio_cli.record.replay import replay

GOLDEN = ROOT / "recordings"


@pytest.mark.parametrize("name", ["centauro", "g1", "panda"])
def test_golden_recording_replays_within_1e_9(name: str, tmp_path: Path) -> None:
    golden = GOLDEN / name
    assert is_finished(golden)
    assert sum(p.stat().st_size for p in golden.iterdir()) < 5_000_000
    meta = recording_metadata(golden)
    assert meta["stack"]["repo_path"] == f"stacks/{name}.yaml" and meta["backend"] == "kinematic"
    result = replay(golden, tmp_path / name)
    report = diff_bags(golden, result.path, tol=1e-9)
    bad = [(t.topic, t.first_time, t.first_field, t.max_abs) for t in report.failures]
    assert report.ok, f"{name}: replay differs from the golden recording: {bad}"
    assert len(report.topics) >= 8 and all(t.compared > 0 for t in report.topics if t.count_a)
