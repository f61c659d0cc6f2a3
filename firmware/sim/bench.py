"""`make -C firmware bench`: measures the firmware targets on the simulated chip.

Run from the repository root (the Makefile does): flash/RAM come from avr-size,
the timings from the built ELF under tr_harness, in simulated time.
"""

from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import trhil  # noqa: E402


def main() -> int:
    ok = True
    size = subprocess.run(["make", "-s", "-C", "firmware", "size"], capture_output=True,
                          text=True, check=True).stdout
    m = re.search(r"\(([\d.]+) %\).*\(([\d.]+) %\)", size)
    flash, ram = float(m.group(1)), float(m.group(2))

    def row(name, value, target, good):
        nonlocal ok
        ok &= good
        print(f"  {name:<44} {value:<22} target {target:<14} {'OK' if good else 'FAIL'}")

    print("teachrepeat_nav on a simulated ATmega2560 (libsimavr), times in simulated ms")
    row("flash use", f"{flash:.2f} %", "< 25 %", flash < 25)
    row("RAM use (static)", f"{ram:.2f} %", "< 50 %", ram < 50)
    t0 = time.monotonic()
    with trhil.Harness(speed=2.0) as h:
        h.boot_and_configure()
        lat, seq = trhil.measure_relay_latency(h)
        row("relay decision after a new target (max)", f"{max(lat):.1f} ms", "<= 20 ms",
            max(lat) <= 20)
        off, tl_ms, seq = trhil.measure_timeout(h, seq)
        row("safe state after the last command", f"{off:.1f} ms (pins)", "<= 600 ms",
            500 <= off <= 600)
        row("  ... as seen in telemetry", f"{tl_ms:.1f} ms", "<= 600 ms", tl_ms <= 600)
        h.command(seq, 10.0)
        seq = h.hold(seq + 1, 10.0, 200)
        with h.cv:
            nr = len(h.events.relays)
        t_stop = h.ctl_time_us("estop 0")
        with h.cv:
            h.cv.wait_for(lambda: len(h.events.relays) > nr, 5)
            t_off = h.events.relays[nr][0]
        es = (t_off - t_stop) / 1000
        row("safe state after e-stop", f"{es:.2f} ms", "at once (<5 ms)", es < 5)
    with trhil.Harness(speed=0) as h:
        h.boot_and_configure()
        r = trhil.measure_telemetry(h, 60.0)
    good = r["rate_hz"] >= 20 and r["max_gap_ms"] <= 25 and r["host_bad"] == 0 and \
        r["count"] >= r["expected"] - 1 and r["tx_dropped"] == 0
    row("telemetry over 60 s simulated", f"{r['rate_hz']:.1f} Hz, {r['count']} msgs",
        ">= 20 Hz", r["rate_hz"] >= 20)
    row("  ... lost sentences (gaps > 25 ms, bad)",
        f"max gap {r['max_gap_ms']} ms, bad {r['host_bad']}", "none", good)
    print(f"  (60 s simulated took {r['wall_s']:.1f} s wall; bench total "
          f"{time.monotonic() - t0:.1f} s)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
