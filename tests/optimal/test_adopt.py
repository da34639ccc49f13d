"""``python -m soarbench.optimal.adopt``: a search flight that beats a shipped interface reference becomes the entry."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from soarbench.optimal.shipped import load_entries, result_of
from soarbench.suites import load_suite
from tests.optimal.test_search import SUITE, planted_file


def run(module: str, *args: str, cwd) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, cwd=cwd, timeout=600)


@pytest.mark.slow
def test_a_beating_search_flight_is_adopted_refown_and_kept_once(tmp_path):
    (tmp_path / "suite.toml").write_text(SUITE)
    scenario = load_suite(tmp_path / "suite.toml").entries[0].scenario
    shipped = tmp_path / "references.json"
    weak = planted_file(shipped, scenario)
    attack = run("soarbench.optimal.attack", "--suite", str(tmp_path / "suite.toml"), "--budget", "200", "--shipped",
                 str(shipped), "--out", str(tmp_path / "found.json"), cwd=tmp_path)
    assert attack.returncode == 0, attack.stderr
    best = max(o["found"] for o in json.loads((tmp_path / "found.json").read_text())["outcomes"])
    adopted = run("soarbench.optimal.adopt", str(tmp_path / "found.json"), "--shipped", str(shipped), cwd=tmp_path)
    assert adopted.returncode == 0, adopted.stderr
    assert f"bell-short: {weak:.1f} -> {best:.1f} J/kg" in adopted.stdout
    (entry,) = load_entries(shipped).values()
    assert entry["energy_gain_J_per_kg"] == best and entry["how"].startswith("global search:")
    assert "planted: wings level" in entry["how"]  # what it beat stays in the record
    assert result_of(entry, scenario).energy_gain_J_per_kg == best  # it re-flies to its energy
    again = run("soarbench.optimal.adopt", str(tmp_path / "found.json"), "--shipped", str(shipped), cwd=tmp_path)
    assert again.returncode == 0 and again.stdout == ""  # nothing better to adopt the second time


def test_a_finding_that_does_not_fly_to_its_energy_is_refused_and_nothing_written(tmp_path):
    (tmp_path / "suite.toml").write_text(SUITE)
    scenario = load_suite(tmp_path / "suite.toml").entries[0].scenario
    shipped = tmp_path / "references.json"
    planted_file(shipped, scenario)
    before = shipped.read_bytes()
    attack = run("soarbench.optimal.attack", "--suite", str(tmp_path / "suite.toml"), "--budget", "200", "--shipped",
                 str(shipped), "--out", str(tmp_path / "found.json"), cwd=tmp_path)
    assert attack.returncode == 0, attack.stderr
    data = json.loads((tmp_path / "found.json").read_text())
    for outcome in data["outcomes"]:
        outcome["found"] += 50.0  # a forged energy
    (tmp_path / "forged.json").write_text(json.dumps(data))
    refused = run("soarbench.optimal.adopt", str(tmp_path / "forged.json"), "--shipped", str(shipped), cwd=tmp_path)
    lines = [line for line in refused.stderr.splitlines() if line.strip()]
    assert refused.returncode == 2 and len(lines) == 1 and "refused" in lines[0], refused.stderr
    assert shipped.read_bytes() == before
