"""The path file's reader (``logs.read_columns``, issue 31) against the one it replaces (``logs.read_table``).

``read_sealed_path`` reads a path's numbers as the rows come instead of keeping a string per cell.
Each case here is a path file, intact or damaged the ways files are (an editor's CRLF, a spreadsheet's
byte-order mark, a torn last line, a torn row, a non-number, an empty cell, a comment row, a quoted
cell): the numbers must be ``float()`` of the same cells bit for bit, the labels, the row and skip
counts, the warning, the digest and every error the same as ``read_table`` and ``path_digest`` give.
"""

from __future__ import annotations

import numpy as np
import pytest

from teachrepeat import logs
from teachrepeat.errors import InputFileError
from teachrepeat.pathio import _header_hash, path_digest

NUMERIC = logs.PATH_COLUMNS[:5]

HEADER = ("# teachrepeat path v1\n# utm_zone: 17N\n# spacing_m: 0.1\n"
          "# data_sha256: 0000\ns_m,easting_m,northing_m,heading_rad,curvature_1pm,segment\n")
ROWS = "".join(f"{k / 10!r},{259518.7 + k * 1.7e-3!r},{3484796.99 + k / 10!r},1.5535{k % 7},{(k % 5 - 2) * 1e-4!r},"
               f"{'row-1' if k < 30 else 'turn-1'}\n" for k in range(60))


def _summary(table, digest, warned) -> dict:
    out = {"meta": table.meta, "len": len(table), "skipped": table.skipped_rows, "warned": warned,
           "segment": table.text("segment"), "digest": digest}
    for name in NUMERIC:
        try:
            out[name] = table.floats(name)
        except InputFileError as exc:
            out[name] = str(exc)
    return out


def _old(file):
    """What read_sealed_path read before: read_table, its columns as floats and text, path_digest."""
    warned = []
    table = logs.read_table(file, kind="path", required=logs.PATH_COLUMNS, warn=warned.append)
    return _summary(table, path_digest(table.meta, table.columns, table.rows), warned)


def _new(file):
    warned = []
    table = logs.read_columns(file, "path", logs.PATH_COLUMNS, NUMERIC, digest=_header_hash, warn=warned.append)
    return _summary(table, table.digest, warned)


def _same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        if isinstance(a[k], np.ndarray):
            assert isinstance(b[k], np.ndarray) and a[k].dtype == b[k].dtype == np.float64, k
            assert a[k].tobytes() == b[k].tobytes(), k  # bit for bit, NaN included
        else:
            assert a[k] == b[k], k


CASES = {
    "intact": HEADER + ROWS,
    "crlf": (HEADER + ROWS).replace("\n", "\r\n"),
    "bom": "\ufeff" + HEADER + ROWS,
    "torn_last_line": HEADER + ROWS + "6.0,259518.8,34848",
    "torn_row": HEADER + ROWS.replace("\n", "\n0.05,259518.7\n", 1),
    "non_number": HEADER + ROWS.replace(",1.55353,", ",1.5535x,", 1).replace("\n2.0,", "\n2.o,", 1),
    "empty_cell": HEADER + ROWS.replace(",1.55352,", ",,", 1),
    "comment_and_blank_rows": HEADER + ROWS.replace("\n", "\n# a note\n\n", 2),
    "quoted_cell": HEADER + ROWS.replace(",row-1\n", ',"row-1"\n', 1).replace(",turn-1\n", ',"turn,1"\n', 1),
    "extra_column": HEADER.replace(",segment\n", ",segment,note\n") + ROWS.replace("\n", ",x\n"),
    "form_feed": HEADER + ROWS.replace("\n", "\x0c", 1),
    "no_final_newline_foreign": (HEADER + ROWS).replace("# teachrepeat path v1\n", "")[:-1],
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_path_reader_reads_what_read_table_read(tmp_path, case):
    file = tmp_path / "path.csv"
    file.write_bytes(CASES[case].encode("utf-8"))
    old, new = _old(file), _new(file)
    _same(old, new)
    assert new["len"] > 50  # every case still holds its rows


def test_the_cases_are_what_they_say(tmp_path):
    """The damaged cases do exercise the reader's branches: a skip, a non-number, a NaN, a 2-row digest change."""
    got = {}
    for case in ("torn_last_line", "torn_row", "non_number", "empty_cell", "intact", "quoted_cell"):
        file = tmp_path / f"{case}.csv"
        file.write_bytes(CASES[case].encode("utf-8"))
        got[case] = _new(file)
    assert got["torn_last_line"]["skipped"] == 1 and got["torn_row"]["skipped"] == 1
    assert got["torn_row"]["warned"] == [f"{tmp_path / 'torn_row.csv'}: skipped 1 partial line (what a crash or a "
                                         "power cut leaves); read 60 complete rows"]
    # The first non-number of a column in row order, as read_table's float() raised it.
    assert got["non_number"]["heading_rad"] == (f"{tmp_path / 'non_number.csv'}: column 'heading_rad' holds a "
                                                "non-number (could not convert string to float: '1.5535x')")
    assert got["non_number"]["s_m"].endswith("(could not convert string to float: '2.o')")
    assert np.isnan(got["empty_cell"]["heading_rad"][2]) and got["empty_cell"]["heading_rad"][1] == 1.55351
    assert got["intact"]["s_m"][59] == 5.9 and got["intact"]["segment"][30] == "turn-1"
    assert got["quoted_cell"]["segment"][30] == "turn,1" and got["quoted_cell"]["digest"] != got["intact"]["digest"]


@pytest.mark.parametrize("text, message", [
    ("", "empty file (no column header)"),
    ("# teachrepeat runlog v1\nt_s\n1\n", "this is a runlog file, expected path"),
    ("# teachrepeat path v1\ns_m,easting_m\n1,2\n", "missing column(s) northing_m, heading_rad, curvature_1pm, segment"),
])
def test_bad_files_get_read_tables_errors(tmp_path, text, message):
    file = tmp_path / "bad.csv"
    file.write_text(text)
    for read in (lambda: logs.read_table(file, kind="path", required=logs.PATH_COLUMNS),
                 lambda: logs.read_columns(file, "path", logs.PATH_COLUMNS, NUMERIC, digest=_header_hash)):
        with pytest.raises(InputFileError) as exc:
            read()
        assert str(exc.value) == f"{file}: {message}"
    with pytest.raises(InputFileError, match="no such file"):
        logs.read_columns(tmp_path / "none.csv", "path", logs.PATH_COLUMNS, NUMERIC)
