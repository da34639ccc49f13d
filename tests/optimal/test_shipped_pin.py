"""Issue 31, item 5: shipped references are authentic.

The package's file is pinned by a sha256 in the code; a user's ``--shipped FILE`` is re-flown and each record it
gives says it came from a user-supplied file; a user file's solver failures are not trusted (one warning line).
"""

from __future__ import annotations

import hashlib
import math
import shutil
import subprocess

import numpy as np
import pytest

import soarbench.optimal.shipped as shipped
from soarbench.harness.store import ResultStore
from soarbench.model.airframe import MODEL_VERSION
from soarbench.optimal.references import reference_version
from soarbench.suites import load_suite
from tests.harness.test_store_checks import TINY_SUITE
from tests.test_readme import installed_soarbench


def test_the_pinned_sha256_is_the_package_file():
    assert hashlib.sha256(shipped.SHIPPED_FILE.read_bytes()).hexdigest() == shipped.SHIPPED_SHA256


def test_a_changed_package_file_is_refused(tmp_path, monkeypatch):
    forged = tmp_path / "references.json"
    shutil.copy(shipped.SHIPPED_FILE, forged)
    forged.write_text(forged.read_text().replace('"verify_tolerance": 0.001', '"verify_tolerance": 0.5'))
    monkeypatch.setattr(shipped, "SHIPPED_FILE", forged)  # as if it were the package's
    with pytest.raises(ValueError, match="do not match the sha256 pinned"):
        shipped.load_entries(forged)


def test_the_exporter_pins_what_it_writes(tmp_path, monkeypatch):
    module = tmp_path / "shipped_copy.py"
    module.write_text(shipped.SHIPPED_FILE.parent.parent.joinpath("shipped.py").read_text())
    target = tmp_path / "references.json"
    real_pin = shipped.pin
    monkeypatch.setattr(shipped, "SHIPPED_FILE", target)  # as if it were the package's file
    monkeypatch.setattr(shipped, "pin", lambda digest: real_pin(digest, module))
    shipped.write_entries(target, [])
    digest = hashlib.sha256(target.read_bytes()).hexdigest()
    assert f'SHIPPED_SHA256 = "{digest}"' in module.read_text() and digest != shipped.SHIPPED_SHA256
    shipped.write_entries(tmp_path / "elsewhere.json", [])  # a file that is not the package's pins nothing
    assert f'SHIPPED_SHA256 = "{digest}"' in module.read_text()


def _forged_file(tmp_path, with_failure: bool):
    """A consistent forgery: constant 30 deg bank commands and the energy they really fly to."""
    suite_file = tmp_path / "tiny.toml"
    suite_file.write_text(TINY_SUITE)
    scenarios = load_suite(str(suite_file)).scenarios
    commands = np.tile([[0.0], [math.radians(30.0)]], (1, scenarios[0].steps))
    flown, inside, _ = shipped._fly_interface(scenarios[0], commands)
    assert inside
    common = {"reference": "optimal-interface", "seed": None, "fidelity": "sixdof",
              "reference_version": reference_version("optimal-interface"), "model_version": MODEL_VERSION,
              "optimal_version": "forged", "ipopt_iterations": 1, "starts_tried": 1, "starts_converged": 1,
              "nlp_energy_gain_J_per_kg": flown}
    entries = [{**common, "scenario_digest": scenarios[0].digest(), "scenario_name": scenarios[0].name,
                "status": "ok", "how": "IPOPT Solve_Succeeded", "energy_gain_J_per_kg": flown,
                "commands": commands.T.tolist()}]
    if with_failure:
        entries.append({**common, "scenario_digest": scenarios[1].digest(), "scenario_name": scenarios[1].name,
                        "status": "solver_failure", "how": "IPOPT Infeasible_Problem_Detected",
                        "energy_gain_J_per_kg": None, "nlp_energy_gain_J_per_kg": None})
    path = tmp_path / "forged.json"
    shipped.write_entries(path, entries)
    return suite_file, path, flown


@pytest.mark.slow
def test_a_user_file_is_reflown_and_every_record_says_user_supplied(tmp_path):
    suite_file, forged, flown = _forged_file(tmp_path, with_failure=True)
    store = tmp_path / "refs.sqlite"
    result = subprocess.run([installed_soarbench(), "optimal", "--suite", str(suite_file), "--reference",
                             "optimal-interface", "--scenario", "a,b", "--shipped", str(forged), "--shipped-only",
                             "--results", str(store)], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    warnings = [line for line in result.stderr.splitlines() if "solver_failure" in line]
    assert len(warnings) == 1 and warnings[0].startswith("warning:") and "not trusted" in warnings[0]
    assert "optimal-interface of tiny/b: not shipped, not solved" in result.stdout  # the failure was not taken
    with ResultStore(store, readonly=True) as reader:
        records = [r for r in reader.records() if r.controller == "optimal-interface"]
    assert [r.scenario_name for r in records] == ["a"]
    assert shipped.USER_SUPPLIED in records[0].message and "forged.json" in records[0].message
    assert records[0].metrics["energy_gain_J_per_kg"] == pytest.approx(flown, abs=1e-6)
    report = subprocess.run([installed_soarbench(), "report", str(store), "--out", str(tmp_path / "report")],
                            capture_output=True, text=True, timeout=600)
    assert report.returncode == 0, report.stderr
    text = (tmp_path / "report" / "report.md").read_text()
    assert "references from a user-supplied references file (re-flown, not the package's pinned file): 1" in text
