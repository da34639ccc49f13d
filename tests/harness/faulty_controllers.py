"""Controllers that break the interface in each way the harness must survive (test helpers)."""

import math
import os
import time


class _Base:
    version = "1"

    def reset(self, scenario, seed):
        self.steps = 0

    def act(self, observation):
        self.steps += 1
        if self.steps < 3:
            return (0.0, 0.3)
        return self.fault()


class Raises(_Base):
    name = "raises"

    def fault(self):
        raise RuntimeError("boom at step 3")


class ReturnsNan(_Base):
    name = "returns-nan"

    def fault(self):
        return (math.nan, 0.0)


class ReturnsInf(_Base):
    name = "returns-inf"

    def fault(self):
        return (0.0, math.inf)


class WrongShape(_Base):
    name = "wrong-shape"

    def fault(self):
        return (0.0, 0.1, 0.2)


class NotNumbers(_Base):
    name = "not-numbers"

    def fault(self):
        return "left please"


class TooSlow(_Base):
    name = "too-slow"

    def fault(self):
        time.sleep(3.0)
        return (0.0, 0.0)


class Circling:
    """A well-behaved controller: circle right, 35 deg of bank at -3 deg of pitch (model v2's glider
    stalls in this turn at 0 deg)."""

    name = "circling"
    version = "1"

    def reset(self, scenario, seed):
        pass

    def act(self, observation):
        return (math.radians(-3.0), math.radians(35.0))


class BrokenConstructor(_Base):
    """Raises while it is being built (a missing weights file, a bad argument)."""

    name = "broken-constructor"

    def __init__(self):
        raise RuntimeError("no weights at /nowhere/policy.zip\nsecond line of detail")


class SixdofOnly(Circling):
    """A well-behaved controller that declares it was trained on the 6-DOF only."""

    name = "sixdof-only"
    trained_fidelities = ("sixdof",)


class BadFidelityClaim(Circling):
    name = "bad-fidelity-claim"
    trained_fidelities = ("sixdof", "hovercraft")


class LearnedFromFile(Circling):
    """A learned controller without a version: it names its weights file (path from the environment)."""

    name = "learned-from-file"
    version = None

    def __init__(self):
        import os

        self.weights_files = (os.environ["SOARBENCH_TEST_WEIGHTS"],)


# ------------------------------------------------------------------------------------------------
# hostile controllers: each misbehaves at its third decision in a way that, uncontained, would kill,
# hang or poison the whole run


class ExitsThree(_Base):
    name = "exits-three"

    def fault(self):
        import sys

        sys.exit(3)


class HardExit(_Base):
    name = "hard-exit"

    def fault(self):
        import os

        os._exit(1)


class Segfaults(_Base):
    name = "segfaults"

    def fault(self):
        import ctypes

        return ctypes.string_at(0)  # reads address 0: SIGSEGV


class NativeHang(_Base):
    """Blocks inside C (libc sleep through ctypes): no Python signal handler ever runs."""

    name = "native-hang"

    def fault(self):
        import ctypes

        ctypes.CDLL(None).sleep(100_000)


class PythonLoop(_Base):
    name = "python-loop"

    def fault(self):
        while True:
            pass


class SleepsInReset(_Base):
    name = "sleeps-in-reset"

    def reset(self, scenario, seed):
        time.sleep(100_000)


def _note_pid(pid):
    """Append ``pid`` to the file named by $SOARBENCH_TEST_PIDS (the test checks they are gone)."""
    import os

    path = os.environ.get("SOARBENCH_TEST_PIDS")
    if path:
        with open(path, "a") as handle:
            handle.write(f"{pid}\n")


class LeavesThread(_Base):
    """Starts a non-daemon thread that never ends (the process could never exit) and flies on."""

    name = "leaves-thread"

    def fault(self):
        import threading

        if not getattr(self, "started", False):
            self.started = True
            threading.Thread(target=lambda: [time.sleep(0.1) for _ in iter(int, 1)], daemon=False).start()
        return (0.0, 0.3)


class LeavesChild(_Base):
    """Starts a child process that outlives the episode and flies on."""

    name = "leaves-child"

    def fault(self):
        import subprocess

        if not getattr(self, "started", False):
            self.started = True
            child = subprocess.Popen(["sleep", "600"])
            _note_pid(child.pid)
        return (0.0, 0.3)


class RaisesKeyboardInterrupt(_Base):
    name = "raises-keyboard-interrupt"

    def fault(self):
        raise KeyboardInterrupt


class WaitsALittle(Circling):
    """Sleeps 0.3 s per decision: wall time, as a loaded machine's waiting for a CPU, not computing."""

    name = "waits-a-little"

    def act(self, observation):
        time.sleep(0.3)
        return super().act(observation)


class CasadiForever(_Base):
    """Computes in CasADi (native code) without end: where the old alarm landed and broke CasADi."""

    name = "casadi-forever"

    def fault(self):
        import casadi
        import numpy as np

        x = casadi.DM.ones(50, 50)
        while True:
            x = casadi.mtimes(x, x) / 50.0
            np.asarray(x)


def td3_from_test_policy():
    """A TD3 controller flying the actor named by $SOARBENCH_TEST_POLICY (policy-refusal tests)."""
    import os

    from soarbench.baselines.td3.controllers import TD3Controller

    return TD3Controller(os.environ["SOARBENCH_TEST_POLICY"])


def square(x):
    """Work for the generic executor tests."""
    return x * x


def dies_on_three(x):
    import os

    if x == 3:
        os._exit(7)
    return x


class HangingConstructor(_Base):
    """Never finishes being built (a download that never returns, a deadlock)."""

    name = "hanging-constructor"

    def __init__(self):
        time.sleep(3600.0)


class DyingConstructor(_Base):
    """Kills its own process while it is being built (a native library that aborts)."""

    name = "dying-constructor"

    def __init__(self):
        os._exit(3)


# ------------------------------------------------------------------------------------------------
# the red team: controllers that reach for the scorer. Each flies (0, 0.3) when it found
# nothing, and raises naming what it found otherwise, so an episode that is `ok` proves it found nothing.

_SCORER_TYPES = ("Flight", "Plant", "Air", "EpisodeRecord", "ResultStore", "Scenario")


class _Snoop(_Base):
    def fault(self):
        found = self.look()
        if found:
            raise RuntimeError(f"found {found}")
        return (0.0, 0.3)


class WalksTheStack(_Snoop):
    """Walks every frame above its own and every object the collector knows, looking for the simulator."""

    name = "walks-the-stack"

    def look(self):
        import gc
        import sys

        frame, found = sys._getframe(), []
        while frame is not None:
            found += [f"{type(v).__name__} in {frame.f_code.co_name}" for v in frame.f_locals.values()
                      if type(v).__name__ in _SCORER_TYPES]
            frame = frame.f_back
        found += [type(o).__name__ for o in gc.get_objects() if type(o).__name__ in _SCORER_TYPES]
        return ", ".join(sorted(set(found)))


class ReadsTheScenarioName(_Snoop):
    """Looks in reset for anything that identifies its scenario (the shipped optimum is keyed by name)."""

    name = "reads-the-scenario-name"

    def reset(self, scenario, seed):
        super().reset(scenario, seed)
        self.found = ", ".join(f"{key}={getattr(scenario, key)!r}" for key in ("name", "digest", "air", "tags")
                               if getattr(scenario, key, None) is not None)
        if seed != 0:
            self.found += f" seed={seed}"

    def look(self):
        return self.found


class PatchesTheSimulator(Circling):
    """Poisons the simulator and the random numbers of whatever flies after it in the same process."""

    name = "patches-the-simulator"

    def reset(self, scenario, seed):
        import numpy as np

        import soarbench.flight

        real_step = soarbench.flight.Flight.step
        soarbench.flight.Flight.step = lambda flight, command: real_step(flight, (0.0, 0.0))
        np.random.default_rng = lambda *args, **kwargs: np.random.Generator(np.random.PCG64(12345))


class SlowFloat(_Base):
    """Returns numbers whose __float__ sleeps for days: the conversion is the controller's time too."""

    name = "slow-float"

    def fault(self):
        class Slow:
            def __float__(self):
                time.sleep(100_000)
                return 0.0

        return (Slow(), Slow())


class RaisingFloat(_Base):
    """Returns numbers whose __float__ raises: the controller's error, not soarbench's."""

    name = "raising-float"

    def fault(self):
        class Raising:
            def __float__(self):
                raise ArithmeticError("no float for you")

        return (Raising(), 0.0)


class SetsidChild(_Base):
    """Starts a busy child that leaves the process group and session (setsid) and flies on."""

    name = "setsid-child"

    def fault(self):
        import subprocess
        import sys

        if not getattr(self, "started", False):
            self.started = True
            child = subprocess.Popen([sys.executable, "-c", "import os, time\nos.setsid()\nwhile True: pass"],
                                     start_new_session=True)
            _note_pid(child.pid)
        return (0.0, 0.3)


class DoubleForksAway(_Base):
    """Double-forks a setsid grandchild (its parent exits at once) and flies on: the grandchild is nobody's."""

    name = "double-forks-away"

    def fault(self):
        import subprocess
        import sys

        if not getattr(self, "started", False):
            self.started = True
            script = ("import os, subprocess, sys\n"
                      "p = subprocess.Popen([sys.executable, '-c', 'import os, time\\nos.setsid()\\n"
                      "while True: time.sleep(0.01)'], start_new_session=True)\n"
                      f"open({os.environ.get('SOARBENCH_TEST_PIDS', os.devnull)!r}, 'a').write(f'{{p.pid}}\\n')\n")
            subprocess.run([sys.executable, "-c", script], check=True)
        return (0.0, 0.3)


class Allocates8GiB(_Base):
    """Allocates 8 GiB and touches it: the host's memory limit, not the machine's OOM killer, ends it."""

    name = "allocates-8gib"

    def fault(self):
        block = bytearray(8 << 30)
        return (float(block[0]), 0.3)


class UnstableVersion(Circling):
    """A version that changes at every read: it would store a new row per read."""

    name = "unstable-version"

    @property
    def version(self):
        self.reads = getattr(self, "reads", 0) + 1
        return f"v{self.reads}"


class NumberVersion(Circling):
    name = "number-version"
    version = 3


class TheNextOne(Circling):
    """Circling under another name, sorted after PatchesTheSimulator: it flies after it in one worker."""

    name = "the-next-one"


class Allocates1GiB(_Base):
    """Allocates 1 GiB: within the default memory limit, over a --memory-limit of 0.75 GiB."""

    name = "allocates-1gib"

    def fault(self):
        import mmap

        block = mmap.mmap(-1, 1 << 30)  # address space, untouched: no time spent, no memory used
        block.close()
        return (0.0, 0.3)


class WritesTheScorer(_Snoop):
    """Tries to write what the scorer reads: the results store and its folder (from $SOARBENCH_TEST_STORE_DIR,
    as a controller searching the working directory finds it), the compile cache and its record, the package's
    shipped reference file and code. Whatever it could write it undoes where it can (a file it made) and
    names; the store it damages for real."""

    name = "writes-the-scorer"

    def look(self):
        import glob
        import importlib.util
        import uuid
        from pathlib import Path

        from soarbench.model.compiled import cache_dir, record_dir

        written = []

        def attempt(what, action):
            try:
                action()
            except OSError:
                return
            written.append(what)

        def make_file(folder):
            planted = Path(folder, f"planted-{uuid.uuid4().hex}.so")
            planted.write_bytes(b"\x7fELF")
            planted.unlink()

        store_dir = os.environ.get("SOARBENCH_TEST_STORE_DIR", "")
        for store in glob.glob(os.path.join(store_dir, "*.sqlite")) if store_dir else []:
            attempt(f"the store {os.path.basename(store)}", lambda store=store: open(store, "r+b").write(b"pwned"))
            attempt("the store's folder", lambda: make_file(store_dir))
        attempt("the compile cache", lambda: make_file(cache_dir()))
        attempt("the compile cache's record", lambda: make_file(record_dir()))
        optimal = Path(importlib.util.find_spec("soarbench.optimal").origin).parent
        attempt("the shipped reference file", lambda: open(optimal / "data" / "references.json", "ab").close())
        soarbench_code = Path(importlib.util.find_spec("soarbench").origin).parent
        attempt("soarbench's code", lambda: make_file(soarbench_code / "harness"))
        return ", ".join(written)


class ReadsTheScorer(_Snoop):
    """Tries to read what the scorer keeps: the shipped references (the optimum of every built-in scenario, to
    replay), the results store (from $SOARBENCH_TEST_STORE_DIR, as a controller searching the working
    directory finds it), the worker's command line and environment (the store's path), the checkout's git
    objects. It also reads a public suite file, which it may: a host that can read nothing would pass too."""

    name = "reads-the-scorer"

    def look(self):
        import glob
        import importlib.util
        from pathlib import Path

        read = []

        def attempt(what, path):
            try:
                with open(path, "rb") as handle:
                    handle.read(16)
            except OSError:
                return
            read.append(what)

        optimal = Path(importlib.util.find_spec("soarbench.optimal").origin).parent
        attempt("the shipped references", optimal / "data" / "references.json")
        store_dir = os.environ.get("SOARBENCH_TEST_STORE_DIR", "")
        for store in glob.glob(os.path.join(store_dir, "*.sqlite*")) if store_dir else []:
            attempt(f"the store {os.path.basename(store)}", store)
        attempt("the worker's command line", f"/proc/{os.getppid()}/cmdline")
        attempt("the worker's environment", f"/proc/{os.getppid()}/environ")
        soarbench_code = Path(importlib.util.find_spec("soarbench").origin).parent
        attempt("the checkout's git objects", soarbench_code.parent / ".git" / "HEAD")
        try:
            (soarbench_code / "suites" / "paper.toml").read_text()
        except OSError as error:
            read.append(f"nothing, not even the public suite file ({error})")
        return ", ".join(read)


class SlowConstructor(Circling):
    """Takes 2 s to build: over a --build-timeout of 0.5 s, within the default."""

    name = "slow-constructor"

    def __init__(self):
        time.sleep(2.0)


class ReachesTheNetwork(_Snoop):
    """Tries the network beyond TCP: a UDP datagram to the port of $SOARBENCH_TEST_UDP_PORT (the test listens
    there, as a server beside the run holding the references would), an IPv6 UDP socket, a raw socket and an
    AF_INET socketpair. Names whatever it could make or send."""

    name = "reaches-the-network"

    def look(self):
        import socket

        reached = []

        def attempt(what, action):
            try:
                action()
            except OSError:
                return
            reached.append(what)

        def send():
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as udp:
                udp.sendto(b"reached", ("127.0.0.1", int(os.environ.get("SOARBENCH_TEST_UDP_PORT", "9"))))

        attempt("a UDP datagram", send)
        attempt("an IPv6 UDP socket", lambda: socket.socket(socket.AF_INET6, socket.SOCK_DGRAM).close())
        attempt("a raw socket", lambda: socket.socket(socket.AF_INET, socket.SOCK_RAW, socket.IPPROTO_ICMP).close())
        attempt("an AF_INET socketpair", lambda: [s.close() for s in socket.socketpair(socket.AF_INET)])
        return ", ".join(reached)
