"""Golden recordings of the shipped demos replay within the tolerances of docs/recording.md.

On this machine's BLAS kernels in-process, and under the kernels of other CPUs
(``OPENBLAS_CORETYPE``) in subprocesses: the same tolerances must hold on any x86-64 CPU.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT

from cartesio_cli.record.bag import is_finished, recording_metadata
from cartesio_cli.record.diff import diff_bags
from cartesio_cli.replay import replay

GOLDEN = ROOT / "recordings"
NAMES = ("centauro", "g1", "panda")
#: OpenBLAS kernel sets of older and newer x86-64 CPUs (SSE3, AVX, AVX2).
KERNELS = ("Prescott", "Sandybridge", "Haswell")

# Replays every golden bag under the kernels the environment selects; prints JSON.
REPLAY_ALL = """
import json, sys
from pathlib import Path
from threadpoolctl import threadpool_info
from cartesio_cli.record.diff import diff_bags
from cartesio_cli.replay import replay

out = Path(sys.argv[1])
results = {"kernels": sorted({str(i.get("architecture")) for i in threadpool_info()})}
for name in sys.argv[2:]:
    golden = Path("recordings") / name
    report = diff_bags(golden, replay(golden, out / name).path)
    results[name] = [(t.topic, t.first_time, t.first_field, t.max_abs) for t in report.failures]
print(json.dumps(results))
"""


def _failures(report: object) -> list[tuple[str, float | None, str, float]]:
    return [(t.topic, t.first_time, t.first_field, t.max_abs) for t in report.failures]  # type: ignore[attr-defined]


@pytest.mark.parametrize("name", NAMES)
def test_golden_recording_replays_within_tolerance(name: str, tmp_path: Path) -> None:
    golden = GOLDEN / name
    assert is_finished(golden)
    assert sum(p.stat().st_size for p in golden.iterdir()) < 5_000_000
    meta = recording_metadata(golden)
    assert meta["stack"]["repo_path"] == f"stacks/{name}.yaml" and meta["backend"] == "kinematic"
    # The goldens record today's shipped files (a replay would use the recorded texts).
    for entry in (meta["stack"], meta["robot"]):
        assert entry["text"] == (ROOT / entry["repo_path"]).read_text(), (
            f"{entry['repo_path']} changed since recordings/{name} was made: "
            f"run recordings/regenerate.py {name}"
        )
    result = replay(golden, tmp_path / name)
    report = diff_bags(golden, result.path)  # the per-quantity tolerances of `cartesio diff`
    assert report.ok, f"{name}: replay differs from the golden recording: {_failures(report)}"
    assert not report.metadata_changes, (
        f"{name}: regenerate the golden bag ({report.metadata_changes})"
    )
    assert len(report.topics) >= 8 and all(t.compared > 0 for t in report.topics if t.count_a)


def test_golden_recordings_replay_under_other_cpus_kernels(tmp_path: Path) -> None:
    preset = os.environ.get("OPENBLAS_CORETYPE")
    if preset:
        pytest.skip(
            f"OPENBLAS_CORETYPE={preset} is set on this machine: left as it is, "
            "the other kernels are not tried"
        )
    runs = {}
    for kernel in KERNELS:
        env = {**os.environ, "OPENBLAS_CORETYPE": kernel}
        runs[kernel] = subprocess.Popen(
            [sys.executable, "-c", REPLAY_ALL, str(tmp_path / kernel), *NAMES],
            cwd=ROOT,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
    failures = {}
    for kernel, run in runs.items():
        out, err = run.communicate(timeout=600)
        assert run.returncode == 0, f"{kernel}: {err[-2000:]}"
        result = json.loads(out.strip().splitlines()[-1])
        assert result.pop("kernels") != [], f"{kernel}: no BLAS found"
        failures.update({f"{kernel}/{name}": bad for name, bad in result.items() if bad})
    assert not failures, f"replays beyond tolerance under other kernels: {failures}"
