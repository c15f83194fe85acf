"""Array forms of the scalar laws of :mod:`hydrobs.actuators.laws` (private).

:func:`elementwise` applies a scalar law to broadcast arrays entry by entry (on Python floats,
so every entry is the law's own result), which is how the array API of
:mod:`hydrobs.actuators` calls the laws instead of restating them with numpy.
"""

from __future__ import annotations

import numpy as np


def elementwise(fn, *args, nout: int = 1):
    """``fn`` applied to the broadcast entries of ``args`` (arrays or scalars, as floats).

    Returns a float array of the broadcast shape (``nout`` of them, as a tuple, when ``fn``
    returns ``nout`` values); numpy float scalars when every argument is a scalar."""
    if not args:
        raise TypeError("elementwise(fn, *args) needs at least one argument to map fn over")
    arrays = np.broadcast_arrays(*[np.asarray(a, dtype=float) for a in args])
    shape = arrays[0].shape
    columns = [a.ravel().tolist() for a in arrays]
    results = [fn(*entry) for entry in zip(*columns)]
    if nout == 1:
        out = np.array(results, dtype=float).reshape(shape)
        return out[()] if out.ndim == 0 else out
    outs = []
    for j in range(nout):
        a = np.array([r[j] for r in results], dtype=float).reshape(shape)
        outs.append(a[()] if a.ndim == 0 else a)
    return tuple(outs)


__all__ = ["elementwise"]
