"""The sandbox that runs untrusted agents (issue 17, midbench/sandbox.py), with real bubblewrap:
a sandboxed agent plays exactly as it does in process, and an agent that opens the network, reads
a secret, writes outside /tmp, forks without end, allocates past its memory, spins forever or
floods its output is stopped with a reason, leaving nothing behind."""

import socket
import threading
import time
from pathlib import Path

import pytest

from midbench.agents import AgentError, load_agent_file
from midbench.evaluate import ChunkRunner, plan_chunks
from midbench.sandbox import Limits, SandboxedAgentFile, bwrap_available

pytestmark = pytest.mark.skipif(not bwrap_available(), reason="bubblewrap (bwrap) is not installed or cannot run")

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SMALL = Limits(cpu_seconds=60, wall_seconds=120, memory_bytes=1 << 30, processes=32, output_bytes=4096,
               tmp_bytes=8 << 20, start_seconds=60)


def _records(source, task="MidNav", episodes=2, step_limit=5.0):
    chunk = plan_chunks(task, "val", [source.seeds[0]], buildings=None, episodes_per_building=episodes)[0]
    runner = ChunkRunner(source, task, "val", 8, step_limit)
    try:
        return runner.run(chunk)
    finally:
        runner.close()


def _agent(tmp_path: Path, body: str, act: str = "return 0") -> Path:
    """An agent file whose act() runs ``act`` (indented by the caller's lines) after ``body``."""
    path = tmp_path / "agent" / "evil_agent.py"
    path.parent.mkdir(exist_ok=True)
    path.write_text(f"{body}\n\nclass Agent:\n    def act(self, observation):\n"
                    + "".join(f"        {line}\n" for line in act.splitlines()) + "\n\nagent = Agent()\n")
    return path


@pytest.mark.parametrize("example", ["random_agent.py", "scripted_agent.py"])  # act_batch and act
def test_a_sandboxed_agent_plays_exactly_as_in_process(example):
    in_process = _records(load_agent_file(EXAMPLES / example))
    with SandboxedAgentFile(EXAMPLES / example, SMALL) as source:
        assert source.name == load_agent_file(EXAMPLES / example).name
        assert _records(source) == in_process


def test_the_agent_cannot_reach_the_network(tmp_path):
    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]
    accepted = []
    threading.Thread(target=lambda: accepted.append(server.accept()), daemon=True).start()
    path = _agent(tmp_path, "import socket", f"socket.create_connection(('127.0.0.1', {port}), timeout=2)\nreturn 0")
    refused = r"evil_agent.py:\d+.*(Refused|unreachable)"
    with SandboxedAgentFile(path, SMALL) as source, pytest.raises(AgentError, match=refused):
        _records(source)
    time.sleep(0.2)
    assert not accepted
    server.close()


def test_the_agent_cannot_read_what_is_outside_its_mounts(tmp_path):
    secret = tmp_path / "challenge-secret.txt"
    secret.write_text("the seed of the challenge buildings")
    path = _agent(tmp_path, "", f"print(open({str(secret)!r}).read())\nreturn 0")
    with SandboxedAgentFile(path, SMALL) as source, pytest.raises(AgentError, match="FileNotFoundError"):
        _records(source)
    assert "the seed" not in source.output()


def test_the_agent_cannot_write_outside_its_private_tmp(tmp_path):
    leak = tmp_path / "leak.txt"
    path = _agent(tmp_path, "", f"open('/tmp/scratch.txt', 'w').write('fine')\nopen({str(leak)!r}, 'w').write('x')\n"
                                "return 0")
    with SandboxedAgentFile(path, SMALL) as source, pytest.raises(AgentError, match="FileNotFoundError"):
        _records(source)
    assert not leak.exists()
    for target in ("/agent/overwrite.py", "/usr/lib/escape"):  # its own files and the system: read-only
        path = _agent(tmp_path, "", f"open({target!r}, 'w')\nreturn 0")
        with SandboxedAgentFile(path, SMALL) as source, pytest.raises(AgentError, match="Read-only file system"):
            _records(source)


def test_a_fork_bomb_is_stopped_and_leaves_no_process(tmp_path):
    path = _agent(tmp_path, "import os, time", "for _ in range(10_000):\n    if os.fork() == 0:\n"
                                               "        time.sleep(600)\n        os._exit(0)\nreturn 0")
    with SandboxedAgentFile(path, SMALL) as source:
        assert source.sandboxed_limits == "cgroup", "this machine cannot hold a fork bomb (no writable pids cgroup)"
        cgroups = list(source._cgroups.paths)
        with pytest.raises(AgentError, match="BlockingIOError|Resource temporarily unavailable"):
            _records(source)
    assert cgroups and not any(p.exists() for p in cgroups)  # killed, and its cgroups removed


def test_memory_past_the_limit_kills_the_agent_with_a_reason(tmp_path):
    path = _agent(tmp_path, "", "hog = bytearray(3 << 30)\nreturn 0")
    with SandboxedAgentFile(path, SMALL) as source, pytest.raises(AgentError, match="memory limit of 1024 MiB"):
        _records(source, step_limit=60.0)  # on a busy machine touching 1 GiB can take longer than the default 5 s


def test_an_agent_that_spins_forever_hits_the_step_limit(tmp_path):
    path = _agent(tmp_path, "", "while True:\n    pass")
    started = time.monotonic()
    with SandboxedAgentFile(path, SMALL) as source, pytest.raises(AgentError, match="longer than the limit of 1 s"):
        _records(source, step_limit=1.0)
    assert time.monotonic() - started < 30


def test_cpu_time_past_the_limit_kills_the_agent(tmp_path):
    path = tmp_path / "agent" / "spin_on_import.py"
    path.parent.mkdir()
    path.write_text("while True:\n    pass\n")
    limits = Limits(cpu_seconds=2, wall_seconds=60, memory_bytes=1 << 30, processes=32, start_seconds=30)
    with pytest.raises(AgentError, match="CPU-time limit of 2 s"):
        SandboxedAgentFile(path, limits)


def test_prints_are_kept_up_to_the_limit_and_do_not_break_the_protocol(tmp_path):
    path = _agent(tmp_path, "", "print('x' * 100_000)\nreturn 0")
    with SandboxedAgentFile(path, SMALL) as source:
        records = _records(source, episodes=1)
        assert len(records) == 1 and records[0]["length"] > 0
        assert 0 < len(source.output()) <= SMALL.output_bytes


def test_an_agent_error_names_the_agent_file_and_line(tmp_path):
    path = _agent(tmp_path, "", "raise ValueError('no policy here')")
    named = r"/agent/evil_agent.py:\d+: act\(observation\) in episode .* raised ValueError: no policy"
    with SandboxedAgentFile(path, SMALL) as source, pytest.raises(AgentError, match=named):
        _records(source)


def test_the_sandbox_benchmark_times_both_ways():
    from midbench.bench import sandbox_overhead

    row = sandbox_overhead(EXAMPLES / "random_agent.py", "MidNav", episodes=1, repeats=1)
    assert row["in_process_ms"] > 0 and row["sandboxed_ms"] > 0
    assert row["ratio"] == pytest.approx(row["sandboxed_ms"] / row["in_process_ms"])


def test_the_agent_has_no_capabilities_and_cannot_remount_a_read_only_mount(tmp_path):
    """As root (as CI runs) bwrap used to keep root's capabilities inside: ten lines of ctypes
    remounted a read-only bind writable (issue 38). The agent tries it on its own directory."""
    escaped = tmp_path / "agent" / "escaped.txt"
    body = ("import ctypes, os\n"
            "capabilities = [l for l in open('/proc/self/status') if l.startswith('CapEff')][0].split()[1]\n"
            "libc = ctypes.CDLL(None, use_errno=True)\n"
            "MS_REMOUNT, MS_BIND = 32, 4096\n"
            "remounted = libc.mount(None, b'/agent', None, MS_REMOUNT | MS_BIND, None)\n"
            "try:\n    open('/agent/escaped.txt', 'w').write('x')\nexcept OSError:\n    pass\n"
            "print('capabilities', capabilities, 'remount', remounted, flush=True)")
    with SandboxedAgentFile(_agent(tmp_path, body), SMALL) as source:
        _records(source, episodes=1)
    assert "capabilities 0000000000000000 remount -1" in source.output()  # read once closed: all of it
    assert not escaped.exists()


def test_the_sandbox_shows_no_secret_of_the_worker_s_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("MIDBENCH_TEST_CANARY", "canary-token-do-not-leak")
    body = ("import glob\nfound = []\n"
            "for path in glob.glob('/proc/*/environ'):\n"
            "    try:\n        found.append(open(path, 'rb').read())\n    except OSError:\n        pass\n"
            "print('environments', len(found), b'canary-token' in b''.join(found), flush=True)")
    with SandboxedAgentFile(_agent(tmp_path, body), SMALL) as source:
        _records(source, episodes=1)
    seen = source.output().split("environments ")[1].split()
    assert int(seen[0]) >= 2 and seen[1] == "False"  # pid 1 (bwrap) and the agent's own: no canary


def test_the_working_directory_and_the_rest_of_sys_path_are_not_mounted(tmp_path, monkeypatch):
    """Under ``python -m`` (and with Ray) the caller's working directory is on sys.path; the sandbox
    used to mount every entry of it: an operator's folder, its store and tokens with it."""
    operator = tmp_path / "operator"
    operator.mkdir()
    (operator / "tokens.txt").write_text("alice: secret-token")
    monkeypatch.chdir(operator)
    monkeypatch.syspath_prepend(str(operator))
    path = _agent(tmp_path, "", f"print(open({str(operator / 'tokens.txt')!r}).read())\nreturn 0")
    with SandboxedAgentFile(path, SMALL) as source, pytest.raises(AgentError, match="FileNotFoundError"):
        _records(source)
    assert "secret-token" not in source.output()


@pytest.mark.slow
def test_half_a_reply_written_into_the_reply_pipe_fails_the_agent_within_its_start_limit(tmp_path):
    """An agent that finds the host's reply pipe (fstat on its descriptors) and writes a length it
    never fills used to leave the harness reading for ever."""
    body = ("import os, stat, struct\n"
            "for fd in range(3, 20):\n"
            "    try:\n"
            "        if stat.S_ISFIFO(os.fstat(fd).st_mode):\n"
            "            os.write(fd, struct.pack('<Q', 1000))\n"
            "    except OSError:\n        pass\n")
    started = time.monotonic()
    with pytest.raises(AgentError, match="no \\(complete\\) answer to load within 5 s"):
        SandboxedAgentFile(_agent(tmp_path, body), Limits(**{**SMALL.__dict__, "start_seconds": 5}))
    assert time.monotonic() - started < 30


def test_the_seccomp_filter_refuses_namespaces_tracing_and_the_keyring_but_not_threads_or_children(tmp_path):
    """Without capabilities, an unprivileged user namespace would give them back (unshare), and
    ptrace, bpf and the keyring reach past the sandbox's own processes: each is refused with EPERM
    (issue 38), while threads and child processes, which agents use, still work."""
    body = ("import ctypes, os, subprocess, threading\n"
            "libc = ctypes.CDLL(None, use_errno=True)\n"
            "def errno_of(result):\n    return os.strerror(ctypes.get_errno()) if result == -1 else 'allowed'\n"
            "CLONE_NEWUSER, PTRACE_ATTACH, KEYCTL_JOIN = 0x10000000, 16, 1  # keyctl 250, bpf 321: x86_64's numbers\n"
            "results = {'unshare': errno_of(libc.unshare(CLONE_NEWUSER)),\n"
            "           'mount': errno_of(libc.mount(b'none', b'/tmp', b'tmpfs', 0, None)),\n"
            "           'ptrace': errno_of(libc.ptrace(PTRACE_ATTACH, 1, None, None)),\n"
            "           'keyctl': errno_of(libc.syscall(250, KEYCTL_JOIN, None)),\n"
            "           'bpf': errno_of(libc.syscall(321, 0, None, 0))}\n"
            "thread = threading.Thread(target=lambda: results.update(thread='ran'))\n"
            "thread.start()\nthread.join()\n"
            "results['child'] = subprocess.run(['/bin/echo', 'ran'], capture_output=True, text=True).stdout.strip()\n"
            "print(sorted(results.items()), flush=True)")
    with SandboxedAgentFile(_agent(tmp_path, body), SMALL) as source:
        _records(source, episodes=1)
    refused = "Operation not permitted"
    assert (f"[('bpf', '{refused}'), ('child', 'ran'), ('keyctl', '{refused}'), ('mount', '{refused}'), "
            f"('ptrace', '{refused}'), ('thread', 'ran'), ('unshare', '{refused}')]") in source.output()


def test_the_cpu_quota_throttles_an_agent_that_spins_on_every_core(tmp_path):
    """A job's processes together get at most ``cpu_cores`` (the cgroup's quota; rlimits alone let
    an agent's detached children take every core for the whole job)."""
    body = ("import threading, time\n"
            "def spin():\n    end = time.monotonic() + 1.5\n    while time.monotonic() < end:\n        pass\n"
            "threads = [threading.Thread(target=spin) for _ in range(2)]\n"
            "[t.start() for t in threads]\n[t.join() for t in threads]")
    limits = Limits(cpu_seconds=60, wall_seconds=120, memory_bytes=1 << 30, processes=32, cpu_cores=0.2,
                    start_seconds=60)
    with SandboxedAgentFile(_agent(tmp_path, body), limits) as source:
        assert source._cgroups.cpu_quota, "this machine gives no cpu cgroup controller to hold a CPU quota"
        (cpu,) = [p for p in source._cgroups.paths if (p / "cpu.stat").is_file()]
        stat = dict(line.split() for line in (cpu / "cpu.stat").read_text().splitlines())
    throttled = int(stat.get("nr_throttled", 0))
    assert throttled > 0, stat


def test_files_in_dev_shm_count_against_the_memory_limit_and_the_root_is_read_only(tmp_path):
    """Every tmpfs inside the sandbox is memory: /dev/shm's files are charged to the job's memory
    cgroup (each file is also held to ``tmp_bytes``), and the root is read-only."""
    body = "try:\n    open('/escape.txt', 'w')\nexcept OSError as error:\n    print('root', error.strerror, flush=True)"
    with SandboxedAgentFile(_agent(tmp_path, body), SMALL) as source:
        _records(source, episodes=1)
    assert "root Read-only file system" in source.output()
    flood = ("block = b'x' * (8 << 20)\n"
             "for i in range(256):  # 2 GiB in files of 8 MiB, the most a file may hold here\n"
             "    with open(f'/dev/shm/{i}', 'wb') as f:\n        f.write(block)")
    with pytest.raises(AgentError, match="memory limit of 1024 MiB"):
        SandboxedAgentFile(_agent(tmp_path, flood), SMALL)


def test_a_sandbox_refuses_to_start_where_a_mount_would_show_a_hidden_path(tmp_path):
    """The worker's hidden paths (the challenge split) are checked where each sandbox is built, so
    a Ray node or any other backend refuses too; the agent's own directory counts as a mount."""
    import midbench

    path = _agent(tmp_path, "")
    secret = path.parent / "challenge" / "secret.txt"
    for hidden in (secret, Path(midbench.__file__).parent):
        with pytest.raises(ValueError, match="which the sandbox mounts for every agent"):
            SandboxedAgentFile(path, SMALL, hidden=[hidden])
    with SandboxedAgentFile(path, SMALL, hidden=[tmp_path / "elsewhere"]) as source:
        assert source.name
