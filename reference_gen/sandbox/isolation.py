"""The operating-system layer of the program sandbox: what confines a forked child.

Python offers no in-process sandbox, so the defence that holds against a program that gets full
Python inside the child is the kernel's. The sandbox worker (:mod:`reference_gen.sandbox.worker`)
prepares an :class:`IsolationPlan` once at start-up and every child it forks applies it with
:func:`enter_child` after ``fork()`` and before the program is loaded:

- **Namespaces** (worker, once, inherited by every child): new network, IPC, UTS and mount
  namespaces (as root; otherwise inside a new user namespace, where the kernel allows
  unprivileged ones), so the child has no network interface but a down loopback and no shared
  memory segments of the host. An empty, read-only, detached tmpfs (``fsopen``/``fsmount``,
  nothing mounted anywhere) becomes the child's root directory (``chroot``).
- **Privileges** (child): resource limits first (so they cannot be raised again), then every
  capability dropped from the bounding set, no supplementary groups and a fresh unprivileged
  uid/gid (:data:`SANDBOX_UID`, distinct from the worker's) when started as root, otherwise
  the capabilities of the user namespace dropped; ``PR_SET_DUMPABLE 0`` (no
  ``/proc/<pid>/mem``, no ptrace), ``PR_SET_NO_NEW_PRIVS``.
- **seccomp-BPF allow-list** (child, last): a filter assembled here (x86_64 and aarch64 syscall
  tables; any other architecture in the ``arch`` field kills the process) that lets through
  only what CPython and numpy need to compute: ``read`` of the job pipe (fd 0), ``write`` of the
  reply pipe (fd 3), memory management without executable mappings (``mmap`` / ``mprotect``
  with ``PROT_EXEC`` fail), ``futex``, clocks, signal handling and return, the CPU timer,
  ``getrandom``, ``kill`` / ``tgkill`` of its own pid only, and exit. Every other system call
  fails with ``EPERM``: ``open``/``openat``, ``socket``, ``connect``, ``clone``/``fork``/
  ``vfork``/``execve``, ``kill`` of others, ``ptrace``, ``process_vm_*``, ``mkdir``,
  ``unlink``, ``rename``, ``symlink``, ``chmod``, ``unshare``, ``mount``, ``prctl`` ...

Elsewhere (macOS, or Linux on an architecture without a syscall table here) the plan has no
seccomp layer and no namespaces; the child keeps what POSIX offers (own process group,
resource limits, no fds but its pipes, the worker's minimal environment) and, on Linux, the
``prctl`` settings. :meth:`IsolationPlan.layers` lists only what a child really gets, and the
caller refuses LLM-written code there unless the user opts in.

The filter goes through ``prctl(PR_SET_SECCOMP, SECCOMP_MODE_FILTER, &sock_fprog)`` via
``ctypes``: no extra dependency, and the program is small enough (about 130 instructions) to
assemble and read here. A PID namespace is not used: the child cannot create processes at all
(``clone`` fails), and the worker still kills the child's process group at the end of each job.

This module imports only the standard library: the worker runs as ``python -s -P`` without the
``reference_gen`` package.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import platform
import struct
from dataclasses import dataclass, field
from typing import Any

SANDBOX_UID = 65534
"""uid and gid of a child when the worker runs as root (``nobody`` on most systems)."""

READ_FD = 0
"""The only fd the child may read (a function server's request pipe; else ``/dev/null``)."""
WRITE_FD = 3
"""The only fd the child may write: its reply pipe."""

EXIT_ISOLATION_FAILED = 72
"""Exit status of a child that could not apply its isolation (nothing of the program ran)."""

# prctl options
_PR_SET_PDEATHSIG = 1
_PR_SET_DUMPABLE = 4
_PR_CAPBSET_DROP = 24
_PR_SET_SECCOMP = 22
_PR_SET_NO_NEW_PRIVS = 38
_SECCOMP_MODE_FILTER = 2

# unshare flags
_CLONE_NEWNS = 0x00020000
_CLONE_NEWUTS = 0x04000000
_CLONE_NEWIPC = 0x08000000
_CLONE_NEWUSER = 0x10000000
_CLONE_NEWNET = 0x40000000
_MS_REC = 0x4000
_MS_PRIVATE = 1 << 18

# seccomp return values
_RET_KILL_PROCESS = 0x80000000
_RET_ERRNO = 0x00050000
_RET_ALLOW = 0x7FFF0000

# classic BPF opcodes
_LD_W_ABS = 0x20
_JEQ_K = 0x15
_JSET_K = 0x45
_RET_K = 0x06

_PROT_EXEC = 0x4

_AUDIT_ARCH = {"x86_64": 0xC000003E, "aarch64": 0xC00000B7}

# name -> number, per architecture (x86_64 from asm/unistd_64.h, aarch64 the generic table)
_SYSCALLS: dict[str, dict[str, int]] = {
    "x86_64": {
        "read": 0, "write": 1, "close": 3, "fstat": 5, "lseek": 8, "mmap": 9, "mprotect": 10,
        "munmap": 11, "brk": 12, "rt_sigaction": 13, "rt_sigprocmask": 14, "rt_sigreturn": 15,
        "sched_yield": 24, "mremap": 25, "madvise": 28, "nanosleep": 35, "getitimer": 36,
        "setitimer": 38, "getpid": 39, "exit": 60, "kill": 62, "gettimeofday": 96,
        "getrusage": 98, "times": 100, "sigaltstack": 131, "tkill": 200, "futex": 202,
        "sched_getaffinity": 204, "clock_gettime": 228, "clock_getres": 229,
        "clock_nanosleep": 230, "exit_group": 231, "tgkill": 234, "gettid": 186,
        "prlimit64": 302, "getrandom": 318, "fsopen": 430, "fsconfig": 431, "fsmount": 432,
        "capset": 126, "getuid": 102, "getgid": 104, "geteuid": 107, "getegid": 108,
        "getppid": 110,
    },
    "aarch64": {
        "read": 63, "write": 64, "close": 57, "fstat": 80, "lseek": 62, "mmap": 222,
        "mprotect": 226, "munmap": 215, "brk": 214, "rt_sigaction": 134, "rt_sigprocmask": 135,
        "rt_sigreturn": 139, "sched_yield": 124, "mremap": 216, "madvise": 233,
        "nanosleep": 101, "getitimer": 102, "setitimer": 103, "getpid": 172, "exit": 93,
        "kill": 129, "gettimeofday": 169, "getrusage": 165, "times": 153, "sigaltstack": 132,
        "tkill": 130, "futex": 98, "sched_getaffinity": 123, "clock_gettime": 113,
        "clock_getres": 114, "clock_nanosleep": 115, "exit_group": 94, "tgkill": 131,
        "gettid": 178, "prlimit64": 261, "getrandom": 278, "fsopen": 430, "fsconfig": 431,
        "fsmount": 432, "capset": 91, "getuid": 174, "geteuid": 175, "getgid": 176,
        "getegid": 177, "getppid": 173,
    },
}  # fmt: skip

_PLAIN_ALLOWED = (
    "close", "fstat", "lseek", "munmap", "brk", "rt_sigaction", "rt_sigprocmask",
    "rt_sigreturn", "sched_yield", "mremap", "madvise", "nanosleep", "getitimer", "setitimer",
    "getpid", "exit", "gettimeofday", "getrusage", "times", "sigaltstack", "futex",
    "sched_getaffinity", "clock_gettime", "clock_getres", "clock_nanosleep", "exit_group",
    "gettid", "getrandom", "getuid", "getgid", "geteuid", "getegid", "getppid",
)  # fmt: skip
"""System calls allowed whatever their arguments (none reaches outside the process)."""


def machine() -> str | None:
    """The syscall table this process uses (``"x86_64"`` / ``"aarch64"``), or ``None``."""
    if os.uname().sysname != "Linux":
        return None
    m = platform.machine().lower()
    m = {"amd64": "x86_64", "arm64": "aarch64"}.get(m, m)
    return m if m in _SYSCALLS and struct.calcsize("P") == 8 else None


def has_prctl(libc: Any) -> bool:
    """Whether ``libc`` offers Linux's ``prctl`` (dumpable, no_new_privs, pdeathsig, seccomp):
    only on Linux; macOS's libc has no such symbol."""
    if os.uname().sysname != "Linux":
        return False
    try:
        return getattr(libc, "prctl", None) is not None
    except (AttributeError, OSError):
        return False


# --------------------------------------------------------------------------- the BPF program


def _insn(code: int, jt: int, jf: int, k: int) -> bytes:
    return struct.pack("=HBBI", code, jt, jf, k & 0xFFFFFFFF)


def _arg_lo(i: int) -> int:
    return 16 + 8 * i  # seccomp_data.args[i], low word on a little-endian machine


def build_filter(arch: str, own_pid: int) -> bytes:
    """The child's seccomp allow-list as a classic BPF program (``sock_filter`` array bytes).

    Conditions read only the low 32 bits of an argument where the kernel itself truncates it
    to ``int`` (fds, pids, ``prot``), and both halves of a pointer.
    """
    nr = _SYSCALLS[arch]
    eperm = _RET_ERRNO | errno.EPERM
    # (name, [(kind, arg, value)]): "eq" low word equals, "noflag" low word & value == 0,
    # "null" the whole 64-bit argument is zero
    rules: list[tuple[str, list[tuple[str, int, int]]]] = [(n, []) for n in _PLAIN_ALLOWED]
    rules += [
        ("read", [("eq", 0, READ_FD)]),
        ("write", [("eq", 0, WRITE_FD)]),
        ("mmap", [("noflag", 2, _PROT_EXEC)]),
        ("mprotect", [("noflag", 2, _PROT_EXEC)]),
        ("kill", [("eq", 0, own_pid)]),
        ("tkill", [("eq", 0, own_pid)]),  # the main thread's tid is the pid
        ("tgkill", [("eq", 0, own_pid)]),
        ("prlimit64", [("eq", 0, 0), ("null", 2, 0)]),  # read its own limits only
    ]
    prog = [
        _insn(_LD_W_ABS, 0, 0, 4),  # arch
        _insn(_JEQ_K, 1, 0, _AUDIT_ARCH[arch]),
        _insn(_RET_K, 0, 0, _RET_KILL_PROCESS),
    ]
    for name, conds in rules:
        body: list[tuple[int, int, int, int]] = []  # jump offsets to the block's EPERM fixed below
        for kind, arg, value in conds:
            if kind == "null":
                for off in (_arg_lo(arg), _arg_lo(arg) + 4):
                    body += [(_LD_W_ABS, 0, 0, off), (_JEQ_K, 0, -1, 0)]
            else:
                body.append((_LD_W_ABS, 0, 0, _arg_lo(arg)))
                body.append((_JEQ_K, 0, -1, value) if kind == "eq" else (_JSET_K, -1, 0, value))
        body.append((_RET_K, 0, 0, _RET_ALLOW))
        if conds:
            body.append((_RET_K, 0, 0, eperm))
        fail = len(body) - 1
        prog.append(_insn(_LD_W_ABS, 0, 0, 0))  # nr
        prog.append(_insn(_JEQ_K, 0, len(body), nr[name]))
        for i, (code, jt, jf, k) in enumerate(body):
            jt = fail - i - 1 if jt < 0 else jt
            jf = fail - i - 1 if jf < 0 else jf
            prog.append(_insn(code, jt, jf, k))
    prog.append(_insn(_RET_K, 0, 0, eperm))
    return b"".join(prog)


_PID_SENTINEL = 0x7FFFFFF1  # above any pid the kernel hands out (pid_max <= 2**22)


def filter_template(arch: str) -> tuple[bytes, list[int]]:
    """:func:`build_filter` with a placeholder pid, and the byte offsets of its pid constants
    (a forked child patches in its own pid: microseconds instead of a rebuild)."""
    code = build_filter(arch, _PID_SENTINEL)
    offsets = []
    for i in range(0, len(code), 8):
        op, _, _, k = struct.unpack_from("=HBBI", code, i)
        if op == _JEQ_K and k == _PID_SENTINEL:
            offsets.append(i + 4)
    return code, offsets


def _filter_for(plan: IsolationPlan, pid: int) -> bytes:
    if plan.template is None:
        return build_filter(plan.arch or "", pid)
    code = bytearray(plan.template[0])
    for off in plan.template[1]:
        struct.pack_into("=I", code, off, pid)
    return bytes(code)


class _SockFprog(ctypes.Structure):
    _fields_ = [("len", ctypes.c_ushort), ("filter", ctypes.c_void_p)]


# --------------------------------------------------------------------------- plan


@dataclass
class IsolationPlan:
    """What every child of one worker applies, decided (and probed) once by the worker.

    Attributes:
        arch: syscall table for the seccomp filter, or ``None`` (no seccomp: not Linux, or an
            architecture without a table here).
        seccomp: the filter is applied (the worker's probe child confirmed that it loads and
            refuses ``open`` and ``socket``).
        drop_to_uid: uid/gid the child switches to (running as root), else ``None``.
        drop_caps: the child has capabilities to drop (root, or a user namespace).
        root_fd: fd of the empty read-only tmpfs that becomes the child's root, or ``None``.
        namespaces: namespaces the worker (and so every child) runs in.
        cap_last: highest capability number of the kernel.
        memory_limit: the child gets an address-space limit (``RLIMIT_AS``: Linux; macOS
            does not enforce it).
        prctl: the child applies Linux's ``prctl`` settings (not dumpable, no_new_privs,
            pdeathsig); ``False`` where libc has no ``prctl`` (macOS).
        problems: why a layer is missing, one line each.
    """

    arch: str | None = None
    seccomp: bool = False
    drop_to_uid: int | None = None
    drop_caps: bool = False
    root_fd: int | None = None
    namespaces: list[str] = field(default_factory=list)
    cap_last: int = 40
    memory_limit: bool = True
    prctl: bool = False
    problems: list[str] = field(default_factory=list)
    template: tuple[bytes, list[int]] | None = None

    def layers(self) -> list[str]:
        """The active layers, one short phrase each (what a report lists)."""
        out = []
        if self.seccomp:
            out.append(f"seccomp-bpf allow-list ({self.arch}; other syscalls fail with EPERM)")
        if self.drop_to_uid is not None:
            out.append(f"unprivileged uid/gid {self.drop_to_uid}, no supplementary groups")
        if self.drop_caps:
            out.append("no capabilities")
        out += [f"{ns} namespace" for ns in self.namespaces]
        if self.root_fd is not None:
            out.append("empty read-only root directory")
        if self.prctl:
            out += ["no_new_privs", "not dumpable (no ptrace, no /proc/<pid>/mem)"]
        out.append(
            f"resource limits (cpu, {'memory, ' if self.memory_limit else ''}files, processes)"
            + (" set before dropping privileges" if self.drop_caps else "")
        )
        out.append(
            "own process group, killed at job end"
            + ("; dies with its worker (pdeathsig)" if self.prctl else "")
        )
        return out

    def to_json(self) -> dict[str, Any]:
        return {"layers": self.layers(), "seccomp": self.seccomp, "problems": self.problems}


def _libc() -> Any:
    libc = ctypes.CDLL(None, use_errno=True)
    libc.syscall.restype = ctypes.c_long
    return libc


def _check(ret: int, what: str) -> None:
    if ret < 0:
        err = ctypes.get_errno()
        raise OSError(err, f"{what}: {os.strerror(err)}")


def _write_file(path: str, text: str) -> None:
    fd = os.open(path, os.O_WRONLY)
    try:
        os.write(fd, text.encode())
    finally:
        os.close(fd)


def _empty_root(libc: Any, arch: str) -> int:
    """A detached, empty, read-only tmpfs mount (its fd); mounted nowhere."""
    nr = _SYSCALLS[arch]
    fs = libc.syscall(nr["fsopen"], b"tmpfs", 1)
    _check(fs, "fsopen")
    try:
        _check(libc.syscall(nr["fsconfig"], fs, 1, b"size", b"4k", 0), "fsconfig")
        _check(libc.syscall(nr["fsconfig"], fs, 1, b"mode", b"0555", 0), "fsconfig")
        _check(libc.syscall(nr["fsconfig"], fs, 6, None, None, 0), "fsconfig create")
        flags = 0x1 | 0x2 | 0x4 | 0x8  # MOUNT_ATTR_RDONLY | NOSUID | NODEV | NOEXEC
        mfd = libc.syscall(nr["fsmount"], fs, 1, flags)  # FSMOUNT_CLOEXEC
        _check(mfd, "fsmount")
        return int(mfd)
    finally:
        os.close(fs)


def prepare_worker(*, seccomp: bool = True, libc: Any = None) -> IsolationPlan:
    """Set up the worker's own protection and namespaces; return the plan for its children.

    Called once in the (single-threaded) worker before it serves jobs. ``seccomp=False``
    simulates a system without seccomp (tests of the refusal). ``libc`` is the one the
    children use (default: this process's). The seccomp filter itself is confirmed by the
    worker's probe child.
    """
    libc = _libc() if libc is None else libc
    plan = IsolationPlan()
    system = os.uname().sysname
    plan.prctl = has_prctl(libc)
    plan.memory_limit = system == "Linux"
    plan.arch = machine() if plan.prctl else None
    if plan.arch is None:
        plan.problems.append(f"no seccomp filter for {system}/{platform.machine()}")
        if not plan.memory_limit:
            plan.problems.append(f"no memory limit ({system} does not enforce RLIMIT_AS)")
        if plan.prctl:
            with contextlib.suppress(OSError, AttributeError):
                libc.prctl(_PR_SET_DUMPABLE, 0, 0, 0, 0)
        return plan
    libc.syscall.restype = ctypes.c_long
    with contextlib.suppress(OSError, ValueError), open("/proc/sys/kernel/cap_last_cap") as f:
        plan.cap_last = int(f.read())
    uid, gid = os.getuid(), os.getgid()
    root = uid == 0
    flags = _CLONE_NEWNET | _CLONE_NEWIPC | _CLONE_NEWUTS | _CLONE_NEWNS
    names = ["network", "ipc", "uts", "mount"]
    if not root:
        flags |= _CLONE_NEWUSER
        names.insert(0, "user")
    if libc.unshare(flags) == 0:
        plan.namespaces = names
        if not root:
            with contextlib.suppress(OSError):
                _write_file("/proc/self/setgroups", "deny")
            try:
                _write_file("/proc/self/uid_map", f"{uid} {uid} 1")
                _write_file("/proc/self/gid_map", f"{gid} {gid} 1")
            except OSError as exc:
                plan.problems.append(f"user namespace id maps: {exc}")
        libc.mount(None, b"/", None, _MS_REC | _MS_PRIVATE, None)
    else:
        err = ctypes.get_errno()
        plan.problems.append(f"namespaces unavailable (unshare: {os.strerror(err)})")
    have_caps = root or "user" in plan.namespaces
    plan.drop_caps = have_caps
    if root:
        plan.drop_to_uid = SANDBOX_UID
    if have_caps:
        try:
            plan.root_fd = _empty_root(libc, plan.arch)
            os.set_inheritable(plan.root_fd, False)
        except OSError as exc:
            plan.problems.append(f"empty root unavailable ({exc.strerror or exc})")
    if not seccomp:
        plan.problems.append("seccomp disabled")
    plan.seccomp = seccomp
    plan.template = filter_template(plan.arch)
    # last: it makes /proc/self root-owned, so the id maps above could not be written after it
    libc.prctl(_PR_SET_DUMPABLE, 0, 0, 0, 0)  # no ptrace of the worker, no /proc/<pid>/mem
    return plan


# --------------------------------------------------------------------------- child side


def _drop_capabilities(libc: Any, plan: IsolationPlan) -> None:
    for cap in range(plan.cap_last + 1):
        # without CAP_SETPCAP (some containers) this fails; the uid change below still clears
        # every capability, and the bounding set only matters across execve (refused anyway)
        if libc.prctl(_PR_CAPBSET_DROP, cap, 0, 0, 0) != 0 and plan.drop_to_uid is None:
            _check(-1, f"PR_CAPBSET_DROP {cap}")
    if plan.drop_to_uid is not None:
        ident = plan.drop_to_uid
        os.setgroups([])
        os.setresgid(ident, ident, ident)
        os.setresuid(ident, ident, ident)  # from root: clears every capability
        if os.getuid() != ident or os.geteuid() != ident:
            raise OSError(errno.EPERM, "setresuid did not take")
    else:  # a user namespace: no uid change, drop what the namespace gave
        header = (ctypes.c_uint32 * 2)(0x20080522, 0)  # _LINUX_CAPABILITY_VERSION_3, self
        data = (ctypes.c_uint32 * 6)()
        _check(libc.syscall(_SYSCALLS[plan.arch or ""]["capset"], header, data), "capset")


def _die_with(libc: Any, parent: int) -> None:
    _check(libc.prctl(_PR_SET_PDEATHSIG, 9, 0, 0, 0), "PR_SET_PDEATHSIG")
    if os.getppid() != parent:  # the parent died before the setting took
        os._exit(EXIT_ISOLATION_FAILED)


def enter_child(plan: IsolationPlan, libc: Any, apply_limits: Any, parent: int) -> None:
    """Apply ``plan`` in a freshly forked child; raises ``OSError`` if any layer fails.

    Order: own process group and pdeathsig, empty root, resource limits (``apply_limits()``)
    while still privileged, capabilities and uid, not dumpable, no_new_privs, then the seccomp
    filter last (it also forbids every call made before it). A plan without ``prctl``
    (macOS: no namespaces, capabilities or seccomp in it either) skips those ``prctl`` steps
    and keeps the process group and the limits.
    """
    os.setpgid(0, 0)
    if plan.prctl:
        _die_with(libc, parent)
    if plan.root_fd is not None:
        os.fchdir(plan.root_fd)
        os.chroot(".")
        os.chdir("/")
        os.close(plan.root_fd)
    apply_limits()
    if plan.drop_caps:
        _drop_capabilities(libc, plan)
        _die_with(libc, parent)  # a change of credentials clears the parent-death signal
    if plan.prctl:
        _check(libc.prctl(_PR_SET_DUMPABLE, 0, 0, 0, 0), "PR_SET_DUMPABLE")
        _check(libc.prctl(_PR_SET_NO_NEW_PRIVS, 1, 0, 0, 0), "PR_SET_NO_NEW_PRIVS")
    if plan.seccomp and plan.arch is not None:
        code = _filter_for(plan, os.getpid())
        buf = ctypes.create_string_buffer(code, len(code))
        prog = _SockFprog(len(code) // 8, ctypes.cast(buf, ctypes.c_void_p))
        _check(
            libc.prctl(_PR_SET_SECCOMP, _SECCOMP_MODE_FILTER, ctypes.byref(prog), 0, 0),
            "PR_SET_SECCOMP",
        )


def probe_refusals() -> dict[str, str]:
    """In a confined child: how ``open`` and ``socket`` fail (``"EPERM"`` when filtered)."""
    import socket

    out = {}
    for name, attempt in (
        ("open", lambda: os.close(os.open("/", os.O_RDONLY))),
        ("socket", lambda: socket.socket(socket.AF_INET, socket.SOCK_STREAM).close()),
    ):
        try:
            attempt()
            out[name] = "allowed"
        except OSError as exc:
            out[name] = errno.errorcode.get(exc.errno or 0, str(exc.errno))
    return out
