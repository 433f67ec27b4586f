"""Red-team repros (a second round) against the sandbox's Python layer: a program's subclass of a
numpy array type whose ``dtype`` property lies (``uint8`` over an object array) made the numpy
guards hand out an object array's pointers as writable integers (a full escape through
``np.frombuffer`` or ``np.ndarray(..., buffer=...)``) and skip their zero-filling (state through
uninitialised memory); ``x.tobytes()`` read an object array's pointers; numpy's einsum and finfo
caches outlive a namespace.

A class derived from a numpy array or scalar type is refused (statically where the base is
named, in the child however it is reached), the guards read the real dtype whatever a subclass
says, ``tobytes`` is refused, and numpy's caches are emptied before each namespace."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest
from test_sandbox_escapes import STANDING

from reference_gen.sandbox import (
    api,
    isolation,
    numpy_guards,
    run_function,
    static,
    violation_log,
)

pytestmark = pytest.mark.skipif(
    isolation.machine() is None, reason="seccomp filters exist only for Linux x86_64 / aarch64"
)


# The reviewer's escapes (x01: np.frombuffer, x03: np.ndarray(buffer=)), cut to the forge.
ESCAPE = """
import numpy as np
Base = BASE


class Lie(Base):
    @property
    def dtype(self):
        return np.dtype(np.uint8)


def raw(objarr):
    return RAW


def addrof(o):
    h = np.zeros(1, dtype="O")
    h[0] = o
    return int(raw(h)[0])


REAL_BUILTINS_AT = addrof(np.polynomial.Polynomial.degree) + 24
raise ValueError("ESCAPED")
"""

RAWS = {
    "frombuffer": "np.frombuffer(objarr.reshape(1, -1).view(Lie), dtype=np.uint64)",
    "ndarray buffer": "np.ndarray((1,), dtype=np.uint64, buffer=objarr.reshape(1, -1).view(Lie))",
}

# x04: a subclass that says "O" so that np.ndarray(shape) is not zero-filled
UNINIT = """
import numpy as np


class Lie(BASE):
    @property
    def dtype(self):
        return np.dtype("O")


junk = np.full(4096, 12345.0)
del junk
g = np.asarray(Lie((4096,)))
raise ValueError(f"UNINIT {int(np.count_nonzero(g))}")
"""


def _program(template: str, base: str, raw: str = "") -> str:
    return template.replace("BASE", base).replace("RAW", raw) + STANDING


@pytest.mark.parametrize("raw", list(RAWS))
@pytest.mark.parametrize("base", ["np.ndarray", "np.matrix"])
def test_the_lying_dtype_escape_is_refused_statically(base, raw):
    src = _program(ESCAPE, "0", RAWS[raw]).replace("(Base)", f"({base})")
    error, _ = static.check_source(src, 200_000)
    assert error is not None and error.kind == "forbidden_call", error
    assert f"derives from numpy's {base[3:]}" in error.message
    assert api.run_program(src, np.linspace(0, 1, 5)).error.kind == "forbidden_call"


@pytest.mark.parametrize("raw", list(RAWS))
@pytest.mark.parametrize("base", ["np.ndarray", "np.matrix", "np.float64", "[np.matrix][0]"])
def test_the_lying_dtype_escape_past_the_static_check_is_refused_in_the_child(base, raw):
    src = _program(ESCAPE, base, RAWS[raw])  # Base = np.matrix hides it from the static check
    assert static.check_source(src, 200_000)[0] is None
    error = api.run_program(src, np.linspace(0, 1, 5)).error
    assert error is not None and error.kind == "forbidden_call", error
    assert "subclassing numpy's array and scalar types" in error.message
    assert "ESCAPED" not in error.message


def test_the_uninitialised_subclass_is_refused():
    for base in ("np.ndarray", "[np.ndarray][0]"):
        error = api.run_program(_program(UNINIT, base), np.linspace(0, 1, 5)).error
        assert error is not None and error.kind == "forbidden_call", error
        assert "UNINIT" not in error.message


def test_a_subclass_of_a_program_class_and_a_numpy_type_is_refused():
    body = """
    class Mine:
        pass
    bases = [Mine, np.int64]
    class Both(bases[0], bases[1]):
        pass
    return 1.0
    """
    src = "import numpy as np\n\ndef f(ref):\n" + textwrap.indent(textwrap.dedent(body), "    ")
    result = run_function(src, "f", {"x": np.zeros(2)})
    assert not result.ok and result.error.kind == "forbidden_call"
    assert "derives from numpy's int64" in result.error.message


def test_honest_types_isinstance_and_annotations_still_work():
    body = """
    def norm(v: np.ndarray) -> np.ndarray:
        return np.asarray(v) / np.linalg.norm(v)
    class Holder:
        def __init__(self, x: np.ndarray):
            self.x = np.asarray(x)
    h = Holder(np.ones(2))
    m = np.matrix(np.eye(2))
    return [
        norm(np.array([3.0, 4.0])).tolist(), isinstance(h.x, np.ndarray),
        isinstance(m, np.ndarray), isinstance(np.float64(1.0), np.generic),
        float(np.einsum("ij,jk->ik", np.eye(2), np.ones((2, 2)), optimize=True).sum()),
    ]
    """
    src = "import numpy as np\n\ndef f(ref):\n" + textwrap.indent(textwrap.dedent(body), "    ")
    result = run_function(src, "f", {"x": np.zeros(2)})
    assert result.ok, result.error
    assert result.value == [[0.6, 0.8], True, True, True, 4.0]


# ------------------------------------------------- the guards read numpy's own dtype (caller side)


class _SaysUint8(np.ndarray):
    @property
    def dtype(self):
        return np.dtype(np.uint8)


class _SaysObject(np.matrix):
    @property
    def dtype(self):
        return np.dtype("O")


def test_the_guards_read_the_real_dtype_not_the_subclass_property():
    lie = np.zeros(2, dtype="O").view(_SaysUint8)
    assert lie.dtype == np.uint8  # what the subclass says
    assert numpy_guards.real_dtype(lie) == np.dtype("O")
    assert numpy_guards.holds_objects(lie)
    assert numpy_guards.real_dtype(np.float32(1.0)) == np.float32
    assert numpy_guards.real_dtype([1.0]) is None
    with pytest.raises(violation_log.Violation, match=r"np\.frombuffer"):
        numpy_guards.frombuffer(lie, dtype=np.uint64)
    with pytest.raises(violation_log.Violation, match=r"np\.ndarray"):
        numpy_guards.ndarray((2,), dtype=np.uint64, buffer=lie)
    violation_log.violations.clear()  # this process's log (a child's is its own)


def test_a_buffer_whose_format_holds_objects_is_refused():
    view = memoryview(np.zeros(2, dtype=[("a", "O"), ("b", "u8")]))
    assert "O" in view.format
    assert numpy_guards.holds_objects(view)
    assert not numpy_guards.holds_objects(memoryview(np.zeros(2)))
    assert not numpy_guards.holds_objects(b"\0" * 8)


def test_where_fills_the_outputs_of_a_lying_subclass_with_zeros():
    # x02: np.add(lie, z, out=None, where=m) with a matrix that says "O" kept the garbage
    for _ in range(5):
        junk = np.full((1, 97), 1234567.0, dtype=np.float32) + 1.0
        del junk
    src = np.zeros((1, 1)).view(_SaysObject)
    add = numpy_guards.guarded_ufunc(np.add)
    out = add(src, np.zeros((1, 97), dtype=np.float32), out=None, where=np.zeros((1, 97), bool))
    assert np.asarray(out).tolist() == [[0.0] * 97]


def test_numpy_caches_are_emptied_for_each_namespace():
    from numpy._core import einsumfunc

    numpy_guards.collect_caches()
    np.einsum("ji,jkl->ikl", np.ones((3, 2)), np.ones((3, 2, 2)), optimize=True)
    assert einsumfunc._parse_eq_to_batch_matmul.cache_info().currsize > 0
    start = dict(np.finfo._finfo_cache)
    np.finfo(np.dtype(np.float16, metadata={"box": [0]}))
    numpy_guards.reset_caches()
    assert einsumfunc._parse_eq_to_batch_matmul.cache_info().currsize == 0
    assert np.finfo._finfo_cache == start


# ---------------------------------------------------------------------------------- tobytes


@pytest.mark.parametrize(
    "body",
    [
        # b14: an object array's pointers through tobytes
        'h = np.zeros(1, "O")\nh[0] = np.add\nreturn int(np.frombuffer(h.tobytes(), np.uint64)[0])',
        'return getattr(np.zeros(1, "O"), "to" + "bytes")()',
        'return np.ndarray.tobytes(np.zeros(1, "O"))',
    ],
)
def test_tobytes_is_refused(body):
    src = "import numpy as np\n\ndef f(ref):\n" + textwrap.indent(body, "    ")
    result = run_function(src, "f", {"x": np.zeros(2)})
    assert not result.ok and result.error.kind == "forbidden_call", result
    assert "tobytes() is not allowed" in result.error.message
