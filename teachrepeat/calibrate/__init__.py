"""Field calibration: the articulation pot, the wheel encoders and the compasses (issue 6, paper §2.3).

Pure fits (:mod:`.pot`, :mod:`.encoders`, :mod:`.compass`) take measured samples
and return results or refuse with a message that says what to do; the flows
(:mod:`.flows`) collect the samples from a person (or, in simulation, a
scripted one); :mod:`.profile_write` puts accepted results into the rover
profile; :mod:`.service` is what the CLI calls.
"""

from __future__ import annotations

from teachrepeat.errors import EXIT_FIT, TeachRepeatError


class FitRefused(TeachRepeatError):
    """A calibration fit that must not be used: the message says why and what to do."""

    exit_code = EXIT_FIT
