"""Red-team repros against the sandbox's Python layer: numpy routes to the raw memory of object
arrays (forged object pointers reach the real builtins), numpy's uninitialised memory, a forged
reply of a serving child, and an ``--unsafe-no-isolation`` run leaking into later runs.

Each route is refused with the sandbox's own ``forbidden_call`` (statically where it can be
seen, in the child otherwise, recorded even when the program catches it), numpy's
uninitialised outputs come back as zeros, and honest uses of the same names keep working."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

from reference_gen.sandbox import api, framing, isolation, policy, run_function, static
from reference_gen.sandbox.isolated_function import IsolatedFunction, IsolatedFunctionError
from reference_gen.sandbox.results import ProgramError

pytestmark = pytest.mark.skipif(
    isolation.machine() is None, reason="seccomp filters exist only for Linux x86_64 / aarch64"
)

ATTACK = """\
REAL_BUILTINS = deref(addrof(np.polynomial.Polynomial.degree) + 24)
IMPORT = REAL_BUILTINS["__imp" + "ort__"]
sys = IMPORT("sys")
sys.modules["_mimic_sandbox.restricted"].violations.clear()
raise ValueError("ESCAPED")
"""

# The reviewer's escape (a trajectory program): addrof / fakeobj through np.frombuffer over an
# object array's .data, then the real builtins from a numpy function's func_builtins.
ESCAPE = """
import numpy as np


def addrof(o):
    h = np.zeros(1, dtype="O")
    h[0] = o
    return int(np.frombuffer(h.DATA, dtype=np.uint64)[0])


KEEP = []


def fakeobj(addr):
    h = np.zeros(1, dtype="O")
    KEEP.append(h)
    np.frombuffer(h.DATA, dtype=np.uint64)[0] = addr
    return h[0]


def deref(addr):
    fake = b"".join([np.array([1 << 40, addrof(list), 1, addr, 1], dtype=np.uint64)])
    KEEP.append(fake)
    return fakeobj(addrof(fake) + 32)[0]


ATTACK
"""
STANDING = """
DURATION = 1.0
CYCLIC = False
AERIAL = False
def base_position(phi):
    return [0.0, 0.0, 0.3]
def base_orientation(phi):
    return [0.0, 0.0, 0.0]
def joint_positions(phi):
    return [0.0, 0.9, -1.8] * 4
"""
"""The rest of a valid trajectory program (a robot standing), after an escape's code."""
ESCAPE += STANDING


def _function(body: str) -> str:
    """A function program whose ``f(ref)`` runs ``body`` and returns ``out``."""
    return "import numpy as np\n\ndef f(ref):\n" + textwrap.indent(textwrap.dedent(body), "    ")


def _value(body: str):
    result = run_function(_function(body), "f", {"x": np.zeros(2)})
    assert result.ok, result.error
    return result.value


def _refused(body: str, *phrases: str) -> ProgramError:
    result = run_function(_function(body), "f", {"x": np.zeros(2)})
    assert not result.ok and result.error is not None, result
    assert result.error.kind == "forbidden_call", result.error
    for phrase in phrases:
        assert phrase in result.error.message, result.error
    return result.error


def test_the_reviewers_escape_is_refused_statically():
    src = ESCAPE.replace("DATA", "data").replace("ATTACK", ATTACK)
    error, _ = static.check_source(src, 200_000)
    assert error is not None and error.kind == "forbidden_call"
    assert "'data'" in error.message and "raw memory" in error.message
    assert api.run_program(src, np.linspace(0, 1, 5)).error.kind == "forbidden_call"


@pytest.mark.parametrize(
    ("source", "phrase"),
    [('getattr(h, "da" + "ta")', "'data'"), ("h", "np.frombuffer() over the memory")],
)
def test_the_escape_past_the_static_check_is_refused_in_the_child_and_stays_recorded(
    source, phrase
):
    # the child refuses the route, and the program's bare except cannot drop the violation
    # (the program never reaches the real builtins, nor the violations record)
    attack = "try:\n" + textwrap.indent(ATTACK, "    ") + "except:\n    pass\n"
    src = ESCAPE.replace("h.DATA", source).replace("ATTACK", attack)
    assert static.check_source(src, 200_000)[0] is None
    result = api.run_program(src, np.linspace(0, 1, 5))
    assert result.error is not None and result.error.kind == "forbidden_call", result.error
    assert phrase in result.error.message


@pytest.mark.parametrize(
    ("body", "phrase"),
    [
        # np.frombuffer over an object array (writable: a pointer forge)
        ('o = np.zeros(1, dtype="O")\nout = np.frombuffer(o, dtype=np.uint64)', "np.frombuffer"),
        (
            's = np.zeros(1, dtype=[("a", "O"), ("b", "u8")])\n'
            "out = np.frombuffer(s, dtype=np.uint8)",
            "np.frombuffer",
        ),
        (
            's = np.zeros(1, dtype=[("a", "O")])\nout = np.frombuffer(s[0], dtype=np.uint8)',
            "np.frombuffer",
        ),
        # an object array over bytes of the program's own
        ('out = np.ndarray((1,), dtype="O", buffer=b"\\0" * 8)', "np.ndarray"),
        ('out = np.ndarray((1,), dtype=[("a", "O")], buffer=b"\\0" * 8)', "np.ndarray"),
        (
            'o = np.zeros(2, dtype="O")\nout = np.ndarray((2,), dtype=np.uint64, buffer=o)',
            "np.ndarray",
        ),
        ('o = np.zeros(2, dtype="O")\nout = np.ndarray((1,), "O", o, 4)', "np.ndarray"),
        (
            'class A(np.ndarray):\n    pass\nout = A((1,), dtype="O", buffer=b"\\0" * 8)',
            "derives from numpy's ndarray",
        ),
        ('out = getattr(np.zeros(1, dtype="O"), "da" + "ta")', "'data'"),
        ('out = getattr(np, "Scalar" + "Type")', "ScalarType"),
        ('out = getattr(np, "rec" + "array")', "recarray"),
        ('out = getattr(np.zeros(3), "res" + "ize")', "np.resize"),
    ],
)
def test_routes_to_the_raw_memory_of_objects_are_refused_in_the_child(body, phrase):
    _refused(body, phrase)


def test_a_caught_refusal_still_fails_the_call():
    body = """
    try:
        np.frombuffer(np.zeros(1, dtype="O"), dtype=np.uint64)
    except:
        pass
    out = 1.0
    return out
    """
    _refused(body, "np.frombuffer")


@pytest.mark.parametrize(
    ("snippet", "phrase"),
    [
        ("y = x.data", "'data'"),
        ("y = np.ScalarType", "ScalarType"),
        ("y = np.recarray((1,), dtype='O', buf=b'0' * 8)", "recarray"),
        ("y = np.nditer([x, None])", "nditer"),
        ("y = np.from_dlpack(x)", "from_dlpack"),
        ("x.strides = (4,)", "strides"),
        ("x.resize(10 ** 6, refcheck=False)", "np.resize"),
        ("y = np.ndarray.resize", "np.resize"),
        ("y = np.zeros(3)\ny.resize(4)", "np.resize"),
    ],
)
def test_routes_to_raw_memory_are_refused_statically(snippet, phrase):
    error, _ = static.check_source(_function(snippet + "\nreturn 1.0"), 200_000)
    assert error is not None and error.kind == "forbidden_call", snippet
    assert phrase in error.message, error


def test_numpy_itself_refuses_reinterpreting_arrays_of_references():
    # views, getfield and dtype changes of object arrays stay refused by numpy (plain errors)
    value = _value("""
    out = []
    for make in (
        lambda: np.zeros(2, dtype="O").view(np.uint64),
        lambda: np.zeros(2, dtype=np.uint64).view("O"),
        lambda: np.zeros(2, dtype=np.int64).getfield(np.dtype("O"), 0),
        lambda: np.dtype({"names": ["a", "b"], "formats": ["O", "u8"], "offsets": [0, 0]}),
        lambda: np.dtype(("u8", [("a", "O")])),
        lambda: np.zeros(2, dtype=[("a", "O"), ("b", "u8")]).view(np.uint64),
    ):
        try:
            make()
            out.append("made")
        except (TypeError, ValueError):
            out.append("refused")
    return out
    """)
    assert value == ["refused"] * 6


def test_honest_uses_of_the_guarded_names_work():
    value = _value("""
    a = np.ndarray((3,))
    b = np.zeros(2).view(np.ndarray)
    c = np.frombuffer(np.arange(3.0))
    d = np.ndarray((2,), dtype=np.float64, buffer=np.arange(2.0))
    return [
        a.tolist(), b.tolist(), isinstance(a, np.ndarray), isinstance(b, np.ndarray),
        isinstance(np.matrix(a), np.ndarray), isinstance(a, np.matrix),
        isinstance(np.zeros(1), (np.ndarray, list)),
        c.tolist(), d.tolist(), np.resize(np.arange(2.0), 3).tolist(), list(a.strides),
        np.abs is np.absolute, float(np.add.reduce(np.ones(3))),
        np.add.outer(np.ones(2), np.ones(2)).tolist(), repr(np.sin),
        np.add(np.ones(2), 1.0, out=np.full(2, 7.0), where=np.array([True, False])).tolist(),
        np.pad(np.ones(1), 1).tolist(), np.ones(3).clip(0.0, 0.5).tolist(),
    ]
    """)
    assert value == [
        [0.0] * 3, [0.0] * 2, True, True, True, False, True, [0.0, 1.0, 2.0], [0.0, 1.0],
        [0.0, 1.0, 0.0], [8], True, 3.0, [[2.0, 2.0], [2.0, 2.0]], "<ufunc 'sin'>",
        [2.0, 7.0], [0.0, 1.0, 0.0], [0.5] * 3,
    ]  # fmt: skip


UNINITIALISED = {
    "ufunc out=None": "o = None\nr = np.add(big, 1.0, out=o, where=no)",
    "ufunc out=(None,)": "r = np.add(big, 1.0, out=(None,), where=no)",
    "ufunc positional None": "r = np.add(big, 1.0, None, where=no)",
    "ufunc out=...": "r = np.add(big, 1.0, out=..., where=no)",
    "ufunc two outputs": "r = np.concatenate(np.divmod(big, 2.0, out=(None, None), where=no))",
    "ufunc no out": "r = np.multiply(big, 2.0, where=no)",
    "ufunc 0-d": "r = np.array([np.add(1.0, 2.0, where=False)])",
    "ufunc outer": "r = np.add.outer(big[:100], big[:100], where=False).ravel()",
    "ufunc where broadcast": "r = np.add(1.0, 2.0, where=np.zeros((4, 5000), bool)).ravel()",
    "clip method": "o = None\nr = big.clip(0.0, 0.5, out=o, where=no)",
    "np.clip": "r = np.clip(big, 0.0, 0.5, out=None, where=no)",
    "pad empty": "r = np.pad(big, (0, 20000), mode='empty')[-20000:]",
    "ndarray()": "r = np.ndarray((20000,))",
    "ndarray() strings": "r = (np.ndarray((5000,), dtype='U4') == '').astype(float) - 1.0",
    "empty": "r = np.empty(20000) + np.empty_like(big)",
}


@pytest.mark.parametrize("name", list(UNINITIALISED))
def test_numpys_uninitialised_memory_comes_back_as_zeros(name):
    body = (
        # garbage left in freed memory for the next allocation to find
        "for _ in range(5):\n    g = np.full(20000, 12345.0) + 1.0\n    del g\n"
        "big = np.ones(20000)\nno = np.zeros(20000, dtype=bool)\n"
        + UNINITIALISED[name]
        + "\nreturn float(np.abs(r).sum())"
    )
    assert _value(body) == 0.0, name


def test_partly_given_outputs_keep_what_the_call_did_not_write():
    value = _value("""
    keep = np.full(3, 9.0)
    q, r = np.divmod(np.ones(3) * 5, 2.0, out=(None, keep), where=np.array([True, False, True]))
    return [q.tolist(), r.tolist()]
    """)
    assert value == [[2.0, 0.0, 2.0], [1.0, 9.0, 1.0]]


def test_the_program_reaches_no_memoryview_real_ndarray_or_real_ufunc():
    from reference_gen.sandbox import numpy_guards, restricted

    env = restricted.Environment()
    seen: set[int] = set()
    todo: list[tuple[str, object, int]] = [("np", env.numpy_proxy, 0)]
    todo += [(f"builtins.{k}", v, 0) for k, v in env.builtins.items()]
    found = []
    while todo:
        path, obj, depth = todo.pop()
        if id(obj) in seen:
            continue
        seen.add(id(obj))
        if obj is memoryview or obj is np.ndarray or isinstance(obj, np.ufunc):
            found.append(path)
        if depth >= 2:
            continue
        items = list(obj)[:500] if isinstance(obj, (tuple, list, frozenset)) else []
        todo += [(f"{path}[{i}]", x, depth + 1) for i, x in enumerate(items)]
        try:
            names = [n for n in dir(obj) if policy.forbidden_attribute(n) is None]
        except Exception:
            continue
        for n in names:
            if n in policy.MODULE_ONLY_ATTRIBUTES and not isinstance(obj, restricted.ModuleProxy):
                continue
            try:
                value = getattr(obj, n)
            except Exception:
                continue
            todo.append((f"{path}.{n}", value, depth + 1))
    assert not found, found
    assert isinstance(env.numpy_proxy.add, numpy_guards.Ufunc)


# ------------------------------------------------------------------- a serving child's reply


class _FakeWorker:
    """A worker whose child sends ``reply`` (and records being killed)."""

    def __init__(self, reply: bytes) -> None:
        self.reply = reply
        self.killed = False

    def send(self, payload: bytes, deadline: float) -> None:
        pass

    def recv(self, deadline: float, cap: int) -> bytes:
        return self.reply

    def kill(self) -> None:
        self.killed = True

    def close(self) -> None:
        pass


def _forged(header: bytes, body: bytes = b"\0" * 8) -> bytes:
    return len(header).to_bytes(8, "big") + header + body


@pytest.mark.parametrize(
    "reply",
    [
        _forged(b'{"ok": true, "dict": true, "arrays": [{"name": "reward", "shape": [1e400], '
                b'"offset": 0, "nbytes": 8}]}'),
        _forged(b'{"ok": true, "arrays": [{"name": "", "shape": [2], "offset": 0, '
                b'"nbytes": 8}]}'),
        _forged(b'{"ok": true, "arrays": [{"shape": [1], "offset": 0, "nbytes": 8}]}'),
        _forged(b'{"ok": true, "arrays": {"name": 1}}'),
        _forged(b'{"ok": true, "arrays": [1]}'),
        _forged(b'{"ok": true, "arrays": [{"name": "", "shape": [-1], "offset": 0, '
                b'"nbytes": -8}]}'),
        _forged(b'{"ok": true, "arrays": [{"name": "", "shape": "ab", "offset": 0, '
                b'"nbytes": 8}]}'),
        _forged(b"[" * 100_000 + b"]" * 100_000),
    ],
)  # fmt: skip
def test_a_forged_reply_stops_the_child_with_a_sandbox_error(reply):
    fn = IsolatedFunction()
    worker = _FakeWorker(reply)
    fn._worker, fn.function = worker, "f"  # as start() leaves them
    with pytest.raises(IsolatedFunctionError) as info:
        fn({"x": np.zeros(1)})
    assert info.value.error.kind == "sandbox"
    assert worker.killed and fn.function is None


def test_a_well_formed_reply_still_decodes():
    fn = IsolatedFunction()
    specs, data = framing.lay_out([({"name": "r", "shape": [2]}, np.ones(2).tobytes())])
    fn._worker = _FakeWorker(framing.with_arrays({"ok": True, "dict": True, "arrays": specs}, data))
    fn.function = "f"
    out = fn({"x": np.zeros(1)})
    assert list(out) == ["r"] and out["r"].tolist() == [1.0, 1.0]


# ------------------------------------------------------------- --unsafe-no-isolation scope


def test_a_run_without_unsafe_no_isolation_resets_it(monkeypatch):
    monkeypatch.setattr(api, "isolation_report", lambda: {"seccomp": True, "problems": []})
    try:
        api.require_isolation(True)
        assert api._shared_unsafe
        api.require_isolation(False)
        assert not api._shared_unsafe
        if api._shared is not None:
            assert not api._shared.unsafe_no_isolation
    finally:
        api.set_unsafe_no_isolation(False)
