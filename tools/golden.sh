#!/bin/sh
# tools/golden.sh CHECKOUT OUT: the files `make demo` writes and the run logs of seeds 1-3 (sim and --hil),
# made with CHECKOUT's code, into OUT (created; must not exist). Compare two OUTs (two commits' code) with
# tools/golden-diff.sh OUT1 OUT2: no output means every data row is the same, byte for byte.
# The packages are those of $TR's venv (default: this checkout's .venv, made by `make install`).
set -eu
REPO=$(cd "$1" && pwd); OUT=$2
[ ! -e "$OUT" ] || { echo "golden.sh: $OUT exists: give a new folder" >&2; exit 2; }
mkdir -p "$OUT"; OUT=$(cd "$OUT" && pwd)
export PYTHONPATH="$REPO"
TR=${TR:-$(cd "$(dirname "$0")/.." && pwd)/.venv/bin/teachrepeat}
cd "$REPO"
[ -x firmware/build/tr_harness ] || make -C firmware harness >/dev/null 2>&1 || make -C firmware >/dev/null
$TR record --sim --seed 1 --out "$OUT/waypoints.csv"
$TR spline "$OUT/waypoints.csv" --out "$OUT/path.csv"
$TR repeat --sim --seed 1 --path "$OUT/path.csv" --log "$OUT/run.csv" > "$OUT/repeat.out"
$TR report "$OUT/run.csv" --path "$OUT/path.csv" --json "$OUT/report.json" > "$OUT/report.out"
for s in 1 2 3; do
  $TR repeat --sim --seed $s --path "$OUT/path.csv" --log "$OUT/run-sim-$s.csv" > "$OUT/repeat-sim-$s.out"
  $TR repeat --sim --hil --seed $s --path "$OUT/path.csv" --log "$OUT/run-hil-$s.csv" > "$OUT/repeat-hil-$s.out" 2>&1 || echo "hil seed $s exit $?" >> "$OUT/hil-status.txt"
done
echo done > "$OUT/DONE"
