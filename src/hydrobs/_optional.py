"""Optional packages at the edge: one way to import them.

``pip install hydrobs`` installs the core only (Pinocchio, numpy, scipy, yourdfpy,
example-robot-data). Every other package hydrobs can use belongs to an *extra* of
``pyproject.toml``; the code that needs one imports it through :func:`require`, which raises
a :class:`hydrobs.errors.MissingExtraError` with a one-line message naming the extra::

    hydrobs.viz needs meshcat: pip install 'hydrobs[viz]'

numba (the ``[fast]`` extra) is the exception: without it the laws run uncompiled and
:mod:`hydrobs._jit` warns once (:func:`missing_message` words that warning).

====================  ==============================================================
extra                 packages, and what needs them
====================  ==============================================================
``fast``              numba: compiled laws and plant kernels (:mod:`hydrobs._jit`); cmeel-eigen:
                      the headers of the Pinocchio bridge (:mod:`hydrobs._native`)
``viz``               meshcat: :mod:`hydrobs.viz` (3D playback, HTML export)
``plots``             matplotlib: :mod:`hydrobs.report.figures`, :mod:`hydrobs.sweep.figures`
``notebooks``         Jupyter, matplotlib, meshcat: ``notebooks/``, ``notebook_view``
``dask``              dask.distributed: the ``dask`` executor of :mod:`hydrobs.sweep`
``parquet``           pandas, pyarrow: ``to_dataframe``, ``Store.to_parquet``
====================  ==============================================================
"""

from __future__ import annotations

import importlib
from types import ModuleType

__all__ = ["require", "missing_message", "EXTRAS"]

#: the runtime extras of pyproject.toml (``[all]`` installs every one)
EXTRAS = ("fast", "viz", "plots", "notebooks", "dask", "parquet")


def missing_message(package: str, extra: str, what: str, cause: ImportError | None = None
                    ) -> str:
    """The one-line message for ``what`` (the part of hydrobs) missing ``package``: names the
    extra that installs it, and the module that is really missing when that is another one
    (a package installed without one of its own dependencies)."""
    if extra not in EXTRAS:
        raise ValueError(f"extra = {extra!r}: not one of {', '.join(EXTRAS)}")
    msg = f"{what} needs {package}: pip install 'hydrobs[{extra}]'"
    missing = getattr(cause, "name", None)
    if cause is not None and missing and missing.split(".")[0] != package:
        msg += f" (importing {package} failed: no module named {missing!r})"
    elif cause is not None and not isinstance(cause, ModuleNotFoundError):
        why = (str(cause).splitlines() or [type(cause).__name__])[0]
        msg += f" (importing {package} failed: {why})"
    return msg


def require(module: str, extra: str, what: str) -> ModuleType:
    """Import and return ``module`` (a dotted name, e.g. ``"matplotlib.pyplot"``), which the
    extra ``extra`` installs, for ``what`` (the part of hydrobs that needs it, e.g.
    ``"hydrobs.viz"``).

    Raises
    ------
    hydrobs.errors.MissingExtraError
        (an ``ImportError``) when the module cannot be imported; its one-line message names
        the extra, e.g. ``hydrobs.viz needs meshcat: pip install 'hydrobs[viz]'``.
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        from .errors import MissingExtraError
        package = module.split(".")[0]
        raise MissingExtraError(missing_message(package, extra, what, exc),
                                package=package, extra=extra) from exc
