#!/usr/bin/env bash
# (tools/golden.sh writes OUT1 and OUT2.)
# golden-diff.sh OUT1 OUT2: differences but for the header lines that change on every run (time written, software,
# corrections, checksums of files with those), the output folder's own name, and (in .out screen captures) the live
# view's lines, which are sampled on the wall clock: only the commands' summary lines are compared there.
A=$(cd "$1" && pwd); B=$(cd "$2" && pwd)
norm() {
  case "$1" in
    *.out) grep -E '^(repeat|record|spline|report|hil)' "$1" | grep -v -E '^repeat: *[0-9.]+ s|^\s' | sed -e "s#$2#OUT#g" ;;
    *.json) sed -e "s#$2#OUT#g" "$1" | grep -v -E 'sha256|written|"path"|"log"|software' ;;
    *) grep -v -E '^# (written_utc|software|source_sha256|data_sha256|path_sha256|continues|corrections|receiver_date_utc)' "$1" | sed -e "s#$2#OUT#g" ;;
  esac
}
for f in $(cd "$A" && ls); do
  if ! diff -q <(norm "$A/$f" "$A") <(norm "$B/$f" "$B") >/dev/null; then echo "DIFFERS: $f"; fi
done
