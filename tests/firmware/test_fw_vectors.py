"""The link protocol is one table on each side, and both codecs agree on the
shared vectors (firmware/protocol/vectors.txt)."""

from __future__ import annotations

import subprocess

from teachrepeat.devices import link

from .conftest import FIRMWARE, ROOT

VECTORS = FIRMWARE / "protocol" / "vectors.txt"
TOOL = FIRMWARE / "build" / "host" / "vectors_tool"


def _unescape(s: str) -> bytes:
    out, i = bytearray(), 0
    while i < len(s):
        if s.startswith("\\\\", i):
            out += b"\\"
            i += 2
        elif s.startswith("\\x", i) and i + 3 < len(s) + 0:
            out.append(int(s[i + 2:i + 4], 16))
            i += 4
        else:
            out += s[i].encode("latin-1")
            i += 1
    return bytes(out)


def _vectors():
    for n, line in enumerate(VECTORS.read_text().splitlines(), start=1):
        if not line or line.startswith("#"):
            continue
        kind, rest = line.split("|", 1)
        yield n, kind, rest


def _canonical(name: str, values) -> str:
    return ",".join(link._format(f, v) for f, v in zip(link.MESSAGES[name], values))


def test_cpp_table_is_the_python_table():
    out = subprocess.run([str(TOOL), "--table"], capture_output=True, text=True, check=True).stdout
    cpp = [tuple(line.split()) for line in out.splitlines()]
    py = [(name, f.name, str(f.decimals), str(int(f.unsigned))) for name, fields in link.MESSAGES.items()
          for f in fields]
    assert cpp == py


def test_vectors_python_side():
    n_e = n_d = 0
    for n, kind, rest in _vectors():
        if kind == "E":
            name, values, sentence = rest.split("|")
            fields = link.MESSAGES[name]
            vals = [int(t) if f.decimals < 0 else float(t) for f, t in zip(fields, values.split(","))]
            msg = link.Messages[name](*vals)
            assert link.encode(msg) == sentence.encode() + b"\r\n", f"line {n}"
            dec = link.decode(sentence.encode() + b"\r\n")
            assert type(dec).__name__ == name
            # decoded values are the inputs rounded to the field's decimals
            assert _canonical(name, dec) == _canonical(name, vals), f"line {n}"
            n_e += 1
        else:
            reason, text = rest.split("|", 1)
            try:
                link.decode(_unescape(text) + b"\r\n")
            except link.LinkDecodeError:
                n_d += 1
            else:
                raise AssertionError(f"line {n}: Python accepted a bad vector ({reason})")
    assert n_e >= 25 and n_d >= 30


def test_vectors_cpp_matches_python():
    out = subprocess.run([str(TOOL), "--dump", str(VECTORS)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    cpp = {int(line.split(" ", 1)[0]): line.split(" ", 1)[1] for line in out.stdout.splitlines()}
    for n, kind, rest in _vectors():
        if kind == "E":
            name, values, sentence = rest.split("|")
            dec = link.decode(sentence.encode())
            py = f"ENC {link.encode(dec).decode().rstrip()}|DEC {_canonical(name, dec)}"
            assert cpp[n] == py, f"line {n}: C++ {cpp[n]!r} vs Python {py!r}"
            assert cpp[n].split("|")[0] == "ENC " + sentence
        else:
            assert cpp[n].startswith("REJECT"), f"line {n}: C++ {cpp[n]!r}"


def test_host_unit_tests_under_sanitizers():
    r = subprocess.run(["make", "-s", "-C", "firmware", "host-test"], cwd=ROOT,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "0 failed" in r.stdout
