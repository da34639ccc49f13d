"""The controller host: a non-privileged controller in its own interpreter (DESIGN.md, "The controller boundary").

The episode worker starts ``python -I <this file> <memory limit in bytes>`` (:class:`HostedController`);
the host builds the controller from its spec, with the public controller API (:mod:`soarbench.controllers`)
and what the controller's own module imports, never the simulator, the metrics, the record or the store,
which stay in the worker. Between the two there is a pipe (the host's stdin and stdout; the controller's
own prints go to stderr) of fixed-layout little-endian numbers, never pickle:

* worker -> host: one kind byte, then ``B`` build: the spec and ``sys.path`` as length-prefixed UTF-8 JSON;
  ``R`` reset: 11 float64 (horizon, the limits, the start state) and the airframe's fields as JSON text;
  ``A`` act: the observation's 15 float64 (:data:`OBSERVATION_FIELDS`); ``F`` finish.
* host -> worker: a status byte (``O`` done, ``E`` the controller failed), two float64 (the command in rad),
  then a UTF-8 text with a u32 length prefix (an error's one line, the build's description, leftovers).

Everything the host says is checked by the worker, which holds every limit: the deadline (wall clock,
waited for in the worker), the per-decision CPU budget (the host's CPU clock, read from outside), the
kill of the host's whole process tree at the episode's end. The host sets its own memory limit
(RLIMIT_AS) before any controller code runs. The top of this module imports the standard library only,
so the host starts without soarbench's simulator; the worker imports it as a module.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import select
import signal
import struct
import subprocess
import sys
import time
from collections.abc import Iterable, Sequence
from typing import Any

OBSERVATION_FIELDS = ("time", "tau", "updraft", "updraft_left", "updraft_right", "airspeed", "altitude", "x", "y",
                      "roll", "pitch", "heading", "climb_rate", "energy_rate", "energy")
SCENARIO_FIELDS = ("horizon", "min_altitude", "min_airspeed", "max_airspeed")  # then the 7 of START_FIELDS
DEFAULT_MEMORY_LIMIT_BYTES = 4 << 30  # address space of the host: a controller, a network, numpy, torch [C]
MAX_TEXT_BYTES = 1 << 16  # the longest text either side accepts
_OBSERVATION = struct.Struct(f"<{len(OBSERVATION_FIELDS)}d")
_SCENARIO = struct.Struct("<11d")
_REPLY = struct.Struct("<c2dI")  # status, pitch_cmd, roll_cmd, text length
_LENGTH = struct.Struct("<I")
_POLL_S = 0.02  # how often the worker looks at the host's CPU clock while it waits for a reply


class CommandError(ValueError):
    """``act`` returned something that is not two numbers; the message says what."""


def command_values(output: Any) -> tuple[float, float]:
    """The controller's output as (theta_cmd, phi_cmd) in rad (finiteness is checked by the caller).

    Raises:
        CommandError: not convertible to numbers, or not exactly two of them.
    """
    import numpy as np

    try:
        command = np.asarray(output, dtype=float)
    except (TypeError, ValueError):
        raise CommandError(f"act() must return (pitch_cmd, roll_cmd) in rad, got {output!r:.80}") from None
    if command.shape != (2,):
        raise CommandError(f"act() must return 2 numbers (pitch_cmd, roll_cmd), got shape {command.shape}")
    return float(command[0]), float(command[1])


def one_line(error: BaseException) -> str:
    text = str(error).splitlines()[0] if str(error) else ""
    return f"{type(error).__name__}{': ' + text if text else ''}"[:500]


# ------------------------------------------------------------------------------- in the host


def _text(data: str) -> bytes:
    raw = data.encode("utf-8", "replace")[:MAX_TEXT_BYTES]
    return _LENGTH.pack(len(raw)) + raw


class _Host:
    def __init__(self, channel_in: int, channel_out: int) -> None:
        self.channel_in, self.channel_out = channel_in, channel_out
        self.controller: Any = None
        self.spec = ""
        self.factory: Any = None  # looked up once: each build makes a fresh object from it

    def read(self, size: int) -> bytes:
        data = b""
        while len(data) < size:
            chunk = os.read(self.channel_in, size - len(data))
            if not chunk:
                os._exit(0)  # the worker is gone: nothing left to answer
            data += chunk
        return data

    def read_text(self) -> str:
        (size,) = _LENGTH.unpack(self.read(_LENGTH.size))
        return self.read(min(size, MAX_TEXT_BYTES)).decode("utf-8")

    def reply(self, status: bytes, command: tuple[float, float] = (0.0, 0.0), text: str = "") -> None:
        raw = text.encode("utf-8", "replace")[:MAX_TEXT_BYTES]
        os.write(self.channel_out, _REPLY.pack(status, command[0], command[1], len(raw)) + raw)

    def serve(self) -> None:
        while True:
            kind = self.read(1)
            if kind == b"B":
                self.build(json.loads(self.read_text()))
            elif kind == b"R":
                values = _SCENARIO.unpack(self.read(_SCENARIO.size))
                airframe = json.loads(self.read_text())
                self.call(self.reset, values, airframe)
            elif kind == b"A":
                values = _OBSERVATION.unpack(self.read(_OBSERVATION.size))
                self.call(self.act, values)
            elif kind == b"F":
                self.reply(b"O", text=_leftover_threads())
            else:
                os._exit(2)

    def call(self, function: Any, *args: Any) -> None:
        # everything the controller's code raises (SystemExit, KeyboardInterrupt included) is its error
        try:
            command = function(*args)
        except CommandError as error:
            self.reply(b"E", text=str(error))
        except BaseException as error:  # noqa: BLE001
            self.reply(b"E", text=one_line(error))
        else:
            self.reply(b"O", command)

    def build(self, request: dict[str, Any]) -> None:
        spec = str(request["spec"])
        sys.path[:] = [str(entry) for entry in request["path"]]  # the worker's: its working directory included
        try:
            from soarbench.controllers import (
                ControllerLoadError,
                controller_version,
                is_privileged,
                make_controller,
                trained_fidelities,
                training_scenarios,
                version_note,
            )
        except BaseException as error:  # noqa: BLE001
            self.reply(b"E", text=f"controller {spec!r} could not be built: {one_line(error)}")
            return
        try:
            if self.factory is None or self.spec != spec:
                from soarbench.controllers import controller_factory

                self.factory, self.spec = controller_factory(spec), spec
            controller = make_controller(spec, self.factory)
            declared = getattr(controller, "version", None)
            again = getattr(controller, "version", None)
            if declared is not None and not isinstance(declared, str):
                raise ControllerLoadError(f"controller {spec!r}: version must be a string, got the"
                                          f" {type(declared).__name__} {declared!r:.40}")
            version = controller_version(controller)
            if declared is not None and not (declared == again == version):
                raise ControllerLoadError(f"controller {spec!r}: version changes from one read to the next"
                                          f" ({declared!r:.40}, {again!r:.40}): it must be one stable string")
            name = getattr(controller, "name", None)
            fidelities = trained_fidelities(controller)
            training = training_scenarios(controller)
            info = {
                "version": version, "name": name if isinstance(name, str) else None,
                "privileged": is_privileged(controller), "note": version_note(spec, controller),
                "trained_fidelities": list(fidelities) if fidelities is not None else None,
                "training_scenario_digests": list(training) if training is not None else None,
                "decision_time_budget_s": float(getattr(controller, "decision_time_budget_s", 0.0)),
                "reset_time_budget_s": float(getattr(controller, "reset_time_budget_s", 0.0)),
            }
            text = json.dumps(info)
        except ControllerLoadError as error:
            self.reply(b"E", text=str(error).splitlines()[0] if str(error) else one_line(error))
            return
        except BaseException as error:  # noqa: BLE001
            self.reply(b"E", text=f"controller {spec!r} could not be built: {one_line(error)}")
            return
        self.controller = controller
        self.reply(b"O", text=text)

    def reset(self, values: Sequence[float], airframe: dict[str, Any]) -> tuple[float, float]:
        from soarbench.controllers import PublicScenario

        head = len(SCENARIO_FIELDS)
        scenario = PublicScenario(*values[:head], start_values=tuple(values[head:]), airframe_values=airframe)
        self.controller.reset(scenario, 0)  # seed 0: nothing of the realisation is the controller's to know
        return 0.0, 0.0

    def act(self, values: Sequence[float]) -> tuple[float, float]:
        from soarbench.controllers import Observation

        return command_values(self.controller.act(Observation(**dict(zip(OBSERVATION_FIELDS, values, strict=True)))))


def _leftover_threads() -> str:
    import threading

    blamed = [t for t in threading.enumerate() if t is not threading.main_thread() and t.is_alive() and not t.daemon]
    if not blamed:
        return ""
    return f"{len(blamed)} thread{'s' if len(blamed) > 1 else ''} ({blamed[0].name})"


def _limit_resources(memory_bytes: int) -> None:
    """The host's limits, set before any controller code runs: address space, no core files."""
    import resource

    if memory_bytes > 0:
        resource.setrlimit(resource.RLIMIT_AS, (memory_bytes, memory_bytes))
    with contextlib.suppress(ValueError, OSError):
        resource.setrlimit(resource.RLIMIT_CORE, (0, 0))


def main(argv: Sequence[str]) -> None:
    _limit_resources(int(argv[1]))
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            import ctypes

            ctypes.CDLL(None).prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG: dies with its worker
    # the pipe gets private descriptors; the controller's prints go to stderr, its input is empty
    channel_in, channel_out = os.dup(0), os.dup(1)
    devnull = os.open(os.devnull, os.O_RDONLY)
    os.dup2(devnull, 0)
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    _Host(channel_in, channel_out).serve()


# ------------------------------------------------------------------------------- in the worker


class HostFault(Exception):
    """The hosted controller failed a request; ``kind`` is "error", "timeout" or "crashed"."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


def _cpu_clock(pid: int) -> Any:
    """A function returning the CPU seconds (all threads) of process ``pid``, read from outside it."""
    with contextlib.suppress(Exception):
        import ctypes

        clock = ctypes.c_int()
        if ctypes.CDLL(None, use_errno=True).clock_getcpuclockid(pid, ctypes.byref(clock)) == 0:
            clock_id = clock.value
            time.clock_gettime(clock_id)
            return lambda: time.clock_gettime(clock_id)
    ticks = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100

    def from_proc() -> float:
        fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / ticks  # utime + stime

    return from_proc


def descendants(pid: int) -> list[int]:
    """Every live descendant of ``pid`` (Linux /proc), children first."""
    found: list[int] = []
    pending = [pid]
    while pending:
        parent = pending.pop()
        with contextlib.suppress(OSError):
            for task in os.listdir(f"/proc/{parent}/task"):
                with contextlib.suppress(OSError), open(f"/proc/{parent}/task/{task}/children") as handle:
                    for child in map(int, handle.read().split()):
                        if child not in found:
                            found.append(child)
                            pending.append(child)
    return found


def _signal_all(pids: Iterable[int], signum: int) -> None:
    for pid in pids:
        with contextlib.suppress(OSError):
            os.kill(pid, signum)


def host_environment(hidden: Iterable[str]) -> dict[str, str]:
    """This process's environment without any variable whose value names a ``hidden`` path (the store)."""
    hidden = [h for h in hidden if h]
    return {key: value for key, value in os.environ.items() if not any(h in value for h in hidden)}


class HostedController:
    """The worker's handle on a controller built and run in a host process (this module's docstring).

    Attributes after a successful build: ``info`` (version, name, privileged, note, trained_fidelities,
    decision_time_budget_s, reset_time_budget_s), checked here. Every request raises :class:`HostFault`
    when the controller failed it; after a timeout or a crash the host is gone.
    """

    def __init__(self, spec: str, build_limit_s: float, memory_limit_bytes: int = DEFAULT_MEMORY_LIMIT_BYTES,
                 hidden: Iterable[str] = (), reaper: bool = False) -> None:
        self.spec, self.reaper = spec, reaper
        self.process = subprocess.Popen(
            [sys.executable, "-I", os.path.abspath(__file__), str(int(memory_limit_bytes))],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=host_environment(hidden), close_fds=True,
        )
        assert self.process.stdin is not None and self.process.stdout is not None
        self.to_host, self.from_host = self.process.stdin.fileno(), self.process.stdout.fileno()
        self.cpu = _cpu_clock(self.process.pid)
        self.alive = True
        self.info: dict[str, Any] = {}
        self.build(build_limit_s)

    def build(self, build_limit_s: float) -> None:
        """Build a fresh controller object in the host (the first time: start-up and imports included)."""
        request = json.dumps({"spec": self.spec, "path": list(sys.path)})
        try:
            _, _, text = self._request(b"B" + _text(request), build_limit_s, None, "build")
            self.info = _checked_info(json.loads(text), self.spec)
        except HostFault:
            self.close()
            raise
        except ValueError:  # not JSON: the host is not the host any more
            self.close()
            raise HostFault("error", f"controller {self.spec!r}: the host sent a malformed description") from None

    # -- requests
    def reset(self, scenario_values: Sequence[float], airframe: dict[str, Any], budget_s: float,
              wall_limit_s: float) -> float:
        """Reset the controller; its wall seconds."""
        started = time.perf_counter()
        self._request(b"R" + _SCENARIO.pack(*scenario_values) + _text(json.dumps(airframe)), wall_limit_s,
                      budget_s, "reset")
        return time.perf_counter() - started

    def act(self, observation_values: Sequence[float], budget_s: float, wall_limit_s: float,
            at_time: float) -> tuple[tuple[float, float], float]:
        """The controller's command (rad) for the observation; and the decision's wall seconds."""
        started = time.perf_counter()
        command, _, _ = self._request(b"A" + _OBSERVATION.pack(*observation_values), wall_limit_s, budget_s,
                                      f"act at t = {at_time:g} s")
        return command, time.perf_counter() - started

    def finish(self, wall_limit_s: float = 5.0) -> str | None:
        """What the controller left running (threads, child processes; the host is then ended), or None."""
        parts = []
        with contextlib.suppress(HostFault):
            _, _, threads = self._request(b"F", wall_limit_s, None, "finish")
            if threads:
                parts.append(threads)
        children = [pid for pid in descendants(self.process.pid) if _running(pid)] if self.alive else []
        if self.reaper:  # escapees (setsid, double fork) were reparented to this process, not the host
            children += [pid for pid in descendants(os.getpid()) if pid != self.process.pid and _running(pid)
                         and pid not in children]
        if children:
            parts.append(f"{len(children)} child process{'es' if len(children) > 1 else ''}")
        if parts:
            self.close()
        return f"left {' and '.join(parts)} running after the episode" if parts else None

    def close(self) -> None:
        """Kill the host and every process it started (stopped first, so none forks meanwhile); reap them."""
        pid = self.process.pid
        for _ in range(50):
            tree = ([pid] if self.process.poll() is None else []) + descendants(pid)
            if self.reaper:
                tree += [p for p in descendants(os.getpid()) if p not in tree]
            if not tree:
                break
            _signal_all(tree, signal.SIGSTOP)
            _signal_all(tree, signal.SIGKILL)
            if self.reaper:  # the reparented ones are this process's children now: reap them
                with contextlib.suppress(ChildProcessError, OSError):
                    while os.waitpid(-1, os.WNOHANG)[0] > 0:
                        pass
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.process.wait(timeout=0.2)
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.process.wait(timeout=5)
        for stream in (self.process.stdin, self.process.stdout):
            with contextlib.suppress(OSError):
                stream.close()  # type: ignore[union-attr]
        self.alive = False

    # -- the pipe
    def _request(self, frame: bytes, wall_limit_s: float, budget_s: float | None,
                 what: str) -> tuple[tuple[float, float], str, str]:
        if not self.alive:
            raise HostFault("crashed", "the controller's process is gone")
        cpu_started = self.cpu_seconds()
        try:
            os.write(self.to_host, frame)
        except OSError:
            self._crashed(what)
        deadline = time.monotonic() + wall_limit_s
        header = self._read(_REPLY.size, deadline, budget_s, cpu_started, what, wall_limit_s)
        status, pitch, roll, size = _REPLY.unpack(header)
        if size > MAX_TEXT_BYTES or status not in (b"O", b"E"):
            self.close()
            raise HostFault("error", f"the controller's process sent a malformed reply to {what.split(' at ')[0]}")
        text = self._read(size, deadline, budget_s, cpu_started, what, wall_limit_s).decode("utf-8", "replace")
        cpu = self.cpu_seconds() - cpu_started
        if budget_s is not None and cpu > budget_s:
            raise HostFault("timeout", f"{what} took {cpu:.3f} s of CPU, over {_budget_name(what, budget_s)}")
        if status == b"E":
            raise HostFault("error", " ".join(text.split()) or "failed without a message")
        return (pitch, roll), status.decode(), text

    def cpu_seconds(self) -> float:
        try:
            return float(self.cpu())
        except (OSError, ValueError, IndexError):
            return 0.0  # gone: the read that follows reports the crash

    def _read(self, size: int, deadline: float, budget_s: float | None, cpu_started: float, what: str,
              wall_limit_s: float) -> bytes:
        data = b""
        while len(data) < size:
            now = time.monotonic()
            if budget_s is not None and (cpu := self.cpu_seconds() - cpu_started) > budget_s:
                self.close()
                raise HostFault("timeout", f"{what} did not return before it had used {cpu:.3f} s of CPU,"
                                           f" over {_budget_name(what, budget_s)} (ended then)")
            if now >= deadline:
                self.close()
                limit = (f"{what} did not return within {wall_limit_s:g} s of wall time"
                         + (f", over {_budget_name(what, budget_s)}" if budget_s is not None else ""))
                raise HostFault("timeout", limit)
            ready, _, _ = select.select([self.from_host], [], [], min(deadline - now, _POLL_S))
            if not ready:
                continue
            try:
                chunk = os.read(self.from_host, size - len(data))
            except OSError:
                chunk = b""
            if not chunk:
                self._crashed(what)
            data += chunk
        return data

    def _crashed(self, what: str) -> None:
        try:
            code = self.process.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            code = None  # it closed its end of the pipe and lives on: its fault all the same
        self.close()
        from soarbench.harness.workers import exit_text  # the worker's side: the host never imports soarbench

        # "the worker": the host is the controller's worker process, named as an isolated worker's death is
        raise HostFault("crashed", f"{exit_text(code, 'the worker closed its pipe (exit status unknown)')}"
                                   f" in the controller's {what}")


def _running(pid: int) -> bool:
    try:
        state = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


def _budget_name(what: str, budget_s: float) -> str:
    return f"its reset budget of {budget_s:g} s" if what == "reset" else f"the decision budget of {budget_s:g} s"


def _checked_info(info: Any, spec: str) -> dict[str, Any]:
    """The host's description of the built controller, each field checked (the host may be hostile)."""
    def refuse(what: str) -> HostFault:
        return HostFault("error", f"controller {spec!r}: {what}")

    if not isinstance(info, dict):
        raise refuse("the host sent no description")
    version, name, note = info.get("version"), info.get("name"), info.get("note")
    if not isinstance(version, str) or not version or len(version) > 200 or "\n" in version:
        raise refuse(f"version must be a one-line string of at most 200 characters, got {version!r:.80}")
    if name is not None and not isinstance(name, str):
        raise refuse("name must be a string")
    fidelities = info.get("trained_fidelities")
    if fidelities is not None and not (isinstance(fidelities, list) and all(isinstance(f, str) for f in fidelities)):
        raise refuse("trained_fidelities must be names")
    from soarbench.controllers import are_scenario_digests  # the worker's side: the host never imports soarbench

    training = info.get("training_scenario_digests")
    if training is not None and not (isinstance(training, list) and are_scenario_digests(training)):
        raise refuse("training_scenario_digests must be scenario digests (strings)")
    budgets = {}
    for key in ("decision_time_budget_s", "reset_time_budget_s"):
        value = info.get(key)
        if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0.0):
            raise refuse(f"{key} must be a finite number of seconds >= 0, got {value!r:.40}")
        budgets[key] = float(value)
    return {"version": version, "name": name, "privileged": info.get("privileged") is True,
            "note": note if isinstance(note, str) else None,
            "trained_fidelities": tuple(fidelities) if fidelities is not None else None,
            "training_scenario_digests": tuple(training) if training is not None else None, **budgets}


if __name__ == "__main__":
    main(sys.argv)
