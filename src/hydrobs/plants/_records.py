"""Named records in the two forms a kernel takes (private).

A plant's parameters are one tree of ``typing.NamedTuple`` records (floats, bools, nested
records, tuples of floats or of records; a tuple of records of one type packs as an array of
records, indexable at run time, one of records of different types as a record whose entries
a kernel reads by constant index). The uncompiled kernel (``py_func``)
reads that tree as it is. The compiled kernel reads the same tree *packed* into a one-element
numpy structured array with the same field names (:func:`pack`): numba unboxes an array in
constant time, where a tree of tuples costs about a microsecond per call, and the kernel's
``P[0].cyl[i].A1`` reads the same number from either form (``P`` the array, or the 1-tuple
``(tree,)``).

:func:`record_dtype` gives the structured dtype of a tree; :func:`views` gives, for a packed
output record, a tree of NamedTuples of numpy views into it (so the uncompiled kernel writes
into the very memory the compiled one writes); :func:`fixed_tuple` turns a field of n floats
into a tuple of n floats in either form (compiled: n from the field's type).
"""

from __future__ import annotations

import numpy as np

from .._jit import jit_enabled


def _is_record(v) -> bool:
    return isinstance(v, tuple) and hasattr(v, "_fields")


def _field_dtype(name: str, v):
    if _is_record(v):
        return (name, record_dtype(v))
    if isinstance(v, tuple):
        if not v:
            raise ValueError(f"field {name!r}: an empty tuple has no dtype")
        first = v[0]
        if _is_record(first):
            if not all(_is_record(e) for e in v):
                raise ValueError(f"field {name!r}: a tuple mixes records and numbers")
            dts = [record_dtype(e) for e in v]
            if all(dt == dts[0] for dt in dts):
                return (name, dts[0], (len(v),))
            # records of different types: a nested record, its entries read by constant index
            return (name, np.dtype([(f"f{i}", dt) for i, dt in enumerate(dts)]))
        return (name, _scalar_dtype(first), (len(v),))
    return (name, _scalar_dtype(v))


def _scalar_dtype(v):
    if isinstance(v, (bool, np.bool_)):
        return np.bool_
    return np.float64


def record_dtype(rec) -> np.dtype:
    """The structured dtype of a NamedTuple tree (bools as bool, numbers as float64)."""
    return np.dtype([_field_dtype(name, getattr(rec, name)) for name in rec._fields])


def _fill(dst, rec) -> None:
    for name in rec._fields:
        v = getattr(rec, name)
        if _is_record(v):
            _fill(dst[name], v)
        elif isinstance(v, tuple):
            fdt = dst.dtype.fields[name][0]
            nested = fdt.shape == () and fdt.names is not None     # records of several types
            for i, e in enumerate(v):
                if nested:
                    _fill(dst[name][f"f{i}"], e)
                elif _is_record(e):
                    _fill(dst[name][..., i], e)
                else:
                    dst[name][..., i] = e
        else:
            dst[name] = v


def pack(rec) -> np.ndarray:
    """The NamedTuple tree ``rec`` as a one-element structured array (a copy)."""
    out = np.zeros(1, record_dtype(rec))
    _fill(out, rec)
    return out


def fill(dst: np.ndarray, rec) -> None:
    """Write the NamedTuple tree ``rec`` into the one-element structured array ``dst`` (of
    dtype :func:`record_dtype` of it, or a field of such an array)."""
    if dst.dtype != record_dtype(rec):
        raise ValueError("the array's dtype is not the record's")
    _fill(dst, rec)


def views(arr: np.ndarray, cls, nested: dict | None = None):
    """For a one-element structured array ``arr`` whose fields are the fields of the
    NamedTuple class ``cls`` (subarray fields, or nested records whose NamedTuple classes
    ``nested`` maps the field names to), a ``cls`` of numpy views into ``arr[0]``."""
    nested = nested or {}
    return cls(*[views(arr[name], nested[name]) if name in nested else arr[name][0]
                 for name in cls._fields])


def fixed_tuple(a) -> tuple:
    """The entries of a one-dimensional field of a record as a tuple of floats (in a compiled
    kernel the field's length is part of its type, so the tuple's is too)."""
    return tuple(a.tolist())


if jit_enabled():
    from numba import types
    from numba.extending import overload
    from numba.np.unsafe.ndarray import to_fixed_tuple

    @overload(fixed_tuple)
    def _fixed_tuple(a):
        if isinstance(a, types.NestedArray) and len(a.shape) == 1:
            n = a.shape[0]

            def impl(a):
                return to_fixed_tuple(a, n)
            return impl
        return None


__all__ = ["record_dtype", "pack", "fill", "views", "fixed_tuple"]
