"""The HIL rows of ``make faults`` that a regression would break: the real ELF on the simulated chip.

A broken pot wire and a 10 ms e-stop press must reach the safe state, read from
the chip's pins, within 50 ms, and the rover must come to rest within 0.5 m of
the path (issue 10's bar for firmware-detected faults).
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

from teachrepeat.profile import load_profile

# firmware/sim (on sys.path for trhil) has a bench.py of its own: load the project's bench/faults.py by path.
_ROOT = Path(__file__).resolve().parents[2]
if "bench" not in sys.modules or not hasattr(sys.modules["bench"], "__path__"):
    _pkg = importlib.util.spec_from_file_location("bench", _ROOT / "bench" / "__init__.py",
                                                  submodule_search_locations=[str(_ROOT / "bench")])
    sys.modules["bench"] = importlib.util.module_from_spec(_pkg)
    _pkg.loader.exec_module(sys.modules["bench"])
faults = importlib.import_module("bench.faults")


@pytest.fixture(scope="module")
def field(tmp_path_factory, firmware_built):
    work = tmp_path_factory.mktemp("hil-faults")
    profile = load_profile()
    return profile, work, faults.teach(profile, work)


CASES = {c.name: c for c in faults.HIL_CASES}


@pytest.mark.parametrize("name", ["pot stuck at ADC 0 (wiper broken)", "e-stop pressed 10 ms"])
def test_firmware_fault_is_safe_within_50_ms_on_the_real_elf(field, name):
    profile, work, path = field
    row = faults.run_case(profile, path, CASES[name], work)
    assert row.kind == "hil" and not row.error, row.error
    assert not row.completed, row.stop_reason
    assert row.safe_after_ms <= 50.0
    assert row.at_rest and row.cross_track_at_rest_m <= 0.5
