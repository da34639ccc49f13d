"""The controller host: a non-privileged controller in its own interpreter (``docs/decisions/0008-*``).

The episode worker starts ``python -I <this file> <memory limit in bytes>`` (:class:`HostedController`), or
on Linux has its zygote fork one (:func:`zygote`: the same start, numpy and torch already imported);
the host builds the controller from its spec, with the public controller API (:mod:`soarbench.controllers`)
and what the controller's own module imports, never the simulator, the metrics, the record or the store,
which stay in the worker. Between the two there is a pipe (the host's stdin and stdout; the controller's
own prints go to stderr) of fixed-layout little-endian numbers, never pickle:

* worker -> host, first: the containment (what it may write and read: :func:`host_readable`) as
  length-prefixed UTF-8 JSON; then one kind byte, then ``B`` build: the spec and ``sys.path`` as
  length-prefixed UTF-8 JSON; ``R`` reset: 11 float64 (horizon, the limits, the start state) and the
  airframe's fields as JSON text; ``A`` act: the observation's 15 float64 (:data:`OBSERVATION_FIELDS`); ``F`` finish;
  ``C`` catalogue: registered names and ``sys.path`` as JSON (:meth:`HostedController.catalogue`).
* host -> worker: a status byte (``O`` done, ``E`` the controller failed), two float64 (the command in rad),
  then a UTF-8 text with a u32 length prefix (an error's one line, the build's description, leftovers).

Everything the host says is checked by the worker, which holds every limit: the deadline (wall clock,
waited for in the worker), the per-decision CPU budget (the host's CPU clock, read from outside), the
kill of the host's whole process tree at the episode's end. The top of this module imports the standard
library only, so the host starts without soarbench's simulator; the worker imports it as a module.

Containment, set by the host on itself before any controller code runs (:func:`contain`; what each
covers where, and what it does not: docs/decisions/0008-controller-containment.md):

* memory: RLIMIT_AS (``--memory-limit``, default 4 GiB); no core files.
* processes: RLIMIT_NPROC at the user's task count now plus :func:`process_margin` (the limit is per real
  user and counts threads; the kernel never applies it to root, so as root there is none).
* the filesystem (Linux Landlock, where the kernel offers it: :func:`landlock_abi`): write nowhere but a
  fresh scratch folder (its ``TMPDIR``, removed with the host), the character devices a program writes to
  (``/dev/null``, a GPU's) and the folders the user names in ``$SOARBENCH_HOST_WRITABLE``: so not the
  results store or its folder, the compile cache and its record, the package's code and data. Read and
  execute only what the host needs (:func:`host_readable`: the Python installation, the import path,
  soarbench and the controller's own module, the system's libraries; ``$SOARBENCH_HOST_READABLE`` adds
  more), never the results store, the shipped references (:func:`privileged_paths`) or another process's
  ``/proc`` files (the store's path is in the worker's command line). Landlock also keeps the host from
  ptracing any process outside it (the worker, the run), with ABI 4 from any TCP connection or listening
  port (the shipped references are public on the web), and with ABI 6 from signalling processes outside or
  reaching their abstract unix sockets. Where the kernel has no Landlock, ``soarbench run`` says so once
  (:func:`containment_note`).
* sockets (a seccomp filter, set last, on x86_64 and aarch64 where the kernel has seccomp filters:
  :func:`restrict_sockets`): UDP and every other socket but a unix one are refused, ``socket`` and
  ``socketpair`` of any family but AF_UNIX fail with EACCES (raw, packet, netlink; TCP too, at any Landlock
  ABI), and so do ``io_uring_setup`` (io_uring makes sockets of its own) and every syscall of another ABI
  (i386, x32). Unix sockets stay (Python's own, glibc's nscd); the pipe to the worker is two pipes.
  Where there is no such filter, ``soarbench run`` says so once too (:func:`containment_note`).
* as root, every capability is dropped (the bounding set too), so the host cannot load a kernel module,
  remount, or raise its limits again.

The compile cache is read-only in the host (``SOARBENCH_CACHE_READ_ONLY``, :mod:`soarbench.model.compiled`).
"""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import select
import signal
import struct
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from typing import Any

OBSERVATION_FIELDS = ("time", "tau", "updraft", "updraft_left", "updraft_right", "airspeed", "altitude", "x", "y",
                      "roll", "pitch", "heading", "climb_rate", "energy_rate", "energy")
SCENARIO_FIELDS = ("horizon", "min_altitude", "min_airspeed", "max_airspeed")  # then the 7 of START_FIELDS
DEFAULT_MEMORY_LIMIT_BYTES = 4 << 30  # address space of the host: a controller, a network, numpy, torch [C]
MAX_TEXT_BYTES = 1 << 16  # the longest text either side accepts
MAX_CONTAINMENT_BYTES = 1 << 22  # the longest list of writable and readable paths the host accepts
_OBSERVATION = struct.Struct(f"<{len(OBSERVATION_FIELDS)}d")
_SCENARIO = struct.Struct("<11d")
_REPLY = struct.Struct("<c2dI")  # status, pitch_cmd, roll_cmd, text length
_LENGTH = struct.Struct("<I")
_POLL_S = 0.02  # how often the worker looks at the host's CPU clock while it waits for a reply
_READ_BYTES = 1 << 16  # the host's read size: a request's frame in one read
# the libraries a zygote may import before it forks hosts (numpy always: every build imports it), each only
# once a host has loaded it from the same file: third-party code, never a controller's own or soarbench's
PRELOADABLE = ("numpy", "torch", "stable_baselines3")
_PID = struct.Struct("<q")
# the marker soarbench/__init__.py looks for on __main__: a host flies no env, so it skips gymnasium's import
SOARBENCH_CONTROLLER_HOST = True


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
    def __init__(self, channel_in: int, channel_out: int, not_contained: str | None = None) -> None:
        self.channel_in, self.channel_out = channel_in, channel_out
        self.not_contained = not_contained  # set: no controller code runs here
        self.controller: Any = None
        self.spec = ""
        self.factory: Any = None  # looked up once: each build makes a fresh object from it
        self.observation: Any = None  # soarbench.controllers.Observation, imported at the first act
        self.pending = b""  # read from the pipe, not yet taken

    def read(self, size: int) -> bytes:
        # one os.read takes a whole request (the worker writes each in one write and waits for the reply)
        while len(self.pending) < size:
            chunk = os.read(self.channel_in, max(size - len(self.pending), _READ_BYTES))
            if not chunk:
                os._exit(0)  # the worker is gone: nothing left to answer
            self.pending += chunk
        data, self.pending = self.pending[:size], self.pending[size:]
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
            elif kind == b"C":
                self.catalogue(json.loads(self.read_text()))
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
        if self.not_contained is not None:
            self.reply(b"E", text=f"controller {spec!r} could not be built: {self.not_contained}")
            return
        sys.path[:] = [str(entry) for entry in request["path"]]  # the worker's: its working directory included
        try:
            import numpy  # noqa: F401  (command_values' converter: imported in the build, so no decision pays for it)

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
                "libraries": loaded_libraries(),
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

    def catalogue(self, request: dict[str, Any]) -> None:
        """What each registered controller's target says of itself once imported: whether an optional
        dependency is missing, whether it is ``expensive``, its population of training seeds."""
        if self.not_contained is not None:
            self.reply(b"E", text=f"the registered controllers could not be listed: {self.not_contained}")
            return
        sys.path[:] = [str(entry) for entry in request["path"]]
        entries: dict[str, dict[str, Any]] = {}
        for name in map(str, request["names"]):
            try:
                from soarbench.controllers import (
                    ControllerLoadError,
                    ControllerNeedsExtra,
                    _members,
                    controller_factory,
                )

                try:
                    factory = controller_factory(name)
                    entries[name] = {"expensive": bool(getattr(factory, "expensive", False)),
                                     "population": list(_members(factory))}
                except ControllerNeedsExtra as error:
                    entries[name] = {"needs": str(error.module)}
                except ControllerLoadError as error:
                    entries[name] = {"error": str(error).splitlines()[0] if str(error) else one_line(error)}
            except BaseException as error:  # noqa: BLE001 - whatever a plug-in's import raised is the plug-in's
                entries[name] = {"error": f"controller {name!r} could not be loaded: {one_line(error)}"}
        self.reply(b"O", text=json.dumps(entries))

    def reset(self, values: Sequence[float], airframe: dict[str, Any]) -> tuple[float, float]:
        from soarbench.controllers import PublicScenario

        head = len(SCENARIO_FIELDS)
        scenario = PublicScenario(*values[:head], start_values=tuple(values[head:]), airframe_values=airframe)
        self.controller.reset(scenario, 0)  # seed 0: nothing of the realisation is the controller's to know
        return 0.0, 0.0

    def act(self, values: Sequence[float]) -> tuple[float, float]:
        if self.observation is None:
            from soarbench.controllers import Observation

            self.observation = Observation
        # positional: OBSERVATION_FIELDS are Observation's fields in order (tests/harness/test_controller_host.py)
        return command_values(self.controller.act(self.observation(*values)))


def _leftover_threads() -> str:
    import threading

    blamed = [t for t in threading.enumerate() if t is not threading.main_thread() and t.is_alive() and not t.daemon]
    if not blamed:
        return ""
    return f"{len(blamed)} thread{'s' if len(blamed) > 1 else ''} ({blamed[0].name})"


# ------------------------------------------------------------------------------- containment

WRITABLE_VARIABLE = "SOARBENCH_HOST_WRITABLE"  # os.pathsep-separated folders the host may write too [C]
# character devices a program opens for writing: the null devices, a terminal, a GPU's (CUDA opens them O_RDWR)
WRITABLE_DEVICES = ("/dev/null", "/dev/zero", "/dev/full", "/dev/random", "/dev/urandom", "/dev/tty")
WRITABLE_DEVICE_PATTERNS = ("/dev/nvidia*", "/dev/dri")
READABLE_VARIABLE = "SOARBENCH_HOST_READABLE"  # os.pathsep-separated files and folders the host may read too [C]
REFERENCES_PACKAGE = "soarbench.optimal"  # its data folder holds the shipped references, never readable by a controller
# the soarbench distribution's package folders: an editable install maps the last two to the checkout's baselines/
# and optimal/ folders, outside soarbench's own, so each is granted by itself
SOARBENCH_PACKAGES = ("soarbench", "soarbench.baselines", "soarbench.optimal")
# what a Python program reads of the system (measured with strace on the shipped controllers: the dynamic
# loader's cache and libraries, locales, time zones, OpenSSL's configuration, the CPU topology that glibc's
# and torch's thread counts come from), name resolution's files, and a GPU's driver tree [C]
SYSTEM_READABLE = ("/usr", "/bin", "/sbin", "/lib", "/lib32", "/lib64", "/libx32", "/etc/ld.so.cache",
                   "/etc/ld.so.conf", "/etc/ld.so.conf.d", "/etc/localtime", "/etc/timezone", "/etc/ssl/openssl.cnf",
                   "/etc/ssl/certs", "/etc/ca-certificates", "/etc/passwd", "/etc/group", "/etc/nsswitch.conf",
                   "/etc/hosts", "/etc/resolv.conf", "/etc/gai.conf", "/etc/host.conf", "/proc/cpuinfo",
                   "/proc/meminfo", "/proc/stat", "/proc/driver/nvidia", "/sys/devices", "/sys/bus",
                   "/sys/fs/cgroup")
OWN_READABLE = ("/proc/self",)  # resolved in the host: its own /proc/PID, not the worker's (argv, environ)
# Python installations other than the worker's own sys.path entries: never readable through /usr or the stdlib
_OTHER_SITE_PACKAGES = ("/usr/lib/python3*/*-packages", "/usr/lib64/python3*/*-packages",
                        "/usr/local/lib/python3*/*-packages", "/usr/lib/python3/dist-packages")

# Landlock (linux/landlock.h): the same syscall numbers on every architecture
_LANDLOCK_CREATE_RULESET, _LANDLOCK_ADD_RULE, _LANDLOCK_RESTRICT_SELF = 444, 445, 446
_LANDLOCK_CREATE_RULESET_VERSION, _LANDLOCK_RULE_PATH_BENEATH = 1, 1
_FS_EXECUTE, _FS_WRITE_FILE, _FS_READ_FILE, _FS_READ_DIR = 1 << 0, 1 << 1, 1 << 2, 1 << 3
_FS_WRITES_ABI1 = sum(1 << bit for bit in (1, *range(4, 13)))  # write, remove and make every kind of file
_FS_REFER, _FS_TRUNCATE, _FS_IOCTL_DEV = 1 << 13, 1 << 14, 1 << 15  # ABI 2, 3, 5
_NET_BIND_TCP, _NET_CONNECT_TCP = 1 << 0, 1 << 1  # ABI 4
_SCOPE_ABSTRACT_UNIX_SOCKET, _SCOPE_SIGNAL = 1 << 0, 1 << 1  # ABI 6
_PR_SET_NO_NEW_PRIVS, _PR_CAPBSET_DROP, _PR_CAP_AMBIENT, _PR_CAP_AMBIENT_CLEAR_ALL = 38, 24, 47, 4
_LINUX_CAPABILITY_VERSION_3 = 0x20080522

# seccomp (the kernel's Documentation/userspace-api/seccomp_filter.rst; linux/seccomp.h, linux/filter.h,
# linux/audit.h): a classic BPF program over struct seccomp_data {int nr; u32 arch; u64 ip; u64 args[6]}
_SECCOMP_SET_MODE_FILTER, _SECCOMP_FILTER_FLAG_TSYNC = 1, 1  # TSYNC: every thread of the process, not the caller's
_SECCOMP_RET_ALLOW, _SECCOMP_RET_ERRNO = 0x7FFF0000, 0x00050000  # ERRNO: the syscall fails, errno = the low 16 bits
_BPF_LD_W_ABS, _BPF_JEQ_K, _BPF_JSET_K, _BPF_RET_K = 0x20, 0x15, 0x45, 0x06  # BPF_LD|BPF_W|BPF_ABS, BPF_JMP|...
_SECCOMP_NR, _SECCOMP_ARCH, _SECCOMP_ARG0_LOW = 0, 4, 16  # offsets; args[0]'s low word on a little-endian machine
_AF_UNIX = 1
_X32_SYSCALL_BIT = 0x40000000  # x86_64's x32 ABI: same arch value, the number with this bit set
_AUDIT_ARCH_X86_64 = 0xC000003E
# the 64-bit little-endian ABIs the filter is written for: (AUDIT_ARCH_*, seccomp, socket, socketpair, io_uring_setup)
SECCOMP_ARCHITECTURES = {"x86_64": (_AUDIT_ARCH_X86_64, 317, 41, 53, 425), "aarch64": (0xC00000B7, 277, 198, 199, 425)}


def _libc() -> Any:
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    libc.syscall.restype = ctypes.c_long
    return libc


def landlock_abi() -> int:
    """The kernel's Landlock ABI version (1, 2, ...), or 0 where there is none (not Linux, a kernel without
    it, Landlock off at boot, a seccomp filter refusing the call)."""
    if not sys.platform.startswith("linux"):
        return 0
    try:
        import ctypes

        abi = _libc().syscall(_LANDLOCK_CREATE_RULESET, None, ctypes.c_size_t(0),
                              ctypes.c_uint32(_LANDLOCK_CREATE_RULESET_VERSION))
    except (OSError, AttributeError):
        return 0
    return max(0, int(abi))


def containment_note() -> str | None:
    """The line ``soarbench run`` prints where the controller's process cannot be kept off the filesystem
    (no Landlock) or off the network (no seccomp filter: :func:`seccomp_available`); None where it can."""
    lacking = []
    abi = landlock_abi()
    if abi < 1:
        lacking.append("filesystem containment is not available on this machine (no Landlock in this kernel): a"
                       " controller's own process can read and write wherever this user can, the results store, the"
                       " shipped references, the compile cache and soarbench's files included")
    if not seccomp_available():
        where = "in this kernel" if seccomp_architecture() else f"for this architecture ({_machine()})"
        reach = "UDP and every socket family but TCP" if abi >= 4 else "the network (TCP, UDP, every socket family)"
        lacking.append(f"network containment is not available on this machine (no seccomp filter {where}): a"
                       f" controller's own process can use {reach}, where the shipped references are public")
    if not lacking:
        return None
    return f"{'; '.join(lacking)} (docs/decisions/0008-controller-containment.md)"


def _machine() -> str:
    import platform

    return platform.machine()


def seccomp_architecture() -> tuple[int, int, int, int, int] | None:
    """This process's entry of :data:`SECCOMP_ARCHITECTURES`, or None: not Linux, another architecture, or a
    32-bit or big-endian interpreter (whose syscalls carry another arch value and other numbers)."""
    if not sys.platform.startswith("linux") or sys.byteorder != "little" or struct.calcsize("P") != 8:
        return None
    return SECCOMP_ARCHITECTURES.get(_machine())


def seccomp_available() -> bool:
    """Whether the socket filter (:func:`restrict_sockets`) can go in here: an architecture it is written for,
    and a kernel with seccomp filters. The probe installs nothing: ``seccomp(SECCOMP_SET_MODE_FILTER, 0, NULL)``
    fails with EFAULT where filters exist, EINVAL or ENOSYS where they do not (or a filter refusing the call)."""
    architecture = seccomp_architecture()
    if architecture is None:
        return False
    import ctypes

    try:
        result = _libc().syscall(ctypes.c_long(architecture[1]), ctypes.c_uint(_SECCOMP_SET_MODE_FILTER),
                                 ctypes.c_uint(0), None)
    except (OSError, AttributeError):
        return False
    return result == -1 and ctypes.get_errno() == errno.EFAULT


def socket_filter(architecture: Sequence[int]) -> list[tuple[int, int, int, int]]:
    """The BPF program of :func:`restrict_sockets` for an entry of :data:`SECCOMP_ARCHITECTURES`, as
    ``(code, jt, jf, k)`` instructions: socket(2) and socketpair(2) with a domain other than AF_UNIX, and
    io_uring_setup(2), return EACCES; so does every syscall of another ABI (an x86_64 process can make
    i386 syscalls through ``int 0x80``, and x32 ones: their numbers mean other calls, socketcall among them)."""
    audit, _, socket_nr, socketpair_nr, io_uring_setup_nr = architecture
    # a string is a label; a jump names one, resolved below to the kernel's offset (instructions skipped)
    body: list[str | tuple[int, int | str, int | str, int]] = [
        (_BPF_LD_W_ABS, 0, 0, _SECCOMP_ARCH),
        (_BPF_JEQ_K, 0, "deny", audit),
        (_BPF_LD_W_ABS, 0, 0, _SECCOMP_NR),
        *([(_BPF_JSET_K, "deny", 0, _X32_SYSCALL_BIT)] if audit == _AUDIT_ARCH_X86_64 else []),
        (_BPF_JEQ_K, "deny", 0, io_uring_setup_nr),  # io_uring makes sockets without socket(2)
        (_BPF_JEQ_K, "domain", 0, socket_nr),
        (_BPF_JEQ_K, "domain", "allow", socketpair_nr),
        "domain",
        (_BPF_LD_W_ABS, 0, 0, _SECCOMP_ARG0_LOW),  # the kernel reads the domain as an int: the low 32 bits
        (_BPF_JEQ_K, "allow", "deny", _AF_UNIX),
        "allow",
        (_BPF_RET_K, 0, 0, _SECCOMP_RET_ALLOW),
        "deny",
        (_BPF_RET_K, 0, 0, _SECCOMP_RET_ERRNO | errno.EACCES),
    ]
    labels: dict[str, int] = {}
    instructions: list[tuple[int, int | str, int | str, int]] = []
    for item in body:
        if isinstance(item, str):
            labels[item] = len(instructions)
        else:
            instructions.append(item)

    def offset(target: int | str, at: int) -> int:
        return target if isinstance(target, int) else labels[target] - at - 1

    return [(code, offset(jt, at), offset(jf, at), k) for at, (code, jt, jf, k) in enumerate(instructions)]


def process_margin() -> int:
    """Tasks (processes and threads) the host may add to its user's count: room for a network's thread pools
    and the other hosts of a parallel run, not for a fork bomb [C]."""
    return max(1024, 64 * (os.cpu_count() or 1))


def user_tasks(uid: int) -> int:
    """Tasks (threads) of every process whose real user is ``uid`` (Linux /proc): what RLIMIT_NPROC counts."""
    count = 0
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        with contextlib.suppress(OSError, ValueError, IndexError):
            fields = dict(line.split(":", 1) for line in open(f"/proc/{entry}/status").read().splitlines()
                          if ":" in line)
            if int(fields["Uid"].split()[0]) == uid:
                count += int(fields["Threads"])
    return count


def limit_processes(margin: int) -> int | None:
    """RLIMIT_NPROC (soft and hard) at the user's task count + ``margin`` (never above the current limit);
    the limit set, or None where it means nothing: as root (the kernel exempts uid 0), or without /proc."""
    import resource

    if os.getuid() == 0 or not os.path.isdir("/proc/self/task"):
        return None
    soft, hard = resource.getrlimit(resource.RLIMIT_NPROC)
    limit = user_tasks(os.getuid()) + margin
    if hard != resource.RLIM_INFINITY:
        limit = min(limit, hard)
    resource.setrlimit(resource.RLIMIT_NPROC, (limit, limit))
    return limit


def restrict_filesystem(writable: Sequence[str], readable: Sequence[Sequence[str]] | None = None) -> int:
    """Landlock this process (and everything it starts): writes only beneath ``writable`` and to the devices of
    :data:`WRITABLE_DEVICES`; with ABI 4, no TCP connection or listening port at all (UDP is beyond Landlock:
    :func:`restrict_sockets`); with ABI 6, no signals to and no abstract unix sockets of processes outside.

    ``readable``: ``(path, kind)`` pairs, the only places it may then read and execute (:func:`host_readable`):
    kind ``"read"`` a file, or a folder with everything beneath it; ``"list"`` a folder's names (and those of
    every folder beneath it), none of their contents. Its own ``/proc/self``, the devices and ``writable`` are
    readable too. None: reading and executing stay allowed everywhere. Returns the ABI; raises OSError where
    it cannot."""
    import ctypes
    import glob

    abi = landlock_abi()
    if abi < 1:
        raise OSError("this kernel has no Landlock")
    reads = _FS_READ_FILE | _FS_READ_DIR | _FS_EXECUTE if readable is not None else 0
    handled = _FS_WRITES_ABI1 | (_FS_REFER if abi >= 2 else 0) | (_FS_TRUNCATE if abi >= 3 else 0) \
        | (_FS_IOCTL_DEV if abi >= 5 else 0) | reads
    # a controller needs no network: TCP handled with no rule granting it is refused (EACCES), so a host
    # reaches no copy of the truth (the shipped references are public on the web, a server beside the run) [C]
    network = _NET_BIND_TCP | _NET_CONNECT_TCP if abi >= 4 else 0
    scoped = _SCOPE_ABSTRACT_UNIX_SOCKET | _SCOPE_SIGNAL if abi >= 6 else 0

    class RulesetAttr(ctypes.Structure):
        _fields_ = [("handled_access_fs", ctypes.c_uint64), ("handled_access_net", ctypes.c_uint64),
                    ("scoped", ctypes.c_uint64)]

    class PathBeneathAttr(ctypes.Structure):
        _pack_ = 1
        _fields_ = [("allowed_access", ctypes.c_uint64), ("parent_fd", ctypes.c_int32)]

    libc = _libc()

    def check(result: int, what: str) -> int:
        if result < 0:
            error = ctypes.get_errno()
            raise OSError(error, f"{what}: {os.strerror(error)}")
        return result

    # the struct as long as this ABI knows it: the kernel refuses fields it does not know unless they are 0
    size = 8 if abi < 4 else 16 if abi < 6 else 24
    attr = RulesetAttr(handled, network, scoped)
    ruleset = check(libc.syscall(_LANDLOCK_CREATE_RULESET, ctypes.byref(attr), ctypes.c_size_t(size),
                                 ctypes.c_uint32(0)), "landlock_create_ruleset")
    try:
        file_rights = handled & (_FS_WRITE_FILE | _FS_TRUNCATE | _FS_IOCTL_DEV | _FS_READ_FILE | _FS_EXECUTE)
        devices = [*WRITABLE_DEVICES, *(p for pattern in WRITABLE_DEVICE_PATTERNS for p in glob.glob(pattern))]
        rules = [(path, handled) for path in writable] + [(path, file_rights & ~_FS_EXECUTE) for path in devices]
        if readable is not None:
            kinds = {"read": reads, "list": _FS_READ_DIR}
            rules += [(path, kinds[kind]) for path, kind in [*readable, *((p, "read") for p in OWN_READABLE)]]
        for path, rights in rules:
            try:
                parent = os.open(path, os.O_PATH | os.O_CLOEXEC)
            except OSError:
                continue  # not on this machine (a device), or gone
            try:
                if not os.path.isdir(path):
                    rights &= file_rights  # a file takes file rights only
                if not rights:
                    continue  # a folder's names asked for, a file given
                rule = PathBeneathAttr(rights, parent)
                check(libc.syscall(_LANDLOCK_ADD_RULE, ruleset, _LANDLOCK_RULE_PATH_BENEATH, ctypes.byref(rule),
                                   ctypes.c_uint32(0)), f"landlock_add_rule {path}")
            finally:
                os.close(parent)
        check(libc.prctl(_PR_SET_NO_NEW_PRIVS, 1, 0, 0, 0), "PR_SET_NO_NEW_PRIVS")
        check(libc.syscall(_LANDLOCK_RESTRICT_SELF, ruleset, ctypes.c_uint32(0)), "landlock_restrict_self")
    finally:
        os.close(ruleset)
    return abi


def restrict_sockets() -> None:
    """Seccomp this process (every thread, and everything it starts): no socket of any family but AF_UNIX,
    no io_uring (:func:`socket_filter`), every other syscall as before. Landlock has no rules for UDP, raw or
    other sockets, nor for TCP below ABI 4. The host needs none: its pipe to the worker is two pipes, and
    Python, numpy, torch and glibc's nscd make only unix sockets. Raises OSError where it cannot (nothing
    installed then)."""
    import ctypes

    architecture = seccomp_architecture()
    if architecture is None:
        raise OSError(f"no seccomp filter is written for this architecture ({_machine()})")
    program = socket_filter(architecture)

    class SockFilter(ctypes.Structure):
        _fields_ = [("code", ctypes.c_uint16), ("jt", ctypes.c_uint8), ("jf", ctypes.c_uint8), ("k", ctypes.c_uint32)]

    class SockFprog(ctypes.Structure):
        _fields_ = [("len", ctypes.c_ushort), ("filter", ctypes.POINTER(SockFilter))]

    instructions = (SockFilter * len(program))(*program)
    fprog = SockFprog(len(program), ctypes.cast(instructions, ctypes.POINTER(SockFilter)))
    libc = _libc()
    if libc.prctl(_PR_SET_NO_NEW_PRIVS, 1, 0, 0, 0) != 0:  # the kernel's condition for an unprivileged filter
        error = ctypes.get_errno()
        raise OSError(error, f"PR_SET_NO_NEW_PRIVS: {os.strerror(error)}")
    result = libc.syscall(ctypes.c_long(architecture[1]), ctypes.c_uint(_SECCOMP_SET_MODE_FILTER),
                          ctypes.c_uint(_SECCOMP_FILTER_FLAG_TSYNC), ctypes.byref(fprog))
    if result > 0:  # TSYNC: the thread that could not take it (it has a filter of its own)
        raise OSError(f"seccomp: thread {result} cannot take the socket filter")
    if result != 0:
        error = ctypes.get_errno()
        raise OSError(error, f"seccomp: {os.strerror(error)}")


def drop_capabilities() -> bool:
    """As root (effective uid 0): drop every capability, the bounding and ambient sets too, so that no program
    this process starts gets one back. False where there was nothing to drop (not root, not Linux)."""
    import ctypes

    if os.geteuid() != 0 or not sys.platform.startswith("linux"):
        return False
    libc = _libc()
    try:
        last = int(open("/proc/sys/kernel/cap_last_cap").read())
    except (OSError, ValueError):
        last = 63
    for capability in range(last + 1):
        libc.prctl(_PR_CAPBSET_DROP, capability, 0, 0, 0)
    libc.prctl(_PR_CAP_AMBIENT, _PR_CAP_AMBIENT_CLEAR_ALL, 0, 0, 0)
    header = (ctypes.c_uint32 * 2)(_LINUX_CAPABILITY_VERSION_3, 0)
    data = (ctypes.c_uint32 * 6)()  # effective, permitted, inheritable: twice (capabilities 0-31, 32-63)
    if libc.capset(ctypes.byref(header), ctypes.byref(data)) != 0:
        error = ctypes.get_errno()
        raise OSError(error, f"capset: {os.strerror(error)}")
    return True


def contain(memory_bytes: int, writable: Sequence[str], readable: Sequence[Sequence[str]] | None = None) -> str | None:
    """Every limit of the host on itself (this module's docstring), before any controller code runs.

    None when all that the machine offers is in place; else the one line saying what could not be set
    although the machine offers it (the host then refuses to build the controller).
    """
    import resource

    if memory_bytes > 0:
        resource.setrlimit(resource.RLIMIT_AS, (memory_bytes, memory_bytes))
    with contextlib.suppress(ValueError, OSError):
        resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    try:
        limit_processes(process_margin())
        drop_capabilities()  # first: it reads /proc/sys, which the Landlocked host may not
        if landlock_abi() >= 1:
            restrict_filesystem(writable, readable)
        if seccomp_available():
            restrict_sockets()  # last: nothing of the host's set-up needs a socket, but nothing after may make one
    except (OSError, ValueError) as error:
        return f"the controller's process could not be contained: {one_line(error)}"
    return None


def loaded_libraries() -> dict[str, str]:
    """The :data:`PRELOADABLE` libraries this process has imported -> the file each was imported from."""
    return {name: str(getattr(sys.modules[name], "__file__", None)) for name in PRELOADABLE if name in sys.modules}


def _preload(libraries: dict[str, str]) -> None:
    """Import each of ``libraries`` (name -> file) that is :data:`PRELOADABLE` and resolves here to that file."""
    import importlib
    import importlib.util

    for name, origin in libraries.items():
        if name in PRELOADABLE and name not in sys.modules:
            with contextlib.suppress(Exception):
                found = importlib.util.find_spec(name)
                if found is not None and found.origin == origin:
                    importlib.import_module(name)


def zygote(channel_fd: int) -> None:
    """Fork controller hosts on request (``--zygote``): a copy of a process that has imported the standard
    library, this file and :data:`PRELOADABLE` libraries only, so a host starts in milliseconds instead of
    importing numpy and torch again (:class:`Zygote`, the worker's side). It runs no controller code and
    knows nothing of the run; each host contains itself after the fork as a spawned one does (:func:`main`).

    A request (a unix datagram): JSON ``{"memory": bytes, "environment": {...}, "libraries": {name: file}}``
    with the two ends of the host's pipe (its stdin's read end, its stdout's write end) attached. The reply:
    the host's pid, 0 where it could not fork. The host is forked twice, so it is reparented to the worker
    (the subreaper), which waits for it as for a child of its own.
    """
    import socket

    with contextlib.suppress(Exception):
        _libc().prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG: dies with its worker
    with contextlib.suppress(ImportError):
        import numpy  # noqa: F401  (every build imports it)
    channel = socket.socket(fileno=channel_fd)
    while True:
        try:
            message, fds, _, _ = socket.recv_fds(channel, MAX_CONTAINMENT_BYTES, 2)
        except OSError:
            os._exit(0)
        if not message:
            os._exit(0)  # the worker is gone
        pid = 0
        try:
            request = json.loads(message.decode("utf-8"))
            _preload(dict(request.get("libraries", {})))
            if len(fds) == 2:
                pid = _fork_host(channel, fds, request)
        except Exception:  # noqa: BLE001 - a request it cannot serve: pid 0, the worker spawns the host instead
            pid = 0
        finally:
            for fd in fds:
                with contextlib.suppress(OSError):
                    os.close(fd)
        try:
            channel.sendall(_PID.pack(pid))
        except OSError:
            os._exit(0)


def _fork_host(channel: Any, fds: Sequence[int], request: dict[str, Any]) -> int:
    """Fork the host twice (the middle process exits at once) and return its pid."""
    read_pid, write_pid = os.pipe()
    middle = os.fork()
    if middle == 0:
        try:
            host = os.fork()
            if host == 0:
                os.close(read_pid)
                os.close(write_pid)
                _become_host(channel, fds, request)
            os.write(write_pid, _PID.pack(host))
        finally:
            os._exit(0)
    os.close(write_pid)
    try:
        data = _read_exactly(read_pid, _PID.size)
    finally:
        os.close(read_pid)
        os.waitpid(middle, 0)  # once the middle one is gone, the host's parent is the worker
    return int(_PID.unpack(data)[0])


def _become_host(channel: Any, fds: Sequence[int], request: dict[str, Any]) -> None:
    """In the forked host: the pipe on stdin and stdout, the host's own environment, then :func:`main`."""
    try:
        channel.close()
        os.dup2(fds[0], 0)
        os.dup2(fds[1], 1)
        for fd in fds:
            os.close(fd)
        os.environ.clear()
        os.environ.update({str(key): str(value) for key, value in request["environment"].items()})
        import tempfile

        tempfile.tempdir = None  # read $TMPDIR afresh: its scratch folder
        main([sys.argv[0], str(int(request["memory"]))])
    finally:
        os._exit(0)


def main(argv: Sequence[str]) -> None:
    # the first frame on the pipe: what it may write and read (on stdin, not in argv: a long list of paths)
    (size,) = _LENGTH.unpack(_read_exactly(0, _LENGTH.size))
    request = json.loads(_read_exactly(0, min(size, MAX_CONTAINMENT_BYTES)).decode("utf-8"))
    not_contained = contain(int(argv[1]), request["writable"], request["readable"])
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            _libc().prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG: dies with its worker
    # the pipe gets private descriptors; the controller's prints go to stderr, its input is empty
    channel_in, channel_out = os.dup(0), os.dup(1)
    devnull = os.open(os.devnull, os.O_RDONLY)
    os.dup2(devnull, 0)
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    _Host(channel_in, channel_out, not_contained).serve()


def _read_exactly(fd: int, size: int) -> bytes:
    data = b""
    while len(data) < size:
        chunk = os.read(fd, size - len(data))
        if not chunk:
            os._exit(0)  # the worker is gone: nothing left to answer
        data += chunk
    return data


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


def host_environment(hidden: Iterable[str], scratch: str | None = None) -> dict[str, str]:
    """This process's environment without any variable whose value names a ``hidden`` path (the store);
    the compile cache read-only (:mod:`soarbench.model.compiled`); temporary files in ``scratch``."""
    hidden = [h for h in hidden if h]
    environment = {key: value for key, value in os.environ.items() if not any(h in value for h in hidden)}
    environment["SOARBENCH_CACHE_READ_ONLY"] = "1"
    if scratch is not None:
        environment.update(TMPDIR=scratch, TEMP=scratch, TMP=scratch)
    return environment


def host_writable(scratch: str) -> list[str]:
    """The folders the host may write: its ``scratch`` folder and those of ``$SOARBENCH_HOST_WRITABLE``."""
    extra = [os.path.abspath(p) for p in os.environ.get(WRITABLE_VARIABLE, "").split(os.pathsep) if p.strip()]
    return [scratch, *extra]


def host_readable(spec: str | Sequence[str], hidden: Iterable[str] = ()) -> list[tuple[str, str]]:
    """What the host of controller ``spec`` (or of each of several specs) may read: ``(path, kind)`` rules
    (:func:`restrict_filesystem`).

    Granted: the Python installation (its standard library and executable), every entry of this process's
    ``sys.path`` (the host takes it over), the soarbench distribution's packages (:data:`SOARBENCH_PACKAGES`) and the
    controller's own (its file or
    package folder, found without importing it), the files an ``sb3:ALGO:PATH`` spec names (the model and
    its ``manifest.json``), the compile cache and its record (read-only: a controller may fly soarbench's
    plant), :data:`SYSTEM_READABLE` and ``$SOARBENCH_HOST_READABLE`` (the writable folders are readable too).
    Never readable (:func:`privileged_paths`): the ``hidden`` results store, the shipped references, a source
    checkout's git objects. Landlock cannot take a subfolder out of a granted folder, so a folder that holds
    one of these is granted entry by entry around it. The working directory, the store's folder, a source
    checkout and any other Python's site-packages are never granted whole: of the working directory (where
    the controller is the user's ``module:attribute`` or it is on ``sys.path``) and of a checkout on
    ``sys.path``, only the names, the Python modules and packages and the installed metadata
    (:func:`_grant_modules`); of the others, only what is named above inside them.
    """
    cwd = os.path.realpath(os.getcwd())
    on_path = {os.path.realpath(entry or os.curdir) for entry in sys.path if isinstance(entry, str)}
    never = privileged_paths(hidden)
    modules: list[str] = []
    files: list[str] = []
    user_given = False
    for one in [spec] if isinstance(spec, str) else spec:
        its_modules, its_files, its_user_given = _spec_modules_and_files(one)
        modules += its_modules
        files += its_files
        user_given = user_given or its_user_given
    withheld = [*never, cwd, *(os.path.dirname(p) for p in map(os.path.realpath, hidden) if p)]
    checkout = _source_checkout()
    if checkout:
        withheld.append(checkout)
    withheld += [p for pattern in (*_OTHER_SITE_PACKAGES, _base_site_packages()) for p in _glob(pattern)
                 if p not in on_path]
    rules: list[tuple[str, str]] = []
    broad = [_stdlib(), *(entry for entry in on_path if entry not in withheld), *SYSTEM_READABLE]
    for root in broad:
        _grant(root, withheld, rules)
    for folder in sorted({*(e for e in on_path if e in withheld), *([cwd] if user_given else [])}):
        _grant_modules(folder, never, rules)
    from soarbench.model.compiled import cache_dir, record_dir

    # the interpreter (a controller may start one: multiprocessing, a subprocess) and its virtual environment's file
    narrow = [sys.executable, os.path.join(sys.prefix, "pyvenv.cfg"), *_python_library(),
              *(folder for name in SOARBENCH_PACKAGES for folder in _package_folders(name)),
              *_module_locations(modules, user_given), *files, str(cache_dir()), str(record_dir()),
              *(os.path.abspath(p) for p in os.environ.get(READABLE_VARIABLE, "").split(os.pathsep) if p.strip())]
    for path in narrow:
        _grant(path, never, rules)
    return list(dict.fromkeys(rules))


def privileged_paths(hidden: Iterable[str] = ()) -> list[str]:
    """What a controller is scored by or against, never readable in its host (real paths): the results store
    ``hidden`` (and SQLite's files beside it), the shipped references (the ``data`` folder of
    :data:`REFERENCES_PACKAGE`) and, in a source checkout, its ``.git`` (every version of that file)."""
    found = [f"{path}{suffix}" for path in (os.path.realpath(h) for h in hidden if h)
             for suffix in ("", "-journal", "-wal", "-shm")]
    found += [os.path.join(folder, "data") for folder in _package_folders(REFERENCES_PACKAGE)]
    checkout = _source_checkout()
    if checkout:
        found.append(os.path.join(checkout, ".git"))
    return [os.path.realpath(path) for path in found]


def _grant(path: str, withheld: Sequence[str], rules: list[tuple[str, str]], real: bool = False) -> None:
    """``path`` readable, but nothing ``withheld`` beneath it: a folder holding one is granted entry by entry.
    ``real``: ``path`` is known to be a real path (no symbolic link in it)."""
    real_path = path if real else os.path.realpath(path)
    if real_path in withheld or not (real or os.path.exists(real_path)):
        return
    inside = os.path.join(real_path, "")
    if not any(w.startswith(inside) for w in withheld):
        rules.append((real_path, "read"))
        return
    rules.append((real_path, "list"))
    with contextlib.suppress(OSError), os.scandir(real_path) as entries:
        for entry in sorted(entries, key=lambda e: e.name):
            _grant(entry.path, withheld, rules, real=not entry.is_symlink())


def _grant_modules(folder: str, never: Sequence[str], rules: list[tuple[str, str]]) -> None:
    """Of a folder on the import path that is not granted whole (the working directory, a source checkout):
    its names (the import system lists them), its Python modules and packages (folders with an
    ``__init__``), and its installed metadata (``*.dist-info``, ``*.egg-info``: the entry points), nothing
    else (a results store, a report, a copy of the references there is not code)."""
    import importlib.machinery

    if not os.path.isdir(folder):
        return
    rules.append((folder, "list"))
    suffixes = tuple(importlib.machinery.all_suffixes())
    for name in _listing(folder):
        path = os.path.join(folder, name)
        if os.path.isdir(path):
            if name.endswith((".dist-info", ".egg-info")) or any(
                    os.path.isfile(os.path.join(path, f"__init__{suffix}")) for suffix in suffixes):
                _grant(path, never, rules)
        elif name.endswith(suffixes):
            _grant(path, never, rules)


def _listing(folder: str) -> list[str]:
    try:
        return sorted(os.listdir(folder))
    except OSError:
        return []


def _glob(pattern: str) -> list[str]:
    import glob

    return [os.path.realpath(p) for p in glob.glob(pattern)] if pattern else []


def _stdlib() -> str:
    import sysconfig

    return sysconfig.get_paths()["stdlib"]


def _base_site_packages() -> str:
    """The base interpreter's own site-packages (a virtual environment's interpreter is not its user)."""
    import sysconfig

    return sysconfig.get_paths(vars={"base": sys.base_prefix, "platbase": sys.base_exec_prefix})["purelib"]


def _python_library() -> list[str]:
    """The shared libpython an embedded or shared-build interpreter maps (a controller's subprocess needs it)."""
    import sysconfig

    folder, name = sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("LDLIBRARY")
    return [os.path.join(folder, name)] if folder and name else []


def _source_checkout() -> str | None:
    """The source checkout soarbench is imported from (the folder holding its package and pyproject.toml)."""
    for folder in _module_locations(["soarbench"], False):
        parent = os.path.dirname(os.path.realpath(folder))
        if os.path.isfile(os.path.join(parent, "pyproject.toml")):
            return parent
    return None


def _spec_modules_and_files(spec: str) -> tuple[list[str], list[str], bool]:
    """The top-level modules and the files the controller ``spec`` names, and whether it is the user's
    ``module:attribute`` (looked up in the working directory first, as :mod:`soarbench.controllers` does)."""
    from soarbench.controllers import SB3_PREFIX, available_controllers

    spec = spec.strip()
    if spec.startswith(SB3_PREFIX):
        path = spec[len(SB3_PREFIX):].partition(":")[2]
        return [], ([os.path.abspath(path), os.path.join(os.path.dirname(os.path.abspath(path)), "manifest.json")]
                    if path else []), False
    registered = available_controllers()
    base, at, _ = spec.rpartition("@")
    target = registered.get(base if at and base in registered else spec)
    if target is not None:
        return [target.partition(":")[0]], [], False
    return [spec.partition(":")[0]], [], True


def _package_folders(name: str) -> list[str]:
    """The folders of package ``name`` (dotted: its parents are imported, itself is not run), none where it is
    not installed."""
    import importlib.util

    spec = getattr(sys.modules.get(name), "__spec__", None)
    with contextlib.suppress(ImportError, ValueError):
        spec = spec or importlib.util.find_spec(name)
    return [str(folder) for folder in (spec.submodule_search_locations or [])] if spec else []


def _module_locations(names: Iterable[str], working_directory_first: bool) -> list[str]:
    """Where the top-level packages or modules of ``names`` are (package folders, or a module's file), found
    without running any of their code: from ``sys.modules`` where imported here, else by the import system's
    finders (nothing is executed for a top-level name); the working directory first where asked."""
    import importlib.machinery
    import importlib.util

    found: list[str] = []
    for name in names:
        top = name.split(".")[0]
        spec = None
        with contextlib.suppress(ImportError, ValueError, OSError):
            if working_directory_first:
                spec = importlib.machinery.PathFinder.find_spec(top, [os.getcwd()])
            if spec is None and top in sys.modules:
                spec = getattr(sys.modules[top], "__spec__", None)
            if spec is None:
                spec = importlib.util.find_spec(top)
        if spec is None:
            continue
        if spec.submodule_search_locations:
            found += [str(folder) for folder in spec.submodule_search_locations]
        elif spec.origin and os.path.isfile(spec.origin):
            found.append(spec.origin)
    return found


class HostedController:
    """The worker's handle on a controller built and run in a host process (this module's docstring).

    Attributes after a successful build: ``info`` (version, name, privileged, note, trained_fidelities,
    decision_time_budget_s, reset_time_budget_s), checked here. Every request raises :class:`HostFault`
    when the controller failed it; after a timeout or a crash the host is gone.
    """

    def __init__(self, spec: str, build_limit_s: float, memory_limit_bytes: int = DEFAULT_MEMORY_LIMIT_BYTES,
                 hidden: Iterable[str] = (), reaper: bool = False, readable_for: Sequence[str] = (),
                 zygote: Zygote | None = None) -> None:
        """Start the host and build ``spec`` in it; ``spec`` "": start it only (:meth:`catalogue`), with
        what the specs ``readable_for`` need readable. ``zygote`` (only where this process is the subreaper,
        ``reaper``): forked by it, else (or where it fails) spawned."""
        import tempfile

        self.spec, self.reaper = spec, reaper
        self.zygote = zygote if reaper else None
        hidden = tuple(hidden)
        # what it may read: computed here, where the store's path is known (the host never learns it)
        readable = host_readable(list(readable_for) or spec, hidden) if landlock_abi() >= 1 else None
        self.scratch = tempfile.mkdtemp(prefix="soarbench-host-")  # the one folder of its own it may write
        environment = host_environment(hidden, self.scratch)
        try:
            forked = self.zygote.fork(memory_limit_bytes, environment) if self.zygote is not None else None
            self.process: subprocess.Popen[bytes] | _Adopted = forked or subprocess.Popen(
                [sys.executable, "-I", os.path.abspath(__file__), str(int(memory_limit_bytes))],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=environment, close_fds=True,
            )
        except BaseException:
            _remove(self.scratch)
            raise
        assert self.process.stdin is not None and self.process.stdout is not None
        self.to_host, self.from_host = self.process.stdin.fileno(), self.process.stdout.fileno()
        self.cpu = _cpu_clock(self.process.pid)
        self.alive = True
        self.info: dict[str, Any] = {}
        containment = json.dumps({"writable": host_writable(self.scratch), "readable": readable}).encode()
        try:
            _write_all(self.to_host, _LENGTH.pack(len(containment)) + containment)
        except OSError:
            pass  # it died before reading: the build's request says so
        if spec:
            self.build(build_limit_s)

    def build(self, build_limit_s: float) -> None:
        """Build a fresh controller object in the host (the first time: start-up and imports included)."""
        request = json.dumps({"spec": self.spec, "path": list(sys.path)})
        try:
            _, _, text = self._request(b"B" + _text(request), build_limit_s, None, "build")
            self.info = _checked_info(json.loads(text), self.spec)
            if self.zygote is not None:  # the next hosts it forks have them imported already
                self.zygote.libraries.update(self.info["libraries"])
        except HostFault:
            self.close()
            raise
        except ValueError:  # not JSON: the host is not the host any more
            self.close()
            raise HostFault("error", f"controller {self.spec!r}: the host sent a malformed description") from None

    def catalogue(self, names: Sequence[str], limit_s: float) -> dict[str, dict[str, Any]]:
        """Each registered controller ``names``: ``{"needs": module}`` (an optional dependency is missing),
        ``{"error": line}`` (it does not load), else ``{"expensive": bool, "population": [seeds]}``; learnt by
        importing each one's target here, in the host, so a plug-in's module never runs in this process."""
        request = json.dumps({"names": list(names), "path": list(sys.path)})
        try:
            _, _, text = self._request(b"C" + _text(request), limit_s, None, "catalogue")
            entries = json.loads(text)
        except ValueError:
            raise HostFault("error", "the registered controllers' host sent a malformed catalogue") from None
        if not isinstance(entries, dict) or set(entries) != set(names) or not all(
                isinstance(entry, dict) for entry in entries.values()):
            raise HostFault("error", "the registered controllers' host sent a malformed catalogue")
        return entries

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

    def share_cpu(self) -> Callable[[], None]:
        """Run this thread and the host's main thread on the CPU this thread is on now, until the returned undo
        is called (one episode: :class:`soarbench.harness.runner._Hosted`).

        The two take turns, each waiting for the other's reply, so one CPU costs them no parallelism; and each
        reply then wakes a thread on the same CPU instead of one that sleeps on another. On a virtual machine a
        wake-up across CPUs costs tens of microseconds: a pipe's round trip here took 66 us across the two CPUs
        and 7 us on one. Where the episode pool has pinned the worker to a CPU (``WorkerPool._cpu``: at most as
        many workers as CPUs) this changes nothing; it serves every other episode (more workers than CPUs, an
        episode flown outside the pool). The host's other threads (torch's OpenMP pool, which
        works beside the main thread and spins while it waits) stay free: the undo gives every thread of the
        host this thread's own CPUs back, those the main thread started meanwhile included. The CPU is taken
        afresh each episode, so the scheduler's placement still spreads a run's workers and moves them off a
        busy CPU between episodes. Linux only; elsewhere, or where a step fails, the undo does what it can.
        """
        def nothing() -> None:
            return None

        if not hasattr(os, "sched_setaffinity") or not self.alive:
            return nothing
        host = self.process.pid
        own: set[int] = set()
        try:
            own = os.sched_getaffinity(0)
            cpu = int(_libc().sched_getcpu())
            if cpu not in own:
                return nothing
            os.sched_setaffinity(host, {cpu})  # a pid is its main thread's id: that thread only
            os.sched_setaffinity(0, {cpu})
        except (OSError, AttributeError, ValueError):
            pass  # the undo still gives back own: a pin that took is undone though the next step failed

        def undo() -> None:
            with contextlib.suppress(OSError, ValueError):
                if own:
                    os.sched_setaffinity(0, own)
                    for thread in os.listdir(f"/proc/{host}/task"):
                        with contextlib.suppress(OSError):  # a thread that ended meanwhile
                            os.sched_setaffinity(int(thread), own)

        return undo

    def finish(self, wall_limit_s: float = 5.0) -> str | None:
        """What the controller left running (threads, child processes; the host is then ended), or None."""
        parts = []
        with contextlib.suppress(HostFault):
            _, _, threads = self._request(b"F", wall_limit_s, None, "finish")
            if threads:
                parts.append(threads)
        children = [pid for pid in descendants(self.process.pid) if _running(pid)] if self.alive else []
        if self.reaper:  # escapees (setsid, double fork) were reparented to this process, not the host
            children += [pid for pid in self._reparented() if pid != self.process.pid and _running(pid)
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
                tree += [p for p in self._reparented() if p not in tree]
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
        _remove(self.scratch)
        self.alive = False

    def _reparented(self) -> list[int]:
        """Every process below this one (the subreaper) but the zygote, which is soarbench's."""
        spared = self.zygote.pid if self.zygote is not None else None
        return [pid for pid in descendants(os.getpid()) if pid != spared]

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
            if now >= deadline:
                self.close()
                limit = (f"{what} did not return within {wall_limit_s:g} s of wall time"
                         + (f", over {_budget_name(what, budget_s)}" if budget_s is not None else ""))
                raise HostFault("timeout", limit)
            ready, _, _ = select.select([self.from_host], [], [], min(deadline - now, _POLL_S))
            if not ready:  # its CPU clock is read while it is late (a reply in time is checked by _request)
                if budget_s is not None and (cpu := self.cpu_seconds() - cpu_started) > budget_s:
                    self.close()
                    raise HostFault("timeout", f"{what} did not return before it had used {cpu:.3f} s of CPU,"
                                               f" over {_budget_name(what, budget_s)} (ended then)")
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


ZYGOTE_WAIT_S = 60.0  # wall seconds a zygote may take to fork a host (it may first import torch)


class Zygote:
    """The worker's side of a zygote (:func:`zygote`): started once per worker and results store, it forks
    each :class:`HostedController`'s host, with the libraries earlier hosts loaded already imported."""

    def __init__(self, hidden: Iterable[str] = ()) -> None:
        import socket

        self.hidden = tuple(hidden)
        self.libraries: dict[str, str] = {}  # what hosts built here imported: the zygote imports it too
        self.channel, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        try:
            self.process = subprocess.Popen(
                [sys.executable, "-I", os.path.abspath(__file__), "--zygote", str(theirs.fileno())],
                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, env=host_environment(self.hidden),
                pass_fds=(theirs.fileno(),), close_fds=True)
        except BaseException:
            self.channel.close()
            raise
        finally:
            theirs.close()
        self.pid = self.process.pid

    @property
    def alive(self) -> bool:
        return self.process.poll() is None

    def fork(self, memory_limit_bytes: int, environment: dict[str, str]) -> _Adopted | None:
        """A host forked with ``environment``, or None where the zygote could not (it is then ended)."""
        import socket

        to_host_read, to_host = os.pipe()
        from_host, from_host_write = os.pipe()
        request = json.dumps({"memory": int(memory_limit_bytes), "environment": environment,
                              "libraries": self.libraries}).encode()
        data = b""
        try:
            socket.send_fds(self.channel, [request], [to_host_read, from_host_write])
            if select.select([self.channel], [], [], ZYGOTE_WAIT_S)[0]:
                data = self.channel.recv(_PID.size)
        except OSError:
            data = b""
        finally:
            os.close(to_host_read)
            os.close(from_host_write)
        pid = _PID.unpack(data)[0] if len(data) == _PID.size else 0
        if pid <= 0:
            os.close(to_host)
            os.close(from_host)
            if len(data) != _PID.size:  # silent, gone or garbled: not asked again
                self.close()
            return None
        return _Adopted(pid, to_host, from_host)

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.process.kill()
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.process.wait(timeout=5)
        self.channel.close()


class _Adopted:
    """A host forked by a :class:`Zygote` and reparented to this process (the subreaper): what
    :class:`HostedController` uses of ``subprocess.Popen``, on the two pipe ends it keeps."""

    def __init__(self, pid: int, to_host: int, from_host: int) -> None:
        self.pid = pid
        self.returncode: int | None = None
        self.stdin, self.stdout = os.fdopen(to_host, "wb", buffering=0), os.fdopen(from_host, "rb", buffering=0)

    def poll(self) -> int | None:
        if self.returncode is None:
            try:
                done, status = os.waitpid(self.pid, os.WNOHANG)
            except ChildProcessError:  # reaped by a sweep for zombies already: its status is lost, as Popen takes it
                self.returncode = 0
            else:
                if done:
                    self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        until = None if timeout is None else time.monotonic() + timeout
        while (code := self.poll()) is None:
            if until is not None and time.monotonic() >= until:
                raise subprocess.TimeoutExpired(str(self.pid), timeout or 0.0)
            time.sleep(0.005)
        return code


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def _remove(folder: str) -> None:
    import shutil

    shutil.rmtree(folder, ignore_errors=True)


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
    libraries = info.get("libraries")
    return {"version": version, "name": name, "privileged": info.get("privileged") is True,
            "note": note if isinstance(note, str) else None,
            "trained_fidelities": tuple(fidelities) if fidelities is not None else None,
            "training_scenario_digests": tuple(training) if training is not None else None, **budgets,
            # a hint for the zygote only (it imports nothing but PRELOADABLE, from its own installation)
            "libraries": {name: origin for name, origin in libraries.items() if name in PRELOADABLE
                          and isinstance(origin, str)} if isinstance(libraries, dict) else {}}


if __name__ == "__main__":
    if sys.argv[1:2] == ["--zygote"]:
        zygote(int(sys.argv[2]))
    else:
        main(sys.argv)
