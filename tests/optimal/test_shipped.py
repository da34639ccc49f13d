"""Shipped references (optimal/shipped.py): the file is a function of the solves, every entry is re-flown
before it is used, and a changed entry is refused with one line naming the scenario."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import pytest

from soarbench.harness.records import Status
from soarbench.harness.store import ResultStore
from soarbench.optimal.references import AIRFRAME, INTERFACE, run_references
from soarbench.optimal.shipped import SHIPPED_FILE, export_entries, load_entries, write_entries
from soarbench.suites import list_suites, load_suite
from tests.optimal.test_references import SHORT

SUITE = [("tiny", SHORT, [0, 1])]
SEARCH = 200  # flights per global search before IPOPT: enough to test the pipeline, quick


def _solve_and_export(folder, shipped=None):
    with ResultStore(folder / "r.sqlite") as store:
        # one interface start (the pilot-centring flight) keeps this quick; the airframe NLP needs both
        summary = run_references(SUITE, store, [INTERFACE], starts=1, shipped=shipped, search_budget=SEARCH)
        airframe = run_references(SUITE, store, [AIRFRAME], starts=2, shipped=shipped)
        summary = dataclasses.replace(summary, solved=summary.solved + airframe.solved,
                                      shipped=summary.shipped + airframe.shipped,
                                      refused=summary.refused + airframe.refused)
        records = store.records(with_trajectories=True)
    path = folder / "references.json"
    write_entries(path, export_entries(records, {SHORT.digest(): SHORT}))
    return summary, records, path


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    return _solve_and_export(tmp_path_factory.mktemp("first"))


@pytest.mark.xdist_group("short-references")
def test_solving_again_from_scratch_writes_the_same_bytes(solved, tmp_path):
    summary, records, path = solved
    assert summary.solved == 2 and summary.shipped == 0  # one solve per reference, for both seeds
    assert {(r.controller, r.seed, r.status) for r in records} == {
        (name, seed, Status.OK) for name in (INTERFACE, AIRFRAME) for seed in (0, 1)}
    _, _, again = _solve_and_export(tmp_path)
    assert again.read_bytes() == path.read_bytes()
    entries = json.loads(path.read_text())["entries"]
    assert [e["reference"] for e in entries] == [AIRFRAME, INTERFACE] and all(e["seed"] is None for e in entries)
    assert len(entries[1]["commands"]) == SHORT.steps
    # every flown reference says which version of each registered metric it holds, as an episode does
    from soarbench.harness.metrics import registered_metrics

    versions = {name: spec.version for name, spec in registered_metrics().items()}
    assert all(r.metrics_version == versions for r in records if r.controller in (INTERFACE, AIRFRAME))


@pytest.mark.xdist_group("short-references")
def test_a_run_takes_shipped_references_after_re_flying_them(solved, tmp_path):
    _, records, path = solved
    summary, shipped_records, round_trip = _solve_and_export(tmp_path, shipped=path)
    assert (summary.solved, summary.shipped, summary.refused) == (0, 2, ())
    assert round_trip.read_bytes() == path.read_bytes()  # a store filled from the file exports the file
    energy = {(r.controller, r.seed): r.metrics["energy_gain_J_per_kg"] for r in records}
    for r in shipped_records:
        assert r.metrics["energy_gain_J_per_kg"] == pytest.approx(energy[(r.controller, r.seed)], abs=1e-6)
        assert "shipped" in r.message


@pytest.mark.xdist_group("short-references")
def test_a_tampered_shipped_reference_is_refused_naming_the_scenario(solved, tmp_path):
    _, _, path = solved
    data = json.loads(path.read_text())
    interface = next(e for e in data["entries"] if e["reference"] == INTERFACE)
    interface["commands"][10][1] += 0.05  # one bank command changed by 3 degrees
    tampered = tmp_path / "tampered.json"
    tampered.write_text(json.dumps(data))
    with ResultStore(tmp_path / "r.sqlite") as store:
        summary = run_references(SUITE, store, [INTERFACE], shipped=tampered)
        assert not store.records()  # refused: nothing stored, nothing solved
    assert summary.shipped == 0 and summary.solved == 0 and len(summary.refused) == 1
    (line,) = summary.refused
    assert "\n" not in line and SHORT.name in line and SHORT.digest() in line and "refused" in line


def test_every_shipped_entry_is_of_a_built_in_scenario_and_this_model():
    from soarbench.model.airframe import MODEL_VERSION
    from soarbench.optimal.references import reference_version

    digests = {scenario.digest() for name in list_suites() for scenario in load_suite(name).scenarios}
    for key, entry in load_entries(SHIPPED_FILE).items():
        assert key.scenario_digest in digests, entry["scenario_name"]
        assert key.model_version == MODEL_VERSION and key.reference_version == reference_version(key.reference)
        assert (entry["energy_gain_J_per_kg"] is None) == (entry["status"] != Status.OK)


def test_a_failure_entry_of_the_package_is_stored_as_a_failure_without_solving(tmp_path):
    """The package's file is pinned, so its solver failures are taken as they are (a user's file's failures
    are solved instead: tests/optimal/test_shipped_pin.py)."""
    suite = load_suite("paper-t6")
    (scenario,) = suite.scenarios
    # the seeds whose airframe entry is a failure today (an --improve can turn one into a solved estimate)
    failed = sorted(key.seed for key, entry in load_entries(SHIPPED_FILE).items()
                    if key.scenario_digest == scenario.digest() and key.reference == AIRFRAME
                    and entry["status"] == Status.SOLVER_FAILURE)
    assert failed, "the shipped file has no paper-t6 airframe failure left to test with"
    with ResultStore(tmp_path / "r.sqlite") as store:
        summary = run_references([(suite.name, scenario, [failed[0]])], store, [AIRFRAME])
        records = store.records()
    assert (summary.shipped, summary.solved, summary.failures) == (1, 0, 1)
    assert {r.status for r in records} == {Status.SOLVER_FAILURE}
    assert all("Maximum_Iterations_Exceeded" in r.message and "shipped" in r.message for r in records)


SHORT_SUITE = """
[suite]
name = "tiny"

[[scenario]]
name = "short-round"
x = -40.0
y = -10.0
h = 100.0
horizon = 30
seeds = [0]

[[scenario.air]]
kind = "bell_thermal"
w_max = 4.0
radius = 50.0
"""


def soarbench(*args):
    return subprocess.run([sys.executable, "-m", "soarbench.cli", *args], capture_output=True, text=True,
                          timeout=600, check=False)


@pytest.mark.xdist_group("short-references")
def test_the_cli_refuses_a_tampered_file_in_one_line_and_takes_an_intact_one(solved, tmp_path):
    _, _, path = solved
    suite = tmp_path / "tiny.toml"
    suite.write_text(SHORT_SUITE)
    assert load_suite(str(suite)).scenarios[0].digest() == SHORT.digest()
    data = json.loads(path.read_text())
    next(e for e in data["entries"] if e["reference"] == INTERFACE)["commands"][3][0] -= 0.05
    tampered = tmp_path / "tampered.json"
    tampered.write_text(json.dumps(data))
    args = ("optimal", "--suite", str(suite), "--reference", "optimal-interface", "--results")
    refused = soarbench(*args, str(tmp_path / "a"), "--shipped", str(tampered))
    assert refused.returncode == 1
    lines = [line for line in refused.stdout.splitlines() if "REFUSED" in line]
    assert len(lines) == 1 and "short-round" in lines[0] and "Traceback" not in refused.stderr
    taken = soarbench(*args, str(tmp_path / "b"), "--shipped", str(path))
    assert taken.returncode == 0, taken.stderr
    assert "1 shipped (re-flown and checked), 0 interface or airframe NLPs solved" in taken.stdout
    # not a terminal: a line per finished task stands in for the live bar
    assert "1/1 optimal-interface short-round seed 0 done at" in taken.stdout


@pytest.mark.parametrize("value, why", [("no-such-file.json", "existing file"), ("garbage", "not a shipped")])
def test_a_bad_shipped_option_gets_one_line_and_exit_2(tmp_path, value, why):
    if value == "garbage":
        value = str(tmp_path / "garbage.json")
        (tmp_path / "garbage.json").write_text("{not json")
    result = soarbench("optimal", "--suite", "paper-t2", "--results", str(tmp_path / "r"), "--shipped", value)
    assert result.returncode == 2 and why in result.stderr and len(result.stderr.strip().splitlines()) == 1


@pytest.mark.xdist_group("short-references")
def test_verify_agrees_with_a_file_written_from_the_same_solves(solved):
    from soarbench.optimal.references import verify_shipped

    _, _, path = solved
    (outcome,) = verify_shipped(SUITE, [INTERFACE], starts=1, shipped=path, search_budget=SEARCH)
    assert outcome.agrees and outcome.verdict.startswith("agrees"), outcome.verdict
    assert outcome.solved == pytest.approx(outcome.shipped, rel=1e-9)  # the same solve, the same machine


def test_shipped_only_solves_nothing_and_lists_what_is_missing(tmp_path):
    empty = tmp_path / "empty.json"
    write_entries(empty, [])
    with ResultStore(tmp_path / "r.sqlite") as store:
        summary = run_references(SUITE, store, [INTERFACE, AIRFRAME], shipped=empty, solve_missing=False)
        assert not store.records()
    assert (summary.solved, summary.shipped) == (0, 0)
    assert summary.not_shipped == (f"optimal-interface of tiny/{SHORT.name}: not shipped, not solved",
                                   f"optimal-airframe of tiny/{SHORT.name}: not shipped, not solved")


def test_of_two_records_of_one_reference_the_better_is_exported_whatever_their_order():
    """Stores of an older solve and of its --improve re-solve: the re-solve's entry ships, however the
    stores are named."""
    from soarbench.optimal.references import from_shipped, plan, shipped_key

    scenario = load_suite("paper-t2").scenarios[0]
    (task,) = plan([("paper-t2", scenario, [0])], [AIRFRAME])
    (record,) = from_shipped(task, load_entries()[shipped_key(task)])
    energy = record.metrics["energy_gain_J_per_kg"]
    older = dataclasses.replace(record, metrics={**record.metrics, "energy_gain_J_per_kg": energy - 10.0})
    failed = dataclasses.replace(record, status=Status.SOLVER_FAILURE, trajectory={}, metrics={})
    scenarios = {scenario.digest(): scenario}
    for records in ([older, record, failed], [failed, record, older]):
        (entry,) = export_entries(records, scenarios)
        assert entry["status"] == Status.OK and entry["energy_gain_J_per_kg"] == energy
    (entry,) = export_entries([failed, older], scenarios)  # a solved one over a failure
    assert entry["energy_gain_J_per_kg"] == energy - 10.0


def test_an_interface_ceiling_below_a_stored_controller_flight_is_named_when_exported():
    """The export warns where a controller flew above a shipped interface ceiling (the general suite's Dryden
    references were once solved in stores without controller flights, and td3 beat one by 478 J/kg)."""
    from soarbench.optimal.references import from_shipped, plan, shipped_key
    from soarbench.optimal.shipped import beaten_entries

    scenario = load_suite("paper-t2").scenarios[0]
    (task,) = plan([("paper-t2", scenario, [0])], [INTERFACE])
    entry = load_entries()[shipped_key(task)]
    (reference,) = from_shipped(task, entry)
    ceiling = entry["energy_gain_J_per_kg"]

    def flight(controller: str, gain: float, seed: int = 3, fidelity: str = "sixdof", status=Status.OK):
        return dataclasses.replace(reference, controller=controller, seed=seed, fidelity=fidelity, status=status,
                                   metrics={**reference.metrics, "energy_gain_J_per_kg": gain})

    below = [flight("td3", ceiling - 1.0), flight(INTERFACE, ceiling + 9.0),
             flight("td3", ceiling + 9.0, fidelity="pointmass"), flight("td3", ceiling + 9.0, status=Status.TERMINATED)]
    assert beaten_entries([entry], below) == []  # below the ceiling, a reference, another fidelity, a flight cut short
    (line,) = beaten_entries([entry], [*below, flight("pilot-centring", ceiling + 2.0, seed=7)])
    assert line.startswith(f"{INTERFACE} of {entry['scenario_name']} ({scenario.digest()}): pilot-centring (seed 7)")
    assert f"{ceiling + 2.0:.1f} J/kg, above the ceiling ({ceiling:.1f} J/kg)" in line and "--improve" in line
    failed = {**entry, "status": Status.SOLVER_FAILURE, "energy_gain_J_per_kg": None}
    (line,) = beaten_entries([failed], [flight("td3", -500.0)])  # any whole flight beats a failure
    assert "above the ceiling (a solver failure)" in line
    airframe = {**entry, "reference": AIRFRAME}  # not checked: the point mass lacks pitch-rate lift
    assert beaten_entries([airframe], [flight("td3", ceiling + 9.0)]) == []


def test_the_export_command_warns_of_a_beaten_ceiling_and_still_writes_the_file(tmp_path):
    from soarbench.optimal.references import from_shipped, plan, shipped_key

    scenario = load_suite("paper-t2").scenarios[0]
    (task,) = plan([("paper-t2", scenario, [0])], [INTERFACE])
    entry = load_entries()[shipped_key(task)]
    (reference,) = from_shipped(task, entry)
    rival = dataclasses.replace(reference, controller="td3", metrics={
        **reference.metrics, "energy_gain_J_per_kg": entry["energy_gain_J_per_kg"] + 5.0})
    with ResultStore(tmp_path / "r.sqlite") as store:
        store.write([reference, rival])
    out = tmp_path / "out.json"
    result = soarbench("optimal", "export", "--suites", "paper-t2", str(tmp_path / "r.sqlite"), "--out", str(out))
    assert result.returncode == 0, result.stderr
    (warning,) = [line for line in result.stdout.splitlines() if line.startswith("warning:")]
    assert warning.startswith(f"warning: {INTERFACE} of {scenario.name}") and "td3 (seed 0)" in warning
    assert f"1 shipped references (0 solver failures); 1 interface ceiling below a rival flight (warned above)" \
           f" -> {out}" in result.stdout
    # written all the same, as it was (read back from a user's path, each entry carries the user-supplied mark)
    written = [{k: v for k, v in e.items() if k != "user_supplied"} for e in load_entries(out).values()]
    assert written == [entry]
    # bad input: one line naming it, exit 2, and the file already written stays as it is
    written = out.read_bytes()
    for args, why in ((["--suites", "nosuch", str(tmp_path / "r.sqlite")], "nosuch: no such suite file"),
                      (["--suites", "paper-t2", str(tmp_path / "none")], "does not exist (nothing to read)"),
                      (["--suites", ",", str(tmp_path / "r.sqlite")], "--suites must name at least one suite")):
        result = soarbench("optimal", "export", *args, "--out", str(out))
        (line,) = result.stderr.splitlines()
        assert result.returncode == 2 and why in line and line.startswith("error: "), result.stderr
    assert out.read_bytes() == written


def test_a_package_release_keeps_the_shipped_references_keys(monkeypatch):
    """The reference version names what the numbers depend on; the package's version is not one of them."""
    import soarbench
    from soarbench.optimal.references import INTERFACE, reference_version

    before = reference_version(INTERFACE)
    monkeypatch.setattr(soarbench, "__version__", "99.0.0")
    assert reference_version(INTERFACE) == before
    assert before in {entry["reference_version"] for entry in load_entries().values()}
