"""What the whole suite shares.

Plain helpers (the CLI runner ``tr``, the numerical Jacobian ``num_jac``,
``read_csv``) are in tests/helpers.py; teaching and repeating on the simulator
through the product's factories is tests/integration/sim_passes.py. This file
makes both importable by name from any test file, whatever pytest's import mode.
"""

from __future__ import annotations

import sys
from pathlib import Path

_HERE = Path(__file__).resolve().parent
for _folder in (_HERE, _HERE / "integration"):
    if str(_folder) not in sys.path:
        sys.path.insert(0, str(_folder))
