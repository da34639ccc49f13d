"""``soarbench optimal --attack``: global searches flown against shipped references, through the command line."""

from __future__ import annotations

import subprocess
import sys

from soarbench.suites import load_suite
from tests.optimal.test_search import SUITE, planted_file


def soarbench(*args: str, cwd) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "soarbench.cli", "optimal", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=900)


def test_attack_finds_a_planted_weak_reference_and_exits_1(tmp_path):
    suite = tmp_path / "suite.toml"
    suite.write_text(SUITE)
    scenario = load_suite(suite).entries[0].scenario
    shipped = planted_file(tmp_path / "references.json", scenario)  # wings level: any climb beats it
    run = soarbench("--suite", str(suite), "--attack", "--budget", "200",
                    "--shipped", str(tmp_path / "references.json"), cwd=tmp_path)
    assert run.returncode == 1, run.stderr
    assert "REFERENCE BEATEN" in run.stdout and "bell-short" in run.stdout
    # the attack's default seed is 1, not the solver's own search seed 0
    assert "1 of 1 references beaten (budget 200 flights per family, search seed 1)" in run.stdout
    assert f"{shipped:.1f}" in run.stdout
    assert not (tmp_path / "results").exists()  # an attack stores nothing


def test_attack_bad_budget_is_one_line_exit_2(tmp_path):
    for budget, words in (("0", "--budget must be an integer >= 1"), ("99999999999", "at most")):
        run = soarbench("--suite", "paper-t2", "--attack", "--budget", budget, cwd=tmp_path)
        lines = [line for line in run.stderr.splitlines() if line.strip()]
        assert run.returncode == 2 and len(lines) == 1 and words in lines[0], run.stderr
