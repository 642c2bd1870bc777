"""Running an untrusted agent file in a sandbox, as an :class:`~midbench.agents.AgentSource`.

:class:`SandboxedAgentFile` starts the agent in its own process under bubblewrap (``bwrap``,
Debian's ``bubblewrap``): a read-only view of the system, the Python installation and MidBench's
own source (nothing else of the host: no data directory, no secret, no home), the agent's
directory read-only at ``/agent``, a private size-limited ``/tmp``, no network, its own PID, IPC
and user namespaces, and it dies with the process that started it. It holds as root too: every capability is
dropped (``--cap-drop ALL``: no remounting a read-only bind writable), bwrap itself runs with an
empty environment (it is pid 1 inside, and ``/proc/1/environ`` is readable), and what is mounted
is an explicit list, never the working directory or the rest of ``sys.path``; a reply is read
against its deadline byte by byte, so an agent writing into the reply pipe cannot hang the harness.
A seccomp filter (:func:`seccomp_program`, built with libseccomp through ``pyseccomp``; bwrap
installs it before the agent starts) refuses what escapes or spies (mount, namespaces, ptrace,
bpf, the kernel keyring, modules, ...) with EPERM; where no filter can be built the sandbox
refuses to start. The harness keeps the
environments and the feature bank on its side and talks to the agent only through the agent
protocol (:mod:`midbench.sandbox_host` answers inside): it sends observations and reads back
actions, as JSON, so nothing the agent writes is ever unpickled or executed by the harness.

Limits (:class:`Limits`): CPU seconds (``RLIMIT_CPU``), memory, processes and a CPU quota (a
cgroup of the ``memory``, ``pids`` and ``cpu`` controllers when ``/sys/fs/cgroup`` lets us make
one: the quota holds children that left the session too; else ``RLIMIT_AS``, and neither the
process limit nor the quota can hold for root), the size of files it writes
(``RLIMIT_FSIZE`` and the tmpfs size), what it prints (kept up to ``output_bytes``), and the wall
time of each call (the harness's step limit) and of the whole run (``wall_seconds``). Whatever
stops the agent, the evaluation ends with an :class:`~midbench.agents.AgentError` giving the reason.
"""

from __future__ import annotations

import contextlib
import functools
import importlib.util
import json
import os
import resource
import select
import shutil
import signal
import site
import struct
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .agents import AgentError

AGENT_MOUNT = "/agent"
CGROUP_ROOT = Path("/sys/fs/cgroup")
ARRAYS_KEY = "__arrays__"  # the header's list of the message's arrays
EPISODE_STARTS = "__episode_starts__"  # the array of act_batch's second argument
MAX_REPLY_BYTES = 1 << 20  # a reply is a few actions; anything larger is an agent misbehaving
SYSTEM_DIRECTORIES = ("/usr", "/lib", "/lib64", "/lib32", "/bin", "/sbin", "/etc/alternatives")
SYSTEM_FILES = ("/etc/ld.so.cache", "/etc/ld.so.conf", "/etc/localtime", "/etc/passwd", "/etc/group")
BWRAP_ENVIRONMENT = {"PATH": "/usr/bin:/bin"}  # bwrap's own (the agent's is set inside: --clearenv, --setenv)


@dataclass(frozen=True)
class Limits:
    cpu_seconds: int = 3600
    wall_seconds: float = 3 * 3600
    memory_bytes: int = 4 << 30
    processes: int = 64  # threads count too
    cpu_cores: float = 1.0  # the cgroup's CPU quota: its processes together get at most this many cores
    output_bytes: int = 1 << 20  # what the agent prints (kept; the rest is dropped)
    tmp_bytes: int = 256 << 20  # its /tmp, and the largest file it may write
    start_seconds: float = 120.0  # to import the agent file and answer


DEFAULT_LIMITS = Limits()


# --- the wire: a JSON header, then raw numeric arrays (no pickles) ----------------------------------
ARRAY_KINDS = "biuf"  # bool, integers, floats: what observations and actions are made of


def write_message(stream, header: dict, arrays: dict[str, np.ndarray] | None = None) -> None:
    """One message: 8-byte length + JSON header (with each array's name, dtype and shape), 8-byte
    length + the arrays' bytes, one after the other."""
    arrays = {k: np.ascontiguousarray(v) for k, v in (arrays or {}).items()}
    specs = [[k, a.dtype.str, list(a.shape)] for k, a in arrays.items()]
    encoded = json.dumps({**header, ARRAYS_KEY: specs}).encode()
    body = b"".join(a.tobytes() for a in arrays.values())
    stream.write(struct.pack("<Q", len(encoded)) + encoded + struct.pack("<Q", len(body)) + body)
    stream.flush()


def _read_exactly(stream, count: int) -> bytes:
    data = b""
    while len(data) < count:
        chunk = stream.read(count - len(data))
        if not chunk:
            raise EOFError("the other side closed the stream")
        data += chunk
    return data


class _ReaderBefore:
    """A pipe read (``read(n)``: at most n bytes) that raises TimeoutError once ``deadline``
    (``time.monotonic()``) passes: a sandboxed agent that writes part of a reply into the host's
    pipe must not leave the harness waiting for the rest for ever."""

    def __init__(self, fd: int, deadline: float):
        self.fd, self.deadline = fd, deadline

    def read(self, count: int) -> bytes:
        left = self.deadline - time.monotonic()
        if left <= 0 or not select.select([self.fd], [], [], left)[0]:
            raise TimeoutError
        return os.read(self.fd, count)


def read_message(stream, max_bytes: int | None = None) -> tuple[dict, dict[str, np.ndarray]]:
    """The header and arrays of one message; ValueError past ``max_bytes`` or on bad content."""
    parts = []
    for _ in range(2):
        (length,) = struct.unpack("<Q", _read_exactly(stream, 8))
        if max_bytes is not None and length > max_bytes:
            raise ValueError(f"a message of {length} bytes is over the limit of {max_bytes}")
        parts.append(_read_exactly(stream, length))
    header = json.loads(parts[0])
    if not isinstance(header, dict) or not isinstance(header.get(ARRAYS_KEY, []), list):
        raise ValueError("a message header is a JSON object with a list of arrays")
    arrays, offset = {}, 0
    for name, dtype, shape in header.pop(ARRAYS_KEY, []):
        dtype = np.dtype(dtype)
        if dtype.kind not in ARRAY_KINDS or not all(isinstance(n, int) and n >= 0 for n in shape):
            raise ValueError(f"array {name!r}: dtype {dtype} or shape {shape} is not allowed (numbers only)")
        size = dtype.itemsize * int(np.prod(shape, dtype=np.int64))
        if offset + size > len(parts[1]):
            raise ValueError(f"array {name!r} runs past the end of the message")
        arrays[name] = np.frombuffer(parts[1], dtype, int(np.prod(shape)), offset).reshape(shape).copy()
        offset += size
    return header, arrays


# --- the sandbox ------------------------------------------------------------------------------------
def bwrap_available() -> bool:
    if shutil.which("bwrap") is None:
        return False
    probe = subprocess.run(["bwrap", "--ro-bind", "/", "/", "--unshare-all", "true"], capture_output=True)
    return probe.returncode == 0


def _source_directories() -> list[Path]:
    """MidBench's source directories (the code the host and agent files import), mounted read-only;
    found without importing them."""
    packages = ("midbench", "midbench.envs", "midbench.baselines", "midbench.leaderboard")
    return sorted({Path(location).resolve() for name in packages
                   for location in importlib.util.find_spec(name).submodule_search_locations})


def _python_directories() -> list[Path]:
    """The interpreter's installation: its prefixes (the standard library), its site-packages and
    its executable's directory. Not the rest of ``sys.path``: that holds the working directory under
    ``python -m`` (a repository, ``.git`` and all) and whatever else the caller put there."""
    found = {Path(sys.base_prefix), Path(sys.prefix), Path(sys.executable).resolve().parent}
    found |= {Path(p) for p in site.getsitepackages() if Path(p).is_dir()}
    return sorted(p.resolve() for p in found)


def mounted_directories() -> list[Path]:
    """Every host directory the sandbox shows an agent (besides its own directory and the system's)."""
    return sorted({*_python_directories(), *_source_directories()})


def check_hidden(hidden, mounts) -> None:
    """ValueError if a path that must stay hidden from agents (a challenge split, its secret, the
    store) is one of the ``mounts`` or lies inside one."""
    for path in (Path(p).resolve() for p in hidden):
        for mounted in mounts:
            if path == mounted or mounted in path.parents:
                raise ValueError(f"{path} is inside {mounted}, which the sandbox mounts for every agent: keep it "
                                 "outside the Python installation, MidBench's source and the agent's directory")


# What a sandboxed agent may not do (EPERM): mount or change its namespaces (a way out of the
# sandbox), trace or read other processes, load BPF or kernel modules, use the kernel keyring, reboot,
# set the clock, and the other syscalls container runtimes refuse by default.
REFUSED_SYSCALLS = (
    "mount", "umount2", "pivot_root", "chroot", "mount_setattr", "move_mount", "open_tree", "fsopen", "fsconfig",
    "fsmount", "fspick", "unshare", "setns", "ptrace", "process_vm_readv", "process_vm_writev", "kcmp", "bpf",
    "perf_event_open", "userfaultfd", "keyctl", "add_key", "request_key", "init_module", "finit_module",
    "delete_module", "kexec_load", "kexec_file_load", "reboot", "swapon", "swapoff", "open_by_handle_at",
    "name_to_handle_at", "quotactl", "acct", "syslog", "settimeofday", "clock_settime", "clock_adjtime", "adjtimex",
    "iopl", "ioperm", "vhangup", "lookup_dcookie", "personality")
# clone's flags that make namespaces (CLONE_NEWNS, NEWCGROUP, NEWUTS, NEWIPC, NEWUSER, NEWPID, NEWNET)
NAMESPACE_FLAGS = (0x00020000, 0x02000000, 0x04000000, 0x08000000, 0x10000000, 0x20000000, 0x40000000)


@functools.lru_cache(maxsize=1)
def seccomp_program() -> bytes:
    """The compiled BPF filter bwrap installs in the sandbox (``--seccomp``): everything allowed but
    :data:`REFUSED_SYSCALLS` and a clone into new namespaces (EPERM), and clone3 (ENOSYS, whose flags
    a filter cannot read: the C library then falls back to clone). Other architectures' syscalls
    kill the process (libseccomp's default). Raises :class:`AgentError` where it cannot be built."""
    import errno
    import tempfile

    try:
        import pyseccomp as seccomp
    except (ImportError, OSError) as error:  # OSError: pyseccomp found no libseccomp.so.2
        raise AgentError(f"the sandbox needs a seccomp filter and cannot build one here ({error}); install "
                         "libseccomp2 (Debian) and pyseccomp (pip), as the README's set-up does") from None
    syscall_filter = seccomp.SyscallFilter(seccomp.ALLOW)
    for name in REFUSED_SYSCALLS:
        syscall_filter.add_rule(seccomp.ERRNO(errno.EPERM), name)
    for flag in NAMESPACE_FLAGS:
        syscall_filter.add_rule(seccomp.ERRNO(errno.EPERM), "clone", seccomp.Arg(0, seccomp.MASKED_EQ, flag, flag))
    syscall_filter.add_rule(seccomp.ERRNO(errno.ENOSYS), "clone3")
    with tempfile.TemporaryFile() as program:
        syscall_filter.export_bpf(program)
        program.seek(0)
        return program.read()


def bwrap_command(agent_dir: Path, limits: Limits, seccomp_fd: int, python: str = sys.executable) -> list[str]:
    """The bubblewrap command line that runs the sandbox host on ``agent_dir``'s agent, with the
    seccomp program readable at ``seccomp_fd`` (an fd the child inherits)."""
    command = ["bwrap", "--unshare-all", "--die-with-parent", "--new-session", "--clearenv", "--cap-drop", "ALL",
               "--seccomp", str(seccomp_fd), "--proc", "/proc", "--dev", "/dev", "--size", str(limits.tmp_bytes),
               "--tmpfs", "/tmp"]
    for directory in SYSTEM_DIRECTORIES:
        command += ["--ro-bind-try", directory, directory]
    for file in SYSTEM_FILES:
        command += ["--ro-bind-try", file, file]
    for directory in mounted_directories():
        command += ["--ro-bind", str(directory), str(directory)]
    command += ["--ro-bind", str(agent_dir), AGENT_MOUNT, "--remount-ro", "/", "--chdir", "/tmp"]
    environment = {"HOME": "/tmp", "PATH": "/usr/bin:/bin", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                   "PYTHONDONTWRITEBYTECODE": "1", "NUMBA_CACHE_DIR": "/tmp/numba", "MPLCONFIGDIR": "/tmp/mpl"}
    for key, value in environment.items():
        command += ["--setenv", key, value]
    return command + ["--", python, "-m", "midbench.sandbox_host"]


CGROUP_PREFIX = "midbench-sandbox-"  # + the process that made it + an id


def _left_behind(name: str) -> bool:
    """Whether a sandbox cgroup's maker (the pid in its name) is gone."""
    maker = name[len(CGROUP_PREFIX):].split("-")[0]
    if not maker.isdigit():
        return False
    try:
        os.kill(int(maker), 0)  # PermissionError: alive, another user's
    except ProcessLookupError:
        return True
    except PermissionError:
        pass
    return False


class _Cgroups:
    """A memory and a pids cgroup (v1 or v2) for one sandbox, where the host lets us make them, and
    a CPU quota where the ``cpu`` controller is ours too (``cpu_quota``); making them first removes
    those a killed process left behind."""

    def __init__(self, name: str, limits: Limits):
        self.name = name
        self.paths = [p for root in (CGROUP_ROOT / "memory", CGROUP_ROOT / "pids", CGROUP_ROOT / "cpu", CGROUP_ROOT)
                      for p in root.glob(CGROUP_PREFIX + "*") if _left_behind(p.name)]
        self.remove()
        period = 100_000  # microseconds
        quota = max(1000, round(limits.cpu_cores * period))
        v1 = ([(CGROUP_ROOT / "memory", "memory.limit_in_bytes", limits.memory_bytes),
               (CGROUP_ROOT / "pids", "pids.max", limits.processes)],
              [(CGROUP_ROOT / "cpu", "cpu.cfs_period_us", period), (CGROUP_ROOT / "cpu", "cpu.cfs_quota_us", quota)])
        v2 = ([(CGROUP_ROOT, "memory.max", limits.memory_bytes), (CGROUP_ROOT, "pids.max", limits.processes)],
              [(CGROUP_ROOT, "cpu.max", f"{quota} {period}")])
        self.available = self.cpu_quota = False
        for required, cpu in (v1, v2):
            try:
                self._write(required)
            except OSError:
                self.remove()
                continue
            self.available = True
            try:
                self._write(cpu)
                self.cpu_quota = True
            except OSError:
                pass  # a cgroup left without its quota is joined all the same and removed with the others
            return

    def _write(self, knobs) -> None:
        for root, knob, value in knobs:
            path = root / self.name
            if path not in self.paths:
                path.mkdir()
                self.paths.append(path)
            (path / knob).write_text(str(value))

    def join(self, pid: int) -> None:
        for path in self.paths:
            (path / "cgroup.procs").write_text(str(pid))

    def out_of_memory(self) -> bool:
        """Whether the kernel killed a process of the cgroup for memory (``oom_kill`` in v1's
        ``memory.oom_control`` or v2's ``memory.events``)."""
        for path in self.paths:
            for knob in ("memory.oom_control", "memory.events"):
                if (path / knob).is_file():
                    counts = dict(line.split() for line in (path / knob).read_text().splitlines() if line.strip())
                    if int(counts.get("oom_kill", 0)) > 0:
                        return True
        return False

    def remove(self) -> None:
        """Kill whatever is left in the cgroups (an agent's children in a session of their own), then
        remove them."""
        for path in reversed(self.paths):
            for _ in range(250):
                try:
                    for pid in (path / "cgroup.procs").read_text().split():
                        with contextlib.suppress(ProcessLookupError):
                            os.kill(int(pid), signal.SIGKILL)
                    path.rmdir()
                    break
                except OSError:
                    time.sleep(0.02)
        self.paths = []


class SandboxedAgentFile:
    """An agent file run in a sandbox, as the harness's AgentSource. Use as a context manager (or
    call :meth:`close`): the sandbox is killed on close, and after any call that fails."""

    def __init__(self, agent_file: str | Path, limits: Limits = DEFAULT_LIMITS, hidden=()):
        """``hidden``: paths no mount may contain (checked here, in the process that builds the
        sandbox, whichever backend it runs in: ValueError)."""
        self.path = Path(agent_file).resolve()
        if not self.path.is_file() or self.path.suffix != ".py":
            raise AgentError(f"agent file {self.path} does not exist or is not a Python file (.py)")
        check_hidden(hidden, [*mounted_directories(), self.path.parent])
        program = seccomp_program()  # before the cgroups: a machine without one leaves nothing behind
        self.limits = limits
        self._cgroups = _Cgroups(f"{CGROUP_PREFIX}{os.getpid()}-{id(self)}", limits)
        self._stderr = bytearray()
        self._what: str | None = None  # the call in progress, as the harness names it
        self._started = time.monotonic()
        read_end, write_end = os.pipe()
        os.write(write_end, program)  # a few hundred bytes: well within the pipe's buffer
        os.close(write_end)
        try:
            # bwrap itself is pid 1 inside, and /proc/1/environ shows its environment: give it nothing to leak
            self._process = subprocess.Popen(bwrap_command(self.path.parent, limits, read_end),
                                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                             env=BWRAP_ENVIRONMENT, preexec_fn=self._limit_child,
                                             start_new_session=True, pass_fds=(read_end,))
        finally:
            os.close(read_end)
        self._drain = threading.Thread(target=self._keep_output, daemon=True)
        self._drain.start()
        hello = self._request({"op": "load", "file": f"{AGENT_MOUNT}/{self.path.name}"}, limits.start_seconds)
        self.name, self.seeds, self.features = hello["name"], hello["seeds"], hello["features"]
        self.resolution = hello["resolution"]

    @property
    def sandboxed_limits(self) -> str:
        """How memory and processes are held here: a cgroup, or only rlimits."""
        return "cgroup" if self._cgroups.available else "rlimit"

    def _limit_child(self) -> None:  # runs in the child between fork and exec (inherited by bwrap's child)
        resource.setrlimit(resource.RLIMIT_CPU, (self.limits.cpu_seconds, self.limits.cpu_seconds + 5))
        resource.setrlimit(resource.RLIMIT_FSIZE, (self.limits.tmp_bytes, self.limits.tmp_bytes))
        resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
        if self._cgroups.available:
            self._cgroups.join(os.getpid())
        else:
            resource.setrlimit(resource.RLIMIT_AS, (self.limits.memory_bytes, self.limits.memory_bytes))
            resource.setrlimit(resource.RLIMIT_NPROC, (self.limits.processes, self.limits.processes))

    def _keep_output(self) -> None:
        for chunk in iter(lambda: self._process.stderr.read(4096), b""):
            room = self.limits.output_bytes - len(self._stderr)
            if room > 0:
                self._stderr += chunk[:room]

    def output(self) -> str:
        """What the agent printed (stdout and stderr), up to the limit."""
        return self._stderr.decode(errors="replace")

    # --- the protocol ---------------------------------------------------------------------------------
    def _request(self, header: dict, seconds: float, arrays: dict | None = None) -> dict:
        """Send a request and wait at most ``seconds`` (and the run's wall limit) for its reply."""
        header = {**header, "what": self._what}
        if self._process.poll() is not None:
            reason = self._death()
            self.close()
            raise AgentError(f"{self.path}: the sandboxed agent is not running ({reason})")
        try:
            write_message(self._process.stdin, header, arrays)
            deadline = min(time.monotonic() + seconds, self._started + self.limits.wall_seconds)
            reply, _ = read_message(_ReaderBefore(self._process.stdout.fileno(), deadline), MAX_REPLY_BYTES)
        except TimeoutError:
            over = time.monotonic() >= self._started + self.limits.wall_seconds
            self.close()
            limit = (f"the run passed its wall-time limit of {self.limits.wall_seconds:g} s" if over
                     else f"no (complete) answer to {header['op']} within {seconds:g} s")
            raise AgentError(f"{self.path}: {limit}") from None
        except (EOFError, BrokenPipeError, ValueError) as error:
            reason = self._death(error)  # before close, which removes the cgroups it reads
            self.close()
            raise AgentError(f"{self.path}: the sandboxed agent stopped ({reason})") from None
        if not reply.get("ok"):
            self.close()
            raise AgentError(str(reply.get("error", "the sandboxed agent failed")))
        return reply

    def _death(self, error: BaseException | None = None) -> str:
        """Why the sandboxed process ended, as far as can be told."""
        try:
            code = self._process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            return f"it broke the protocol: {error}"
        if self._cgroups.out_of_memory():
            return f"killed at its memory limit of {self.limits.memory_bytes / 2**20:g} MiB"
        killed_by = -code if code < 0 else code - 128 if code > 128 else None  # bwrap reports 128 + signal
        if killed_by == signal.SIGXCPU:
            return f"killed at its CPU-time limit of {self.limits.cpu_seconds} s"
        if killed_by is not None:
            return f"killed by signal {signal.Signals(killed_by).name}"
        tail = self.output().strip().splitlines()[-3:]
        return f"exit status {code}" + (f"; it printed: {' | '.join(tail)}" if tail else "")

    def make(self, seed: int):
        if seed not in self.seeds:
            raise AgentError(f"{self.path}: seed {seed} is not one of the file's SEEDS {self.seeds}")
        reply = self._request({"op": "make", "seed": seed}, self.limits.start_seconds)
        return _RemoteBatchAgent(self, seed) if reply["batched"] else _RemoteAgent(self, seed)

    def call(self, function, what: str):
        """``function()``: a call into the remote agent, whose errors come back from the host as
        AgentErrors naming the agent's line and ``what`` (the call and its episode)."""
        self._what = what
        try:
            return function()
        finally:
            self._what = None

    def close(self) -> None:
        if self._process.poll() is None:
            os.killpg(self._process.pid, signal.SIGKILL)
        self._process.wait()
        for stream in (self._process.stdin, self._process.stdout):
            try:
                stream.close()
            except OSError:
                pass
        self._drain.join(timeout=5)
        self._cgroups.remove()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class _RemoteAgent:
    """An agent with ``act`` inside the sandbox (``reset`` does nothing where the agent has none)."""

    def __init__(self, source: SandboxedAgentFile, seed: int):
        self.source, self.seed = source, seed

    def reset(self) -> None:
        self.source._request({"op": "reset", "seed": self.seed}, self.source.limits.wall_seconds)

    def act(self, observation: dict):
        reply = self.source._request({"op": "act", "seed": self.seed}, self.source.limits.wall_seconds,
                                     {k: np.asarray(v) for k, v in observation.items()})
        return reply["actions"][0]


class _RemoteBatchAgent:
    """An agent with ``act_batch`` inside the sandbox."""

    def __init__(self, source: SandboxedAgentFile, seed: int):
        self.source, self.seed = source, seed

    def act_batch(self, observations: dict, episode_starts):
        arrays = {**{k: np.asarray(v) for k, v in observations.items()},
                  EPISODE_STARTS: np.asarray(episode_starts, bool)}
        return self.source._request({"op": "act_batch", "seed": self.seed}, self.source.limits.wall_seconds,
                                    arrays)["actions"]
