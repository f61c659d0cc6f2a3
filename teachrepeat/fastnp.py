"""numpy's functions the 50 Hz work calls most, without numpy's ``__array_function__`` dispatch. Pure.

A numpy function such as ``np.dot`` is a dispatcher around its C implementation: on each call it
collects the arguments, looks for an ``__array_function__`` override (no ndarray has one) and then
calls the implementation. On the one- to eleven-element arrays a simulated pass multiplies (~35
products a sensing tick, 155 000 a demo pass) that look-up is a third of the call. Calling the
implementation (``np.dot.__wrapped__``) is the same function on the same arrays: the same BLAS calls,
the same doubles (issue 31; tests/unit/test_fast_paths.py holds it to ``np.dot`` on the filters' shapes).
Where numpy has no such attribute, the dispatched function as it is.
"""

from __future__ import annotations

import types

import numpy as np


def _implementation(dispatched):
    """The C function behind a dispatched numpy function, or the function itself when there is none."""
    inner = getattr(dispatched, "__wrapped__", None)
    return inner if isinstance(inner, types.BuiltinFunctionType) else dispatched


#: ``np.dot`` without its dispatch (module docstring).
dot = _implementation(np.dot)
