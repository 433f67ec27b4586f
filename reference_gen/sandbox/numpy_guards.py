"""What the program's numpy proxy hands out in place of numpy's own values (worker side).

numpy has entry points a program could use to leave the Python layer of the sandbox or to
read memory an earlier call left behind, which :func:`replacement` swaps for guarded versions:

- **Raw memory of Python objects.** An object array holds pointers; a program that could write
  those bytes (``np.frombuffer(objarr)``, ``np.ndarray(..., buffer=objarr)``) or build an object
  array over bytes of its own (``np.ndarray((1,), dtype="O", buffer=b)``) could forge a pointer
  to any object, the real builtins included. :func:`frombuffer` and :class:`ndarray` refuse a
  dtype that holds objects and a buffer whose memory holds objects. The policy refuses the
  other routes (``.data``, ``np.ScalarType`` with ``memoryview`` in it, ``np.recarray``,
  setting ``.strides``, ``x.resize``); numpy itself refuses ``view`` / ``getfield`` /
  ``dtype =`` changes of arrays of references.
- **Uninitialised memory** (whatever an earlier call of a serving child left there):
  ``np.empty`` / ``np.empty_like`` become ``np.zeros`` / ``np.zeros_like``, ``np.ndarray(shape)``
  is zero-filled, ``np.pad(..., mode="empty")`` pads with zeros, and every ufunc is a
  :class:`Ufunc` whose ``where=`` leaves zeros (not garbage) in the outputs it allocated;
  :func:`install_method_guards` does the same for ``x.clip(..., where=...)``.
- **Shared mutable values**: :func:`frozen` copies (see :mod:`.restricted`), and numpy's
  own caches are emptied before each namespace (:func:`reset_caches`).
- **Subclasses** of numpy's array and scalar types are refused (:func:`numpy_base`), and the
  guards read an array's dtype through numpy's own descriptor (:func:`real_dtype`).

Imports the standard library and numpy only: the worker loads it by its path.
"""

from __future__ import annotations

import functools
import sys
import types
from typing import Any

import numpy

from . import violation_log

shared_arrays: set[int] = set()
"""Ids of the read-only arrays every namespace shares (numpy's polynomial defaults): their
``shape`` / ``dtype`` cannot be reassigned either (``restricted.ATTRIBUTE_GUARD``)."""

_IMMUTABLE_TYPE = 1 << 8
"""``Py_TPFLAGS_IMMUTABLETYPE``: a builtin or extension type, whose attributes are fixed."""


def frozen(value: Any) -> Any:
    """``value`` as every namespace may share it: a dict, list or set as its immutable copy, an
    array as a read-only copy (one that cannot be made writable again), a class with its
    array attributes so frozen; anything else as it is."""
    if isinstance(value, dict):
        return types.MappingProxyType(dict(value))
    if isinstance(value, list):
        return tuple(value)
    if isinstance(value, set):
        return frozenset(value)
    if _numeric_array(value):
        return _read_only(value)
    if isinstance(value, type) and not value.__flags__ & _IMMUTABLE_TYPE:
        for key, attr in list(vars(value).items()):
            if _numeric_array(attr) and id(attr) not in shared_arrays:
                setattr(value, key, _read_only(attr))
    return value


def _numeric_array(value: Any) -> bool:
    return isinstance(value, numpy.ndarray) and not real_dtype(value).hasobject


def _read_only(a: numpy.ndarray) -> numpy.ndarray:
    """A copy of ``a`` over immutable bytes: ``setflags(write=True)`` cannot undo it."""
    if id(a) in shared_arrays:
        return a
    out = numpy.frombuffer(a.tobytes(), dtype=a.dtype).reshape(a.shape)
    shared_arrays.add(id(out))
    return out


# ----------------------------------------------------------- raw memory of Python objects


_NDARRAY_DTYPE = numpy.ndarray.__dict__["dtype"]
_GENERIC_DTYPE = numpy.generic.__dict__["dtype"]
ARRAY_TYPES = (numpy.ndarray, numpy.generic)
"""numpy's array and scalar types: a program may not subclass them (:func:`numpy_base`)."""


def real_dtype(value: Any) -> numpy.dtype | None:
    """The dtype numpy itself holds for array or numpy scalar ``value`` (``None`` for anything
    else), read through numpy's own descriptor: never ``value.dtype``, which a subclass could
    answer for."""
    cls = type(value)
    if issubclass(cls, numpy.ndarray):
        return _NDARRAY_DTYPE.__get__(value, cls)
    if issubclass(cls, numpy.generic):
        return _GENERIC_DTYPE.__get__(value, cls)
    return None


def numpy_base(cls: type) -> type | None:
    """The numpy array or scalar type among ``cls``'s bases (its MRO), or ``None``.

    A program's subclass of ``np.ndarray``, ``np.matrix``, ``np.float64`` ... could answer
    ``dtype``, ``shape`` or ``reshape`` for numpy's own Python code (and for these guards):
    with a ``dtype`` that says ``uint8`` over an object array, ``np.frombuffer`` would hand
    out the array's pointers as writable integers."""
    for k in type.__getattribute__(cls, "__mro__"):
        if k in ARRAY_TYPES:
            return k
    return None


def holds_objects(source: Any) -> bool:
    """Whether the memory ``source`` exports holds references to Python objects: an array or
    numpy scalar whose (real) dtype has objects, or a buffer of such an exporter or one whose
    format has objects in it."""
    dtype = real_dtype(source)
    if dtype is not None and dtype.hasobject:
        return True
    try:
        view = memoryview(source)
    except (TypeError, ValueError, BufferError):
        return False  # numpy cannot take a buffer from it either
    with view:
        owner = real_dtype(view.obj)
        return "O" in view.format or (owner is not None and owner.hasobject)


def _check_buffer(buffer: Any, dtype: numpy.dtype, call: str) -> None:
    """Refuse ``call`` over ``buffer`` when either side holds Python objects."""
    if dtype.hasobject:
        raise violation_log.violation(
            "forbidden_call",
            f"{call} with a dtype that holds Python objects ({dtype}) over a buffer is not "
            "allowed: the buffer's bytes would be taken for object pointers; build object "
            "arrays from values (np.array(values, dtype=object))",
        )
    if holds_objects(buffer):
        raise violation_log.violation(
            "forbidden_call",
            f"{call} over the memory of an array of Python objects is not allowed: its bytes "
            "are object pointers; convert values instead (x.astype(float))",
        )


def frombuffer(
    buffer: Any, dtype: Any = float, count: Any = -1, offset: Any = 0, **kwargs: Any
) -> numpy.ndarray:
    """``np.frombuffer``, refused over the memory of Python objects (:func:`holds_objects`)
    and for a dtype that holds objects."""
    _check_buffer(buffer, numpy.dtype(dtype), "np.frombuffer()")
    return numpy.frombuffer(buffer, dtype, count, offset, **kwargs)


def _new_array(
    cls: type,
    shape: Any,
    dtype: Any = float,
    buffer: Any = None,
    offset: Any = 0,
    strides: Any = None,
    order: Any = None,
) -> numpy.ndarray:
    """``ndarray.__new__(cls, ...)``: over ``buffer`` only when neither side holds objects,
    and zero-filled when it allocates (numpy leaves that memory uninitialised)."""
    dt = numpy.dtype(dtype)
    if buffer is not None:
        _check_buffer(buffer, dt, "np.ndarray(..., buffer=...)")
    out = numpy.ndarray.__new__(cls, shape, dt, buffer, offset, strides, order)
    if buffer is None and not dt.hasobject:  # object arrays start as None
        numpy.copyto(out, numpy.zeros((), dt))
    return out


class _NdarrayType(type):
    """The metaclass of the program's ``np.ndarray`` (:class:`ndarray`): every array is an
    instance of it, and calling it goes through :func:`_new_array` (a program may not subclass
    it: :func:`numpy_base`)."""

    def __instancecheck__(cls, obj: Any) -> bool:
        return type.__instancecheck__(numpy.ndarray if cls is ndarray else cls, obj)

    def __subclasscheck__(cls, sub: Any) -> bool:
        return type.__subclasscheck__(numpy.ndarray if cls is ndarray else cls, sub)

    def __call__(cls, *args: Any, **kwargs: Any) -> Any:
        return _new_array(numpy.ndarray if cls is ndarray else cls, *args, **kwargs)


class ndarray(numpy.ndarray, metaclass=_NdarrayType):
    """``np.ndarray`` as the program sees it: ``isinstance`` / annotations as numpy's, the
    constructor guarded (:func:`_new_array`)."""

    __slots__ = ()


def pad(array: Any, pad_width: Any, mode: Any = "constant", **kwargs: Any) -> numpy.ndarray:
    """``np.pad``; ``mode="empty"`` (uninitialised padding) pads with zeros."""
    if isinstance(mode, str) and str(mode) == "empty":
        mode = "constant"
    return numpy.pad(array, pad_width, mode, **kwargs)


# ----------------------------------------------------------------------- ufuncs and where=


def _unset_outputs(nin: int, nout: int, args: tuple, kwargs: dict[str, Any]) -> list[int]:
    """Indices of the outputs a ufunc call allocates itself (no array given for them)."""
    outs: Any = kwargs["out"] if "out" in kwargs else args[nin:]
    if not isinstance(outs, tuple):
        outs = (outs,)
    given = [o is not None and o is not Ellipsis for o in outs]
    return [i for i in range(nout) if i >= len(given) or not given[i]]


def _fill_unwritten(result: Any, nin: int, nout: int, args: tuple, kwargs: dict) -> Any:
    """``result`` of a ufunc call with ``where=``, with zeros where the condition is False in
    the outputs the call allocated (numpy leaves those entries uninitialised)."""
    where = kwargs["where"]
    if where is True:
        return result
    unset = _unset_outputs(nin, nout, args, kwargs)
    if not unset:
        return result
    masked = numpy.logical_not(where)
    results = list(result) if nout > 1 else [result]
    for i in unset:
        r = results[i]
        dtype = real_dtype(r)
        if dtype is None or dtype.hasobject:  # object outputs start as None, not garbage
            continue
        if isinstance(r, numpy.ndarray):
            numpy.copyto(r, numpy.zeros((), dtype), where=masked)
        elif numpy.all(masked):
            results[i] = numpy.zeros((), dtype)[()]
    return tuple(results) if nout > 1 else results[0]


class Ufunc:
    """A numpy ufunc as the program sees it: the same calls, methods and attributes, but a
    ``where=`` leaves zeros in the entries it skips of the outputs the call allocated."""

    __slots__ = ("_ufunc",)

    def __init__(self, ufunc: numpy.ufunc) -> None:
        self._ufunc = ufunc

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        result = self._ufunc(*args, **kwargs)
        if "where" in kwargs:
            result = _fill_unwritten(result, self._ufunc.nin, self._ufunc.nout, args, kwargs)
        return result

    def outer(self, *args: Any, **kwargs: Any) -> Any:
        """``ufunc.outer``, guarded as the call is."""
        result = self._ufunc.outer(*args, **kwargs)
        if "where" in kwargs:
            result = _fill_unwritten(result, 2, self._ufunc.nout, args, kwargs)
        return result

    def __getattr__(self, name: str) -> Any:
        return getattr(self._ufunc, name)

    def __repr__(self) -> str:
        return repr(self._ufunc)


_UFUNCS: dict[int, Ufunc] = {}


def guarded_ufunc(ufunc: numpy.ufunc) -> Ufunc:
    """The one :class:`Ufunc` of ``ufunc`` (so that ``np.abs is np.absolute`` still holds)."""
    guarded = _UFUNCS.get(id(ufunc))
    if guarded is None:
        guarded = _UFUNCS[id(ufunc)] = Ufunc(ufunc)
    return guarded


class _GuardedUmath:
    """``numpy._core.umath`` as ``numpy._core._methods`` sees it once guarded: its ufuncs as
    :class:`Ufunc` s."""

    def __init__(self, umath: Any) -> None:
        self._umath = umath

    def __getattr__(self, name: str) -> Any:
        value = getattr(self._umath, name)
        return guarded_ufunc(value) if isinstance(value, numpy.ufunc) else value


def install_method_guards() -> None:
    """Guard the ufuncs numpy's array methods call from Python (``x.clip(..., where=m)`` ends
    in ``numpy._core._methods``, which hands its ``where=`` on): worker side, once."""
    try:
        from numpy._core import _methods
    except ImportError:  # another numpy layout: the static rules still refuse where= alone
        return
    if not isinstance(_methods.um, _GuardedUmath):
        _methods.um = _GuardedUmath(_methods.um)


# ------------------------------------------------------------- numpy's process-wide caches

_lru_caches: list[Any] = []
_dict_caches: list[tuple[dict, dict]] = []  # (numpy's cache, what it held at start)


def collect_caches() -> None:
    """Find numpy's process-wide caches (``functools.lru_cache`` functions and methods, class
    ``*_cache`` dicts such as ``finfo._finfo_cache``) in the numpy modules loaded now: worker
    side, once, after numpy's lazy modules are loaded. See :func:`reset_caches`."""
    _lru_caches.clear()
    _dict_caches.clear()
    seen: set[int] = set()
    for name, module in list(sys.modules.items()):
        if name != "numpy" and not name.startswith("numpy."):
            continue
        for value in list(vars(module).values()):
            _collect(value, seen)
            if isinstance(value, type) and str(value.__module__).startswith("numpy"):
                for key, attr in list(vars(value).items()):
                    _collect(getattr(attr, "__func__", attr), seen)
                    if type(attr) is dict and key.endswith("_cache") and id(attr) not in seen:
                        seen.add(id(attr))
                        _dict_caches.append((attr, dict(attr)))


def _collect(value: Any, seen: set[int]) -> None:
    if isinstance(value, functools._lru_cache_wrapper) and id(value) not in seen:
        seen.add(id(value))
        _lru_caches.append(value)


def reset_caches() -> None:
    """Bring numpy's process-wide caches back to what they held at start (before each
    namespace of a serving child): ``np.einsum(..., optimize=...)`` caches the objects of its
    operands' shapes and ``np.finfo`` the dtypes it was given, which would carry state from one
    call to the next."""
    for cache in _lru_caches:
        cache.cache_clear()
    for cache, start in _dict_caches:
        if len(cache) != len(start) or any(cache.get(k) is not v for k, v in start.items()):
            cache.clear()
            cache.update(start)


_REPLACED: dict[str, Any] = {
    "empty": numpy.zeros,
    "empty_like": numpy.zeros_like,
    "frombuffer": frombuffer,
    "ndarray": ndarray,
    "pad": pad,
}
"""numpy names (relative to numpy) the program gets guarded versions of."""


def replacement(rel: str, value: Any) -> Any:
    """What the program's numpy proxy holds for ``numpy.<rel>`` (``value``): its guarded
    version, or :func:`frozen` ``value``."""
    if rel in _REPLACED:
        return _REPLACED[rel]
    if isinstance(value, numpy.ufunc):
        return guarded_ufunc(value)
    return frozen(value)
