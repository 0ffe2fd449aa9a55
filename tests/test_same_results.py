"""benchmarks/same_results.py: two run directories are the same results only to the last written digit, wall-clock
fields aside."""

import json
from pathlib import Path

import pytest

SUMMARY = {"steps": 12, "time_s": 0.6, "confinement": {"lateral_pressure_ratio": 0.8312}, "figures": ["a.png"],
           "wall_time_s": 3.2, "timings": {"step": {"solve_s": 1.0}}}
TABLE = "time_s,dt_s\n0.1,0.001\n0.2,0.001\n"


def _run(directory: Path, summary: dict, table: str) -> Path:
    directory.mkdir()
    (directory / "summary.json").write_text(json.dumps(summary))
    (directory / "timeseries.csv").write_text(table)
    return directory


@pytest.mark.serial
def test_wall_clock_fields_differ_and_the_runs_are_the_same(tmp_path, same_results):
    before = _run(tmp_path / "before", SUMMARY, TABLE)
    after = _run(tmp_path / "after", {**SUMMARY, "wall_time_s": 9.9, "timings": {}}, TABLE)
    assert same_results.differences(before, after) == []
    assert same_results.main([str(before), str(after)]) == 0


@pytest.mark.serial
def test_a_last_digit_a_missing_key_or_a_row_is_a_difference(tmp_path, same_results):
    before = _run(tmp_path / "before", SUMMARY, TABLE)
    changed = {**SUMMARY, "confinement": {"lateral_pressure_ratio": 0.8313}}
    del changed["steps"]
    after = _run(tmp_path / "after", changed, TABLE.replace("0.2,0.001", "0.2,0.0011") + "0.3,0.001\n")
    found = same_results.differences(before, after)
    assert "confinement.lateral_pressure_ratio: 0.8312 != 0.8313" in found
    assert "steps: only in before" in found
    assert "timeseries.csv: 3 rows before, 4 after" in found
    assert any(line.startswith("timeseries.csv line 3:") for line in found)
    assert same_results.main([str(before), str(after)]) == 1
