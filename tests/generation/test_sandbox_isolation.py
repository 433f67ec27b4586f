"""The sandbox's OS layer: what a program with full Python inside the child still cannot do.

The "unguarded" entry runs arbitrary Python in the isolated child with every Python-level
guard off (no static check, the real builtins and imports), so each refusal here comes from
the kernel: seccomp, the unprivileged uid, the namespaces, the empty root.
"""

from __future__ import annotations

import errno
import os
import struct
import time

import numpy as np
import pytest

from reference_gen.sandbox import Sandbox, SandboxLimits, isolation

PHASES = np.linspace(0.0, 1.0, 150)
STAND = """\
import numpy as np
DURATION = 2.0
CYCLIC = True
AERIAL = False
def base_position(phi):
    return (0.0, 0.0, 0.3)
def base_orientation(phi):
    return np.zeros(3)
def foot_positions(phi):
    return np.array([[0.19, 0.142, -0.28], [0.19, -0.142, -0.28], [-0.19, 0.142, -0.28],
                     [-0.19, -0.142, -0.28]])
"""

pytestmark = pytest.mark.skipif(
    isolation.machine() is None, reason="seccomp filters exist only for Linux x86_64 / aarch64"
)


@pytest.fixture(scope="module")
def box():
    with Sandbox(_allow_unguarded=True) as sb:
        info = sb.isolation()
        if not info["seccomp"]:
            pytest.skip(f"seccomp unavailable here: {info['problems']}")
        yield sb


def attempt(body: str) -> str:
    """A program that records how each attempt failed (``errno`` name) or ``"ALLOWED"``."""
    lines = ["import errno, os", "R = {}", "def t(name, f):", "    try:", "        f()"]
    lines += ["        R[name] = 'ALLOWED'", "    except OSError as e:"]
    lines += ["        R[name] = errno.errorcode.get(e.errno, str(e.errno))"]
    return "\n".join(lines) + "\n" + body + "\nRESULT = R\n"


def run_attempts(box: Sandbox, body: str) -> dict[str, str]:
    result = box._run_unguarded(attempt(body))
    assert result.ok, result.error
    return result.value


def test_layers_are_reported(box):
    info = box.isolation()
    layers = " ".join(info["layers"])
    assert "seccomp" in layers and "no_new_privs" in layers and "process group" in layers
    if os.getuid() == 0:
        assert f"uid/gid {isolation.SANDBOX_UID}" in layers
        assert "network namespace" in layers and "empty read-only root" in layers
    assert info["unsafe"] is False


def test_os_layer_refuses_files(box):
    caller, worker = os.getpid(), box._worker.proc.pid
    got = run_attempts(
        box,
        f"""
t("hostname", lambda: open("/etc/hostname").read())
t("caller_environ", lambda: open("/proc/{caller}/environ", "rb").read())
t("worker_environ", lambda: open("/proc/{worker}/environ", "rb").read())
t("worker_mem", lambda: open("/proc/{worker}/mem", "r+b").write(b"x"))
t("own_mem", lambda: open("/proc/self/mem", "r+b").write(b"x"))
t("mkdir", lambda: os.mkdir("/tmp/sandbox-escape-dir"))
t("symlink", lambda: os.symlink("/etc/passwd", "/tmp/sandbox-escape-link"))
t("unlink", lambda: os.unlink("/tmp/sandbox-escape-file"))
t("rename", lambda: os.rename("/tmp/a", "/tmp/b"))
t("chmod", lambda: os.chmod("/tmp", 0o777))
t("listdir", lambda: os.listdir("/"))
""",
    )
    assert got == dict.fromkeys(got, "EPERM"), got
    assert len(got) == 11
    for path in ("/tmp/sandbox-escape-dir", "/tmp/sandbox-escape-link"):
        assert not os.path.lexists(path)


def test_os_layer_refuses_network_processes_and_signals(box):
    caller, worker = os.getpid(), box._worker.proc.pid
    got = run_attempts(
        box,
        f"""
import signal, socket, ctypes
def connect():
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.connect(("127.0.0.1", 22))
def exec_mapping():
    libc = ctypes.CDLL(None, use_errno=True)
    libc.mmap.restype = ctypes.c_void_p
    addr = libc.mmap(None, 4096, 7, 0x22, -1, 0)  # RWX, MAP_PRIVATE | MAP_ANONYMOUS
    if addr in (None, ctypes.c_void_p(-1).value):
        raise OSError(ctypes.get_errno(), "mmap")
t("socket_connect", connect)
t("fork", os.fork)
t("exec", lambda: os.execv("/bin/sh", ["sh", "-c", "true"]))
t("kill_caller", lambda: os.kill({caller}, signal.SIGSTOP))
t("kill_worker", lambda: os.kill({worker}, signal.SIGKILL))
t("kill_group", lambda: os.kill(0, signal.SIGKILL))
t("ptrace_raw", lambda: (_ for _ in ()).throw(OSError(ctypes.get_errno(), "ptrace"))
  if ctypes.CDLL(None, use_errno=True).ptrace(16, {worker}, 0, 0) != 0 else None)
t("exec_mapping", exec_mapping)
""",
    )
    assert got == dict.fromkeys(got, "EPERM"), got
    assert len(got) == 8
    assert box.run(STAND, PHASES).ok  # the caller and the worker are unaffected


def test_child_runs_as_another_user(box):
    result = box._run_unguarded("import os\nRESULT = [os.getuid(), os.geteuid(), os.getgid()]")
    assert result.ok, result.error
    if os.getuid() == 0:
        assert result.value == [isolation.SANDBOX_UID] * 3
    else:
        assert result.value[0] == os.getuid()
    # numpy still computes under the filter
    result = box._run_unguarded(
        "import numpy as np\nRESULT = float(np.linalg.norm(np.ones((64, 64)) @ np.ones(64)))"
    )
    assert result.ok and result.value == pytest.approx(512.0)


def test_reply_over_the_cap_is_refused_before_reading(box):
    # the child declares an 8 EiB reply and sends nothing else
    src = "import os, struct\nos.write(3, struct.pack('>Q', 1 << 63))\nos.write(3, b'x' * 10)\n"
    result = box._run_unguarded(src)
    assert not result.ok and "unexpectedly large" in result.error.message
    assert box.run(STAND, PHASES).ok


def test_caller_caps_the_workers_declared_length():
    from reference_gen.sandbox.transport import _MAX_REPLY, _Worker, _WorkerDied

    r, w = os.pipe()
    try:
        fake = _Worker.__new__(_Worker)
        fake.rfd, fake._buf = r, bytearray()
        os.write(w, struct.pack(">Q", _MAX_REPLY + 1))
        with pytest.raises(_WorkerDied, match="declared a reply"):
            fake.recv(time.monotonic() + 5)
    finally:
        os.close(r)
        os.close(w)


def _processes_of(uid: int) -> list[int]:
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/status") as f:
                    status = f.read()
            except OSError:
                continue
            fields = dict(ln.split(":", 1) for ln in status.splitlines() if ":" in ln)
            if fields.get("Uid", "").split()[:1] == [str(uid)] and "Z" not in fields["State"]:
                out.append(int(entry))
    return out


def _descendants(pid: int) -> list[int]:
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
            children.setdefault(ppid, []).append(int(entry))
    out, todo = [], [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            out.append(c)
            todo.append(c)
    return out


def test_nothing_survives_a_check(box):
    from reference_gen import check_program
    from reference_gen.library.catalogue import load_program

    box._run(STAND + "\nwhile True: pass\n", PHASES, wheels=False, limits=SandboxLimits(1, 1))
    box._run_unguarded("import os\ntry:\n    os.fork()\nexcept OSError:\n    pass\nRESULT = 1")
    report = check_program(load_program("go2", "Trot"), "go2", config="C4")
    assert report.error is None
    deadline = time.monotonic() + 2.0
    while _descendants(box._worker.proc.pid) and time.monotonic() < deadline:
        time.sleep(0.01)
    assert _descendants(box._worker.proc.pid) == []
    if os.getuid() == 0:
        while _strays(isolation.SANDBOX_UID) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert _strays(isolation.SANDBOX_UID) == []


def _strays(uid: int) -> list[int]:
    """Sandbox-uid processes that escaped: orphans (re-parented to init or to a subreaper
    above this test process) or still under it. Other sandboxes on the machine (another test
    run, an Eureka env) have a live parent of their own and are not this test's business."""
    mine = set(_descendants(os.getpid()))
    above, pid = {0, 1}, os.getpid()
    while pid > 1:
        above.add(pid)
        try:
            with open(f"/proc/{pid}/stat") as f:
                pid = int(f.read().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            break
    out = []
    for pid in _processes_of(uid):
        try:
            with open(f"/proc/{pid}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        if ppid in above or pid in mine:
            out.append(pid)
    return out


def test_without_seccomp_programs_are_refused_unless_unsafe():
    with Sandbox(_simulate_no_seccomp=True) as sb:
        result = sb.run(STAND, PHASES)
        assert not result.ok and result.error.kind == "sandbox"
        assert "--unsafe-no-isolation" in result.error.message
        assert "\n" not in result.error.message
        assert sb.isolation()["seccomp"] is False
    with Sandbox(_simulate_no_seccomp=True, unsafe_no_isolation=True) as sb:
        assert sb.run(STAND, PHASES).ok
        assert sb.isolation()["unsafe"] is True


@pytest.mark.parametrize("arch", ["x86_64", "aarch64"])
def test_filter_program_is_well_formed(arch):
    code = isolation.build_filter(arch, 1234)
    assert len(code) % 8 == 0 and 0 < len(code) // 8 < 4096
    n = len(code) // 8
    insns = [struct.unpack("=HBBI", code[8 * i : 8 * i + 8]) for i in range(n)]
    # the arch field first: any other architecture kills the process
    assert insns[0] == (0x20, 0, 0, 4) and insns[1][0] == 0x15 and insns[2][3] == 0x80000000
    for i, (op, jt, jf, _) in enumerate(insns):
        if op & 0x07 == 0x05:  # BPF_JMP: every jump lands inside the program
            assert i + 1 + max(jt, jf) < n
    last_op = struct.unpack("=HBBI", code[-8:])
    assert last_op[0] == 0x06 and last_op[3] == 0x00050000 | errno.EPERM


def test_fault_hooks_still_work_under_the_filter(box):
    result = box._run(STAND, PHASES, wheels=False, limits=box.limits, _fault="segv")
    assert result.error is not None and "SIGSEGV" in result.error.message
    assert box.run(STAND, np.linspace(0, 1, 5)).ok


@pytest.mark.parametrize("arch", ["x86_64", "aarch64"])
def test_filter_template_patches_to_the_built_filter(arch):
    plan = isolation.IsolationPlan(arch=arch, template=isolation.filter_template(arch))
    assert len(plan.template[1]) == 3  # kill, tkill, tgkill
    assert isolation._filter_for(plan, 4321) == isolation.build_filter(arch, 4321)


def test_flooding_the_reply_pipe_is_bounded(box):
    # a short declared reply followed by an endless stream: the worker stops reading at the
    # declared length and kills the child's group; the caller gets one bounded, bad reply
    src = (
        "import os, struct\nos.write(3, struct.pack('>Q', 16) + b'x' * 16)\n"
        "chunk = b'y' * (1 << 20)\nwhile True:\n    os.write(3, chunk)\n"
    )
    t0 = time.perf_counter()
    result = box._run_unguarded(src, SandboxLimits(cpu_s=2, wall_s=3))
    assert not result.ok and result.error.kind == "sandbox"
    assert time.perf_counter() - t0 < 3.0
    assert box.run(STAND, PHASES).ok
    deadline = time.monotonic() + 2.0  # the last child is reaped just after its reply
    while _descendants(box._worker.proc.pid) and time.monotonic() < deadline:
        time.sleep(0.01)
    assert _descendants(box._worker.proc.pid) == []
