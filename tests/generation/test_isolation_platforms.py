"""The sandbox where the kernel layer does not exist (macOS; Linux on an architecture without a
syscall table here): the child skips the Linux-only calls and keeps the POSIX ones, the report
lists only what is active, LLM-written code is refused unless the user opts in, and an opt-in
says in one stderr line what is missing.

macOS is emulated on this Linux machine: in-process by a fake ``os.uname`` and a libc without
``prctl``; for a real worker by :mod:`mac_worker`'s wrapper script.
"""

from __future__ import annotations

import ctypes
import json
import os

import numpy as np
import pytest
from mac_worker import MAC_LAYERS, use_mac_worker
from test_sandbox_isolation import STAND  # a standing program that passes every check

from mimic_cli.main import main
from reference_gen.sandbox import (
    IsolationUnavailableError,
    Sandbox,
    isolation,
    require_isolation,
    set_unsafe_no_isolation,
)
from reference_gen.sandbox import api as sandbox_api
from reference_gen.sandbox.isolated_function import IsolatedFunction, IsolatedFunctionError

PHASES = np.linspace(0.0, 1.0, 50)
DOUBLE = "def double(ref):\n    return ref['x'] * 2.0\n"
DARWIN = os.uname_result(("Darwin", "mac", "23.6.0", "Darwin Kernel", "arm64"))


class MacLibc:
    """A libc as macOS has it: no ``prctl`` symbol."""

    def __getattr__(self, name: str):
        raise AttributeError(f"dlsym(RTLD_DEFAULT, {name}): symbol not found")


@pytest.fixture()
def darwin(monkeypatch):
    monkeypatch.setattr(os, "uname", lambda: DARWIN)


@pytest.fixture(autouse=True)
def _reset_choice():
    yield
    set_unsafe_no_isolation(False)


# --------------------------------------------------------------------------- the plan


def test_prctl_only_on_linux_with_the_symbol(darwin):
    assert not isolation.has_prctl(ctypes.CDLL(None))  # "Darwin": whatever libc has
    assert isolation.machine() is None


def test_prctl_missing_from_libc():
    assert not isolation.has_prctl(MacLibc())
    if os.uname().sysname == "Linux":
        assert isolation.has_prctl(ctypes.CDLL(None))


def test_macos_plan_lists_only_its_layers(darwin):
    plan = isolation.prepare_worker(libc=MacLibc())
    assert plan.arch is None and not plan.seccomp and not plan.prctl and not plan.memory_limit
    assert plan.layers() == MAC_LAYERS
    assert any("Darwin" in p for p in plan.problems)
    assert any("RLIMIT_AS" in p for p in plan.problems)


def test_linux_without_a_syscall_table_keeps_prctl(monkeypatch):
    if not isolation.has_prctl(ctypes.CDLL(None)):
        pytest.skip("needs Linux")
    monkeypatch.setattr(isolation, "machine", lambda: None)  # e.g. riscv64
    calls = []

    class Libc:
        def prctl(self, *args):
            calls.append(args[0])
            return 0

    plan = isolation.prepare_worker(libc=Libc())
    assert plan.prctl and plan.arch is None and not plan.seccomp
    layers = " ".join(plan.layers())
    assert "no_new_privs" in layers and "not dumpable" in layers and "pdeathsig" in layers
    assert "memory" in layers and "seccomp" not in layers and "namespace" not in layers
    assert calls == [4]  # the worker made itself not dumpable


def _in_child(plan: isolation.IsolationPlan, libc) -> dict:
    """Fork; the child applies ``plan`` and reports what happened."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # pragma: no cover (child)
        try:
            os.close(r)
            limited = []
            isolation.enter_child(plan, libc, lambda: limited.append(True), os.getppid())
            out = {"ok": True, "limits": bool(limited), "own_group": os.getpgid(0) == os.getpid()}
        except BaseException as exc:
            out = {"ok": False, "error": type(exc).__name__}
        os.write(w, json.dumps(out).encode())
        os._exit(0)
    os.close(w)
    with os.fdopen(r, "rb") as f:
        data = f.read()
    os.waitpid(pid, 0)
    return json.loads(data)


def test_child_without_prctl_keeps_the_posix_layers():
    plan = isolation.IsolationPlan(memory_limit=False, problems=["no seccomp filter"])
    assert _in_child(plan, MacLibc()) == {"ok": True, "limits": True, "own_group": True}


def test_seccomp_without_prctl_fails_closed():
    plan = isolation.IsolationPlan(arch="x86_64", seccomp=True)
    assert _in_child(plan, MacLibc()) == {"ok": False, "error": "AttributeError"}


# --------------------------------------------------------------------------- a macOS worker


@pytest.fixture()
def mac(monkeypatch, tmp_path):
    use_mac_worker(monkeypatch, tmp_path)


def test_macos_worker_reports_its_layers_and_refuses(mac):
    with Sandbox() as sb:
        info = sb.isolation()
        assert info["seccomp"] is False and info["layers"] == MAC_LAYERS
        assert any("Darwin" in p for p in info["problems"])
        result = sb.run(STAND, PHASES)
    assert not result.ok and result.error.kind == "sandbox"
    message = result.error.message
    assert "--unsafe-no-isolation" in message and "unsafe_no_isolation=True" in message
    assert "\n" not in message


def test_macos_worker_runs_programs_with_the_opt_in(mac):
    with Sandbox(unsafe_no_isolation=True) as sb:
        result = sb.run(STAND, PHASES)
        assert result.ok, result.error
        assert sb.isolation()["unsafe"] is True
        assert result.output.base_position.shape == (50, 3)


def test_macos_isolated_function_follows_the_opt_in(mac):
    x = {"x": np.arange(3.0)}
    with IsolatedFunction(unsafe_no_isolation=True) as f:
        f.start(DOUBLE, "double")
        assert np.array_equal(f(x), 2 * np.arange(3.0))
    with IsolatedFunction() as f, pytest.raises(IsolatedFunctionError, match="unsafe_no_isolat"):
        f.start(DOUBLE, "double")  # default: the process's choice, off
    set_unsafe_no_isolation(True)  # what require_isolation(True) / --unsafe-no-isolation set
    with IsolatedFunction() as f:
        f.start(DOUBLE, "double")
        assert np.array_equal(f(x), 2 * np.arange(3.0))
    with IsolatedFunction(unsafe_no_isolation=False) as f, pytest.raises(IsolatedFunctionError):
        f.start(DOUBLE, "double")  # an explicit False is kept


# --------------------------------------------------------------------------- the opt-in's line

NO_SECCOMP = {"layers": MAC_LAYERS, "seccomp": False, "problems": ["no seccomp filter for Darwin"]}


@pytest.fixture()
def no_seccomp(monkeypatch):
    monkeypatch.setattr(sandbox_api, "isolation_report", lambda: dict(NO_SECCOMP))


def test_opt_in_warns_once_naming_what_is_missing(no_seccomp, capsys):
    require_isolation(True)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("warning: ")
    for missing in ("seccomp allow-list", "namespaces", "empty root", "no_new_privs", "Darwin"):
        assert missing in err
    require_isolation(True)  # the same process, the same choice: said once
    assert capsys.readouterr().err == ""
    with pytest.raises(IsolationUnavailableError, match="unsafe_no_isolation=True"):
        require_isolation(False)
    require_isolation(True)  # chosen again after a run that required isolation: said again
    assert capsys.readouterr().err.startswith("warning: ")


def test_no_warning_where_seccomp_works(monkeypatch, capsys):
    monkeypatch.setattr(
        sandbox_api, "isolation_report", lambda: {"layers": ["seccomp"], "seccomp": True}
    )
    require_isolation(True)
    assert capsys.readouterr().err == ""


def test_generate_with_the_opt_in_prints_the_warning(no_seccomp, capsys):
    args = ["generate", "trot", "--robot", "go2", "--backend", "offline", "--no-save"]
    assert main([*args, "--unsafe-no-isolation"]) == 0
    lines = [x for x in capsys.readouterr().err.splitlines() if x.startswith("warning: ")]
    assert len(lines) == 1 and "missing seccomp allow-list" in lines[0]
