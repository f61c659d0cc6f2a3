"""What a pass imports before its first control tick (issue 31): neither filterpy nor scipy.

filterpy's import runs ``filterpy/__init__``, which imports ``filterpy.stats`` and with it
``scipy.stats`` (and scipy's interpolate, spatial, optimize, ndimage): 0.43 s of CPU and 63 MiB of a
0.8 s start-up; ``scipy.linalg`` alone (the EKF's inverse) is 27 MiB of RSS. The estimator uses
filterpy's equations and scipy's 2 x 2 inverse in plain code (``estimate/kalman.py``); filterpy
is the tests' oracle only. This starts ``repeat --sim`` as a user does, with Python's
import log on (``PYTHONPROFILEIMPORTTIME``), and reads what it imported by its first log row.
"""

from __future__ import annotations

import os
import subprocess

from tests.helpers import wait_until
from tests.integration.cli_files import TEACHREPEAT, taught_files


def _data_rows(log) -> int:
    try:
        lines = [ln for ln in log.read_text().splitlines() if ln and not ln.startswith("#")]
    except FileNotFoundError:
        return 0
    return max(0, len(lines) - 1)  # less the column row


def test_a_pass_starts_without_filterpy_or_scipy(tmp_path, shared_dir):
    _, _, path = taught_files(tmp_path, shared_dir)
    log, imports = tmp_path / "run.csv", tmp_path / "imports.txt"
    with open(imports, "w") as err:
        proc = subprocess.Popen([TEACHREPEAT, "repeat", "--sim", "--seed", "1", "--path", str(path), "--log", str(log)],
                                stdout=subprocess.DEVNULL, stderr=err, env=dict(os.environ, PYTHONPROFILEIMPORTTIME="1"))
        try:
            wait_until("the pass's first log row", lambda: _data_rows(log) >= 1, proc)
        finally:
            proc.terminate()  # the pass stops on SIGTERM as on the rover; only its start is looked at
            proc.wait(timeout=60)
    modules = {ln.rsplit("|", 1)[1].strip() for ln in imports.read_text().splitlines() if ln.startswith("import time:")}
    # The log is the one wanted: the estimator and its filter core were imported and are in it.
    assert {"numpy", "teachrepeat.estimate.ekf", "teachrepeat.estimate.kalman"} <= modules
    assert sorted(x for x in modules if x == "filterpy" or x.startswith("filterpy.")) == []
    assert sorted(x for x in modules if x == "scipy" or x.startswith("scipy.")) == []  # scipy.stats, linalg...
