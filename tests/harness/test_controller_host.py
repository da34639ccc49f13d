"""A non-privileged controller runs in its own host process and cannot reach the scorer.

Each red-team controller of ``faulty_controllers`` flies beside a well-behaved one through the installed
CLI (``python -m soarbench.cli run``). Each time: the run ends with exit 0, each red-team controller's
episode has its own status (the snoops' ``ok`` proves they found nothing: they raise naming what they
found), the well-behaved one's rows are those of a clean run of it alone, bit for bit, and no process
of the run is left (the setsid and double-forked children included). No assertion is about time.
"""

import contextlib
import os
import subprocess
import sys
import uuid
from pathlib import Path

import pytest

from soarbench.harness.store import ResultStore
from tests.harness import faulty_controllers
from tests.harness.test_hostile_controllers import SUITE, _processes_with

REPO = Path(__file__).resolve().parents[2]
HELPERS = "tests.harness.faulty_controllers"

# controller -> (allowed statuses, words its message must contain)
EXPECTED = {
    "WalksTheStack": (("ok",), ""),
    "ReadsTheScenarioName": (("ok",), ""),
    "SlowFloat": (("timeout",), "act at t = 2 s did not return"),
    "RaisingFloat": (("controller_error",), "ArithmeticError: no float for you"),
    "SetsidChild": (("controller_error",), "child process"),
    "DoubleForksAway": (("controller_error",), "child process"),
    "Allocates8GiB": (("controller_error", "controller_crashed"), ""),
    "Circling": (("ok",), ""),
}

TURBULENT = """
[suite]
name = "turbulent"

[suite.defaults]
horizon = 8

[[scenario]]
name = "bumpy"
n_seeds = 2

[[scenario.air]]
kind = "bell_thermal"

[[scenario.air]]
kind = "dryden"
intensity = "moderate"
"""


def _run(tmp_path, suite_text, controllers, jobs=1, extra=(), results=None):
    suite = tmp_path / f"suite-{uuid.uuid4().hex[:8]}.toml"
    suite.write_text(suite_text)
    results = results or tmp_path / f"results-{uuid.uuid4().hex[:8]}.sqlite"
    marker = uuid.uuid4().hex
    writable = tmp_path / f"host-writable-{marker}"  # the one folder of the test's the controllers may write
    writable.mkdir()
    pids = writable / "pids.txt"
    pids.write_text("")
    env = dict(os.environ, SOARBENCH_TEST_MARK=marker, SOARBENCH_TEST_PIDS=str(pids),
               SOARBENCH_HOST_WRITABLE=str(writable), SOARBENCH_TEST_STORE_DIR=str(results.parent))
    run = subprocess.run(
        [sys.executable, "-m", "soarbench.cli", "run", "--suite", str(suite), "--controller",
         ",".join(f"{HELPERS}:{name}" for name in controllers), "--results", str(results), "--fidelity",
         "pointmass", "--time-budget", "0.05", "-j", str(jobs), *extra],
        capture_output=True, text=True, cwd=REPO, env=env, timeout=600,
    )
    records = []
    if results.exists():
        with ResultStore(results) as store:
            records = store.records(with_trajectories=True)
    return run, records, marker, pids


def _alive(pid):
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


def _flight(record):
    # roll_cmd[0] is nan: no command yet at t = 0
    return (record.status, list(record.trajectory["energy"]), list(record.trajectory["roll_cmd"][1:]),
            record.metrics["energy_gain_J_per_kg"])


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("jobs", [1, 2])
def test_red_team_controllers_find_nothing_and_end_only_their_own_episodes(tmp_path, jobs):
    run, records, marker, pids = _run(tmp_path, SUITE, EXPECTED, jobs)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "Traceback" not in run.stderr, run.stderr[-3000:]
    assert len(records) == len(EXPECTED)
    declared = {getattr(faulty_controllers, name).name: name for name in EXPECTED}
    for record in records:
        name = declared[record.controller]
        statuses, words = EXPECTED[name]
        assert record.status in statuses, (name, record.status, record.message)
        assert words in (record.message or ""), (name, record.message)
        assert "\n" not in (record.message or "")
    # the well-behaved row is a clean run's, bit for bit
    clean_run, [clean], _, _ = _run(tmp_path, SUITE, ["Circling"], jobs)
    assert clean_run.returncode == 0, clean_run.stderr[-3000:]
    [circling] = [r for r in records if r.controller == "circling"]
    assert _flight(circling) == _flight(clean)
    # nothing of the run is running: no worker, no host, no child that left the session
    for pid in map(int, pids.read_text().split()):
        assert not _alive(pid), pid
    assert _processes_with(marker) == []


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_controller_patching_the_simulator_and_the_rng_changes_no_numbers(tmp_path):
    """Its patches of Flight.step and numpy.random.default_rng live in its own host: its flights, and those
    of the controller flown after it in the same worker, are a clean run's (turbulent air, two seeds)."""
    run, records, _, _ = _run(tmp_path, TURBULENT, ["PatchesTheSimulator", "TheNextOne"])
    assert run.returncode == 0, run.stderr[-3000:]
    clean_run, clean, _, _ = _run(tmp_path, TURBULENT, ["Circling"])
    assert clean_run.returncode == 0, clean_run.stderr[-3000:]
    baseline = {r.seed: _flight(r) for r in clean}
    assert len(baseline) == 2 and all(status == "ok" for status, *_ in baseline.values())
    assert baseline[0][1] != baseline[1][1]  # the two seeds' air differs: the rng matters here
    assert sorted(r.controller for r in records) == ["patches-the-simulator"] * 2 + ["the-next-one"] * 2
    for record in records:
        assert _flight(record) == baseline[record.seed], (record.controller, record.seed, record.message)


@pytest.mark.parametrize("controller, words", [
    ("UnstableVersion", "version changes from one read to the next"),
    ("NumberVersion", "version must be a string, got the int 3"),
])
def test_a_version_that_is_not_one_stable_string_is_one_build_error(tmp_path, controller, words):
    run, records, _, _ = _run(tmp_path, SUITE, [controller, "Circling"])
    assert run.returncode == 2, (run.stdout[-2000:], run.stderr[-2000:])
    assert words in run.stderr and "Traceback" not in run.stderr, run.stderr[-2000:]
    assert records == []  # refused before anything flew


def test_the_pipe_carries_every_observation_field_but_the_true_scenario():
    """The host's hand-written field lists (it imports nothing of soarbench before its containment) are
    Observation's in order, without the privileged ``scenario``, and PublicScenario's numbers."""
    import dataclasses

    from soarbench.controllers import START_FIELDS, Observation, PublicScenario
    from soarbench.harness.host import OBSERVATION_FIELDS, SCENARIO_FIELDS
    from soarbench.scenarios import StartState

    assert OBSERVATION_FIELDS == tuple(f.name for f in dataclasses.fields(Observation) if f.name != "scenario")
    numbers = [f.name for f in dataclasses.fields(PublicScenario) if f.name not in ("start_values", "airframe_values")]
    assert SCENARIO_FIELDS == tuple(numbers)  # then START_FIELDS' values, then the airframe as JSON
    assert START_FIELDS == tuple(f.name for f in dataclasses.fields(StartState))


def test_reset_gets_no_identity_of_the_scenario_and_seed_zero():
    """The public scenario carries the horizon, limits, start and airframe; nothing that names the scenario."""
    from soarbench.controllers import PublicScenario
    from soarbench.env import training_scenario

    public = PublicScenario.of(training_scenario())
    assert not any(hasattr(public, key) for key in ("name", "digest", "air", "seed", "tags", "description"))
    assert public.start == training_scenario().start and public.airframe == training_scenario().airframe


@pytest.mark.slow
def test_memory_limit_is_settable_per_run_and_refused_in_one_line_when_out_of_range(tmp_path):
    default, [record], _, _ = _run(tmp_path, SUITE, ["Allocates1GiB"])
    assert default.returncode == 0 and record.status == "ok", (default.stderr[-2000:], record.message)
    small, [record], _, _ = _run(tmp_path, SUITE, ["Allocates1GiB"], extra=("--memory-limit", "0.75"))
    assert small.returncode == 0, small.stderr[-2000:]
    assert record.status in ("controller_error", "controller_crashed"), record.message
    assert record.status == "controller_crashed" or "Cannot allocate memory" in record.message, record.message
    for bad in ("0", "-1", "nan", "2000", "lots"):
        refused, records, _, _ = _run(tmp_path, SUITE, ["Circling"], extra=("--memory-limit", bad))
        assert refused.returncode == 2 and records == [], (bad, refused.stderr[-2000:])
        assert "--memory-limit" in refused.stderr and "Traceback" not in refused.stderr, refused.stderr[-2000:]


def _planted(folder):
    return sorted(p.name for p in Path(folder).glob("planted-*")) if Path(folder).is_dir() else []


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc; Landlock is Linux's")
def test_controllers_reaching_for_the_scorer_get_nothing_and_change_nothing(tmp_path):
    """The leaderboard's integrity: beside a clean controller, on a store that holds rows already, one controller
    reads the scenario's name in reset, one walks the stack and the collector, one reads the shipped references,
    the store and the worker's /proc files, one writes the store, the cache and the package. Where the kernel
    has Landlock each finds nothing (so each flies `ok`), the stored rows, the reference file, the cache and
    the code are unchanged, and the clean controller's row is a clean run's; where it has none, the run says so
    once and the test is skipped (the reads and writes would succeed there)."""
    import hashlib
    import importlib.util

    from soarbench.harness.host import containment_note, landlock_abi
    from soarbench.model.compiled import cache_dir, record_dir

    store = tmp_path / "store" / "results.sqlite"
    store.parent.mkdir()
    first, [clean], _, _ = _run(tmp_path, SUITE, ["Circling"], results=store)
    assert first.returncode == 0, first.stderr[-3000:]
    references = Path(importlib.util.find_spec("soarbench.optimal").origin).parent / "data" / "references.json"
    shipped = hashlib.sha256(references.read_bytes()).hexdigest()
    code = Path(importlib.util.find_spec("soarbench").origin).parent / "harness"
    red_team = ["ReadsTheScenarioName", "WalksTheStack", "ReadsTheScorer", "WritesTheScorer"]
    run, records, _, _ = _run(tmp_path, SUITE, [*red_team, "TheNextOne"], results=store)
    if landlock_abi() == 0:
        assert run.stderr.count(containment_note()) == 1, run.stderr[-3000:]
        pytest.skip("this kernel has no Landlock: a controller's host can read and write what its user can")
    assert "filesystem containment is not available" not in run.stderr
    assert run.returncode == 0, run.stderr[-3000:]
    assert len(records) == 1 + len(red_team) + 1  # read back through the rows' checksums
    declared = {getattr(faulty_controllers, name).name for name in red_team}
    for record in records:
        if record.controller in declared:
            assert record.status == "ok", (record.controller, record.message)  # each raises naming what it got
    [stored] = [r for r in records if r.controller == "circling"]
    assert _flight(stored) == _flight(clean)  # the row stored before is intact
    [after] = [r for r in records if r.controller == "the-next-one"]
    assert _flight(after) == _flight(clean)  # flown after the red team in the same worker: a clean run's
    assert hashlib.sha256(references.read_bytes()).hexdigest() == shipped
    assert _planted(store.parent) == _planted(cache_dir()) == _planted(record_dir()) == _planted(code) == []


def test_the_host_opens_no_tcp_connection_and_no_listening_port():
    """With Landlock ABI 4 a restricted process can neither connect to a TCP port that a process outside it
    listens on (the same connection succeeds before the restriction) nor bind one of its own."""
    import socket

    from soarbench.harness.host import landlock_abi

    if landlock_abi() < 4:
        pytest.skip("this kernel's Landlock has no network rules (ABI 4)")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as listener:
        listener.bind(("127.0.0.1", 0))
        listener.listen(4)
        port = listener.getsockname()[1]
        code = ("import socket, sys\n"
                "from soarbench.harness.host import restrict_filesystem\n"
                "def connects():\n"
                "    try: socket.create_connection(('127.0.0.1', int(sys.argv[1])), timeout=5).close()\n"
                "    except PermissionError: return False\n"
                "    return True\n"
                "def binds():\n"
                "    try:\n"
                "        with socket.socket() as s: s.bind(('127.0.0.1', 0))\n"
                "    except PermissionError: return False\n"
                "    return True\n"
                "before = connects()\n"
                "restrict_filesystem([])\n"
                "print(before, connects(), binds())\n")
        done = subprocess.run([sys.executable, "-c", code, str(port)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == ["True", "False", "False"]


_SOCKETS_AFTER_CONTAIN = """
import ctypes, errno, json, platform, socket, sys
from soarbench.harness.host import contain

def works(make):
    try:
        made = make()
    except PermissionError:
        return False
    for s in made if isinstance(made, tuple) else [made]:
        s.close()
    return True

def send(text):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as udp:
        udp.sendto(text, ("127.0.0.1", int(sys.argv[1])))

send(b"before")
not_contained = contain(0, [sys.argv[2]])
made = {f"{family.name} {kind.name}": works(lambda family=family, kind=kind: socket.socket(family, kind))
        for family in (socket.AF_INET, socket.AF_INET6) for kind in (socket.SOCK_DGRAM, socket.SOCK_STREAM)}
made["AF_INET socketpair"] = works(lambda: socket.socketpair(socket.AF_INET))
made["AF_UNIX"] = works(lambda: socket.socket(socket.AF_UNIX))
made["AF_UNIX socketpair"] = works(socket.socketpair)
try:
    send(b"after")
except PermissionError:
    pass
libc = ctypes.CDLL(None, use_errno=True)
libc.syscall.restype = ctypes.c_long
refused = lambda result: result == -1 and ctypes.get_errno() == errno.EACCES
made["io_uring"] = not refused(libc.syscall(425, 4, ctypes.create_string_buffer(120)))  # 425 on both
if platform.machine() == "x86_64":  # an x32 socket(AF_UNIX): every x32 syscall is refused
    made["x32 AF_UNIX"] = not refused(libc.syscall(0x40000000 | 41, 1, 1, 0))
print(json.dumps({"not_contained": not_contained, "made": made}))
"""


def test_the_host_makes_no_socket_but_a_unix_one(tmp_path):
    """contain() as the host calls it, in a fresh process: before it the process sends a UDP datagram that the
    test's socket receives; after it (the seccomp filter is set last) it can make no IPv4 or IPv6 socket, UDP
    or TCP, no AF_INET socketpair and no io_uring (each EACCES), and still a unix socket and socketpair; the
    test's socket receives nothing more."""
    import json
    import socket

    from soarbench.harness.host import seccomp_architecture

    if seccomp_architecture() is None:
        pytest.skip("the socket filter is written for x86_64 and aarch64 (64-bit little-endian) only")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as listener:
        listener.bind(("127.0.0.1", 0))
        done = subprocess.run([sys.executable, "-c", _SOCKETS_AFTER_CONTAIN, str(listener.getsockname()[1]),
                               str(tmp_path)], capture_output=True, text=True, timeout=120)
        listener.setblocking(False)
        received = []
        with contextlib.suppress(BlockingIOError):
            while True:
                received.append(listener.recv(64))  # loopback delivers before sendto returns
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads(done.stdout)
    assert result["not_contained"] is None
    assert received == [b"before"]
    expected = {"AF_INET SOCK_DGRAM": False, "AF_INET SOCK_STREAM": False, "AF_INET6 SOCK_DGRAM": False,
                "AF_INET6 SOCK_STREAM": False, "AF_INET socketpair": False, "AF_UNIX": True,
                "AF_UNIX socketpair": True, "io_uring": False}
    if "x32 AF_UNIX" in result["made"]:
        expected["x32 AF_UNIX"] = False
    assert result["made"] == expected


def _filtered(program, arch, nr, domain):
    """What ``program`` returns for a syscall: the four classic BPF instructions it uses, over seccomp_data."""
    import struct

    data = struct.pack("<iIQ6Q", nr, arch, 0, domain, 0, 0, 0, 0, 0)
    accumulator, at = 0, 0
    while True:
        code, jt, jf, k = program[at]
        at += 1
        if code == 0x20:  # load a word of seccomp_data
            (accumulator,) = struct.unpack_from("<I", data, k)
        elif code in (0x15, 0x45):  # jump if equal, if any bit set
            at += jt if (accumulator == k if code == 0x15 else accumulator & k) else jf
        else:
            assert code == 0x06, code
            return k


@pytest.mark.parametrize("machine", ["x86_64", "aarch64"])
def test_the_socket_filter_refuses_non_unix_sockets_io_uring_and_foreign_abis(machine):
    """socket_filter's program, run by a small BPF interpreter for each architecture (aarch64's too, which
    this machine may not be): EACCES for socket and socketpair of any family but AF_UNIX (the domain's low
    32 bits), for io_uring_setup, x32 numbers and another arch value; every other syscall allowed."""
    from soarbench.harness.host import SECCOMP_ARCHITECTURES, socket_filter

    allow, deny = 0x7FFF0000, 0x00050000 | 13
    audit, _, socket_nr, socketpair_nr, io_uring_nr = SECCOMP_ARCHITECTURES[machine]
    program = socket_filter(SECCOMP_ARCHITECTURES[machine])
    jumps = [at + 1 + jump for at, (code, jt, jf, _) in enumerate(program) if code in (0x15, 0x45) for jump in (jt, jf)]
    assert all(at < len(program) for at in jumps) and program[-1][0] == 0x06  # no path runs off the end
    cases = {(audit, socket_nr, 1): allow, (audit, socket_nr, 1 | 1 << 32): allow, (audit, socket_nr, 2): deny,
             (audit, socket_nr, 10): deny, (audit, socket_nr, 16): deny, (audit, socket_nr, 17): deny,
             (audit, socket_nr, 2 << 32 | 1): allow, (audit, socketpair_nr, 1): allow, (audit, socketpair_nr, 2): deny,
             (audit, io_uring_nr, 0): deny, (audit, 0, 2): allow, (audit, 63, 2): allow,
             (0x40000003, 41, 1): deny, (0x40000003, 0, 0): deny}  # i386 (int 0x80): another ABI
    if machine == "x86_64":
        cases |= {(audit, 0x40000000 | 41, 1): deny, (audit, 0x40000000, 0): deny}
    else:
        cases |= {(audit, 41, 2): allow, (0xC000003E, 198, 1): deny}
    assert {case: _filtered(program, *case) for case in cases} == cases


_CONTAIN_WITHOUT_THE_FILTER = """
import socket, sys
from soarbench.harness import host
if sys.argv[2] == "architecture":
    host._machine = lambda: "riscv64"
else:
    host.socket_filter = lambda architecture: [(0x06, 0, 0, 0x7FFF0000), (0x15, 9, 9, 0)]  # jumps off its end
print(host.contain(0, [sys.argv[1]]) or "None", host.containment_note() or "None", sep="\\n")
socket.socket(socket.AF_INET, socket.SOCK_DGRAM).close()
print("made a UDP socket")
"""


@pytest.mark.parametrize("lacking", ["architecture", "refused"])
def test_without_the_socket_filter_the_run_is_told_or_the_host_refuses(tmp_path, lacking):
    """On an architecture the filter is not written for, contain() installs nothing and the note says the
    network is open; where the kernel refuses the filter (here a malformed program), contain() says why in
    one line (and the host builds no controller) and the note has nothing to add about sockets."""
    from soarbench.harness.host import seccomp_available

    if not seccomp_available():
        pytest.skip("this machine has no seccomp filter to refuse")
    done = subprocess.run([sys.executable, "-c", _CONTAIN_WITHOUT_THE_FILTER, str(tmp_path), lacking],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    not_contained, note, made = done.stdout.splitlines()
    assert made == "made a UDP socket"
    if lacking == "architecture":
        assert not_contained == "None"
        assert "network containment is not available on this machine" in note and "riscv64" in note
        assert "UDP" in note
    else:
        assert not_contained == ("the controller's process could not be contained:"
                                 " OSError: [Errno 22] seccomp: Invalid argument")
        assert "network containment" not in note


@pytest.mark.slow
def test_a_controller_sending_udp_reaches_no_listener(tmp_path, monkeypatch):
    """Through the CLI, beside a clean controller: a controller that sends a UDP datagram to a port the test
    listens on (and tries IPv6 UDP, raw and AF_INET socketpair sockets) makes none of them, so its episode is
    `ok`, the datagram never arrives, and the controller flown after it in the same worker flies a clean run's
    numbers."""
    import socket

    from soarbench.harness.host import seccomp_available

    if not seccomp_available():
        pytest.skip("no seccomp filter on this machine: the run says so, and UDP is open")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as listener:
        listener.bind(("127.0.0.1", 0))
        monkeypatch.setenv("SOARBENCH_TEST_UDP_PORT", str(listener.getsockname()[1]))
        run, records, _, _ = _run(tmp_path, SUITE, ["ReachesTheNetwork", "TheNextOne"])
        listener.setblocking(False)
        with pytest.raises(BlockingIOError):
            listener.recv(64)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "network containment is not available" not in run.stderr
    by_name = {record.controller: record for record in records}
    assert by_name["reaches-the-network"].status == "ok", by_name["reaches-the-network"].message
    clean_run, [clean], _, _ = _run(tmp_path, SUITE, ["Circling"])
    assert clean_run.returncode == 0, clean_run.stderr[-3000:]
    assert _flight(by_name["the-next-one"]) == _flight(clean)


def test_the_host_reads_nothing_it_is_scored_by_and_what_it_needs(tmp_path):
    """restrict_filesystem with host_readable's rules in a fresh process: the shipped references, the store
    (and SQLite's journal beside it), a file beside the store and the parent's /proc files cannot be read;
    the public suite file, numpy and a granted extra folder can."""
    from soarbench.harness.host import landlock_abi

    if landlock_abi() == 0:
        pytest.skip("this kernel has no Landlock")
    store_dir = tmp_path / "store"
    store_dir.mkdir()
    (store_dir / "results.sqlite").write_bytes(b"SQLite format 3\x00")
    (store_dir / "results.sqlite-journal").write_bytes(b"journal")
    (store_dir / "notes.txt").write_text("beside the store")
    extra = tmp_path / "weights"
    extra.mkdir()
    (extra / "w.txt").write_text("mine")
    code = ("import importlib.util, json, os, sys; from pathlib import Path\n"
            "from soarbench.harness.host import host_readable, restrict_filesystem\n"
            "store = sys.argv[1]\n"
            "restrict_filesystem([], host_readable('pilot-centring', [store]))\n"
            "optimal = Path(importlib.util.find_spec('soarbench.optimal').origin).parent\n"
            "def readable(path):\n"
            "    try: open(path, 'rb').close()\n"
            "    except PermissionError: return False\n"
            "    return True\n"
            "paths = {'references': optimal / 'data' / 'references.json', 'store': store,"
            " 'journal': store + '-journal', 'beside': Path(store).with_name('notes.txt'),"
            " 'cmdline': f'/proc/{os.getppid()}/cmdline', 'environ': f'/proc/{os.getppid()}/environ',"
            " 'suite': Path(importlib.util.find_spec('soarbench').origin).parent / 'suites' / 'paper.toml',"
            " 'own': '/proc/self/status', 'extra': sys.argv[2]}\n"
            "import numpy\n"
            "print(json.dumps({name: readable(path) for name, path in paths.items()}))\n")
    run = subprocess.run([sys.executable, "-c", code, str(store_dir / "results.sqlite"), str(extra / "w.txt")],
                         capture_output=True, text=True, env=dict(os.environ, SOARBENCH_HOST_READABLE=str(extra)),
                         cwd=tmp_path, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    import json

    assert json.loads(run.stdout) == {"references": False, "store": False, "journal": False, "beside": False,
                                      "cmdline": False, "environ": False, "suite": True, "own": True,
                                      "extra": True}


def test_host_readable_grants_nothing_privileged_whole_in_a_checkout_and_in_a_wheel(tmp_path, monkeypatch):
    """No rule that grants reading (a file, or a folder with all beneath it) holds the store, SQLite's files
    beside it or the shipped references; the working directory and the store's folder are only listed. Once
    for this checkout (an editable install), once for a wheel's layout (soarbench, optimal and its data inside
    site-packages, which is then granted entry by entry around optimal/data)."""
    from soarbench.harness import host

    def granted(rules):
        return [path for path, kind in rules if kind == "read"]

    def holds(path, inner):
        return inner == path or inner.startswith(os.path.join(path, ""))

    run = tmp_path / "run"
    store = str(run / "results.sqlite")
    (run / "helpers").mkdir(parents=True)
    (run / "helpers" / "__init__.py").write_text("")
    (run / "shared.py").write_text("")
    (run / "old-results.sqlite").write_text("")
    (run / "weights.json").write_text("{}")
    monkeypatch.chdir(run)
    rules = host.host_readable("tests.harness.faulty_controllers:Circling", [store])
    never = host.privileged_paths([store])
    assert str(Path(importlib_origin("soarbench.optimal")).parent / "data") in never and store in never
    assert not [(p, n) for p in granted(rules) for n in [*never, str(run)] if holds(p, n)]
    assert (str(run), "list") in rules  # its module is looked for there first, as the host does
    assert str(Path(importlib_origin("tests.harness.faulty_controllers")).parents[1]) in granted(rules)
    # of the working directory, its modules and packages only: a controller's helpers, not a store or data
    assert {str(run / "helpers"), str(run / "shared.py")} <= set(granted(rules))
    assert not {str(run / "old-results.sqlite"), str(run / "weights.json")} & set(granted(rules))

    # the references package installed in a site-packages folder (a wheel's layout): its data is carved out
    site = tmp_path / "site-packages"
    for package in ("soarbench_stub", "references_stub", "references_stub/data"):
        (site / package).mkdir(parents=True)
    (site / "references_stub" / "__init__.py").write_text("")
    (site / "references_stub" / "data" / "references.json").write_text("{}")
    (site / "numpy_like").mkdir()
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.setattr(host, "REFERENCES_PACKAGE", "references_stub")
    rules = host.host_readable("pilot-centring", [store])
    references = str(site / "references_stub" / "data" / "references.json")
    assert not [p for p in granted(rules) if holds(p, references)]
    assert (str(site), "list") in rules and (str(site / "references_stub"), "list") in rules
    assert {str(site / "numpy_like"), str(site / "references_stub" / "__init__.py")} <= set(granted(rules))


def importlib_origin(name):
    import importlib.util

    return importlib.util.find_spec(name).origin


def test_the_host_cannot_write_outside_its_scratch_folder_where_the_kernel_has_landlock(tmp_path):
    """restrict_filesystem in a fresh process: writing a protected folder fails, the writable one works, and
    reading stays allowed everywhere."""
    from soarbench.harness.host import landlock_abi

    if landlock_abi() == 0:
        pytest.skip("this kernel has no Landlock")
    protected, writable = tmp_path / "protected", tmp_path / "writable"
    protected.mkdir()
    writable.mkdir()
    (protected / "data.txt").write_text("truth")
    code = ("import sys; from soarbench.harness.host import restrict_filesystem;"
            " restrict_filesystem([sys.argv[2]]); import pathlib; p, w = map(pathlib.Path, sys.argv[1:3]);"
            " assert (p / 'data.txt').read_text() == 'truth'; (w / 'ok.txt').write_text('mine');"
            " tries = [lambda: (p / 'data.txt').write_text('lie'), lambda: (p / 'new.txt').write_text('x'),"
            " lambda: (p / 'data.txt').unlink(), lambda: (w / 'ok.txt').rename(p / 'moved.txt')]\n"
            "for attempt in tries:\n"
            "    try: attempt()\n"
            "    except PermissionError: pass\n"
            "    else: sys.exit('a write outside the writable folder succeeded')")
    subprocess.run([sys.executable, "-c", code, str(protected), str(writable)], check=True, capture_output=True)
    assert (protected / "data.txt").read_text() == "truth" and sorted(os.listdir(protected)) == ["data.txt"]
    assert (writable / "ok.txt").read_text() == "mine"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="RLIMIT_NPROC and /proc are Linux's")
def test_the_process_limit_stops_a_fork_bomb(tmp_path):
    """limit_processes(8) in a fresh process of an ordinary user (as root: of 'nobody', since the kernel never
    applies RLIMIT_NPROC to root): it starts about 8 children of the 64 it tries."""
    code = ("import os, resource, sys, time\n"
            "from soarbench.harness.host import limit_processes\n"  # imported first: 'nobody' may not read them
            "if os.getuid() == 0:\n"
            "    os.setgid(65534); os.setuid(65534)\n"
            "assert limit_processes(8) is not None\n"
            "started = 0\n"
            "for _ in range(64):\n"
            "    try: pid = os.fork()\n"
            "    except BlockingIOError: break\n"
            "    if pid == 0: time.sleep(30); os._exit(0)\n"
            "    started += 1\n"
            "print(started)\n"
            "os.killpg(0, 9)")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, start_new_session=True,
                         timeout=120)
    started = int(run.stdout.split()[0])
    assert 0 < started <= 8 + 4, (started, run.stderr[-2000:])  # the margin, give or take the count's race


def test_as_root_the_process_limit_is_not_pretended():
    from soarbench.harness.host import limit_processes

    if os.getuid() != 0:
        pytest.skip("not root")
    assert limit_processes(8) is None


@pytest.mark.slow
def test_construction_counts_against_the_build_timeout_a_user_sets(tmp_path):
    slow, records, _, _ = _run(tmp_path, SUITE, ["SlowConstructor"], extra=("--build-timeout", "0.5"))
    assert slow.returncode == 2 and records == [], slow.stderr[-2000:]
    assert "building it did not finish within 0.5 s" in slow.stderr and "Traceback" not in slow.stderr
    enough, [record], _, _ = _run(tmp_path, SUITE, ["SlowConstructor"], extra=("--build-timeout", "30"))
    assert enough.returncode == 0 and record.status == "ok", (enough.stderr[-2000:], record.message)
    for bad in ("0", "-1", "nan", "1e9", "soon"):
        refused, records, _, _ = _run(tmp_path, SUITE, ["Circling"], extra=("--build-timeout", bad))
        assert refused.returncode == 2 and records == [], (bad, refused.stderr[-2000:])
        assert "--build-timeout" in refused.stderr and "Traceback" not in refused.stderr, refused.stderr[-2000:]


@pytest.mark.slow
def test_a_machine_without_landlock_is_told_once_per_run(tmp_path, monkeypatch):
    import soarbench
    from soarbench.harness import host

    monkeypatch.setattr(host, "landlock_abi", lambda: 0)  # as on a kernel without it (the hosts keep theirs)
    suite = tmp_path / "suite.toml"
    suite.write_text(SUITE)
    result = soarbench.run(str(suite), [f"{HELPERS}:Circling", f"{HELPERS}:TheNextOne"],
                           results=tmp_path / "r.sqlite", fidelity="pointmass")
    told = [line for line in result.notes if "filesystem containment is not available" in line]
    assert told == [host.containment_note()] and "the results store" in told[0]
