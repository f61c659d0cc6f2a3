"""Helpers shared by the test files: the CLI runner, a numerical Jacobian, a CSV reader.

Import them as ``from helpers import tr`` (tests/conftest.py puts this folder on
``sys.path``). Fixtures live in tests/conftest.py.
"""

from __future__ import annotations

import csv
import io
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

#: The installed console script of this virtualenv.
EXE = Path(sys.executable).parent / "teachrepeat"


def tr(args, cwd, timeout: float = 180, columns: int = 120) -> subprocess.CompletedProcess:
    """Run ``teachrepeat *args`` in ``cwd`` as a user would; never a traceback, whatever the exit code.

    ``columns`` sets the terminal width rich lays the output out for.
    """
    assert EXE.exists(), f"{EXE} not found: run `make install`"
    res = subprocess.run([str(EXE), *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=timeout,
                         env=dict(os.environ, COLUMNS=str(columns)))
    assert "Traceback" not in res.stderr and "Traceback" not in res.stdout, res.stderr
    return res


def num_jac(f, x, eps: float = 1e-6) -> np.ndarray:
    """Central differences, column by column: ``J[:, j] = (f(x + e_j h) - f(x - e_j h)) / 2h``, ``h = eps``."""
    x = np.asarray(x, dtype=float)
    f0 = np.atleast_1d(f(x))
    jac = np.zeros((f0.size, x.size))
    for j in range(x.size):
        xp, xm = x.copy(), x.copy()
        xp[j] += eps
        xm[j] -= eps
        jac[:, j] = (np.atleast_1d(f(xp)) - np.atleast_1d(f(xm))) / (2 * eps)
    return jac


def read_csv(file) -> tuple[dict[str, str], list[dict[str, str]]]:
    """``(meta, rows as dicts)`` of a teachrepeat CSV: ``# key: value`` header lines, then a CSV table."""
    meta, body = {}, []
    with open(file, encoding="utf-8") as f:
        for line in f:
            if line.startswith("#"):
                if ":" in line:
                    k, v = line[1:].split(":", 1)
                    meta[k.strip()] = v.strip()
            else:
                body.append(line)
    return meta, list(csv.DictReader(io.StringIO("".join(body))))
