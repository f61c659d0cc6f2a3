"""The simulated pass's shortcuts give what the long way gives, to the bit and the byte (issue 31).

Each shortcut has a long way it must agree with: the simulated firmware's pot average with
numpy's ``clip(round(...)).mean()``; the link encoder's one-format path with its field-by-field
path; the link decoder's narrow match with the full grammar's match and ``_parse``. Random and
edge values, compared with ``repr`` (so -0.0 and 0.0, 1 and 1.0 differ).
"""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from teachrepeat import fastnp
from teachrepeat.devices import link
from teachrepeat.sim.firmware import SimFirmware


def _numpy_pot_average(rng: np.random.Generator, ideal: float, noise: float, n: int) -> float:
    """The firmware model's average as it was written: numpy on the 20 samples."""
    return float(np.clip(np.round(ideal + noise * rng.standard_normal(n)), 0, 1023).mean())


@pytest.mark.parametrize("noise", [0.0, 0.3, 1.5, 40.0])
def test_pot_average_is_numpys(noise):
    ideals = [0.0, -0.0, 0.2, -0.2, 0.5, 1.5, 2.5, 511.5, 1022.5, 1023.0, 1023.4, 1023.6, 1100.0, -40.0,
              np.float64(517.25), math.inf, -math.inf, math.nan] + [random.Random(3).uniform(-30, 1060) for _ in range(200)]
    fw = SimFirmware(20.0, lambda a: 0.0, lambda t: (0, 0), np.random.default_rng(5), 20, noise)
    oracle = np.random.default_rng(5)
    for ideal in ideals:
        assert repr(fw._pot_average(ideal)) == repr(_numpy_pot_average(oracle, ideal, noise, 20)), ideal


def _random_value(rng: random.Random, f: link.Field):
    if f.decimals < 0:
        edges = [0, 1, 2**31 - 1, 2**32 - 1] if f.unsigned else [0, -1, 2**31 - 1, -2**31, 2**31, -2**31 - 1]
        return rng.choice(edges + [rng.randint(-10**6, 10**6), True, 3.0, np.int64(7)])
    d = f.decimals
    return rng.choice([0.0, -0.0, -1e-12, -0.5 * 10**-d, -0.49 * 10**-d, -0.51 * 10**-d, 0.5 * 10**-d,
                       rng.uniform(-1, 1), rng.uniform(-1e3, 1e3), link._SAFE_ABS[d], -link._SAFE_ABS[d],
                       link._SAFE_ABS[d] * 0.999999, math.nan, math.inf, 2, np.float64(-0.0001)])


def test_encode_is_the_field_by_field_encoding():
    rng = random.Random(31)
    for name, fields in link.MESSAGES.items():
        for _ in range(3000):
            msg = link.Messages[name](*(_random_value(rng, f) for f in fields))
            try:
                slow = link._encode_fields(name, msg)
            except ValueError as exc:
                slow = f"ValueError: {exc}"
            try:
                fast = link.encode(msg)
            except ValueError as exc:
                fast = f"ValueError: {exc}"
            assert fast == slow, msg


def test_encode_writes_no_negative_zero():
    assert link.encode(link.Command(3, -0.001, -0.0, -0.04, 1)) == link._encode_fields(
        "PTRCM", link.Command(3, -0.001, -0.0, -0.04, 1))
    assert b"$PTRCM,3,0.00,0.0,0.0,1*" in link.encode(link.Command(3, -0.001, -0.0, -0.04, 1))


_TEXTS = [b"0", b"-0", b"-0.0", b"-0.00", b"0.00", b"1", b"-1", b"00", b"1.", b".5", b"+5", b"999999999", b"1000000000",
          b"-999999999", b"2147483647", b"2147483648", b"-2147483648", b"-2147483649", b"4294967295", b"4294967296",
          b"12.3", b"-12.34", b"0.001", b"-0.001", b"9999999.99", b"10737418.23", b"10737418.24", b"-10737418.24",
          b"-10737418.25", b"123456.7", b"1234567.1", b"12345678.1", b"-0.05", b"-0.10", b"-0.0001", b"1e5", b""]


def _decoded(line: bytes, fast: bool) -> str:
    saved = link._FAST
    if not fast:
        link._FAST = {}
    try:
        return repr(link.decode(line))
    except link.LinkDecodeError as exc:
        return f"{exc.code}: {exc}"
    finally:
        link._FAST = saved


def test_decode_narrow_match_is_the_full_grammar():
    rng = random.Random(32)
    matched = 0
    for name, fields in link.MESSAGES.items():
        for _ in range(3000):
            texts = []
            for f in fields:
                if rng.random() < 0.1:
                    texts.append(rng.choice(_TEXTS))
                elif f.decimals < 0:
                    texts.append(str(rng.randint(0 if f.unsigned else -10**rng.randint(0, 10), 10**rng.randint(0, 10))).encode())
                else:
                    texts.append(b"%.*f" % (rng.randint(0, f.decimals), rng.uniform(-10, 10) * 10**rng.randint(-3, 8)))
            body = b",".join([name.encode()] + texts)
            line = b"$" + body + b"*%04X\r\n" % link.crc16(body)
            assert _decoded(line, True) == _decoded(line, False), line
            matched += link._FAST[name.encode()][0].match(body, len(name) + 1) is not None
    assert matched > 3000  # the narrow match was taken often enough to be compared


def test_valve_window_lowest_is_the_generator_over_the_samples():
    from teachrepeat.control.safety import _ValveWindow

    rng = random.Random(33)
    for ordered in (True, False):
        w, samples = _ValveWindow(), []
        t = 0.0
        for _ in range(3000):
            t = t + rng.choice([0.02, 0.02, 0.0, 0.04]) if ordered else rng.uniform(0, 60)
            a = rng.choice([rng.uniform(-40, 40), 0.0, -0.0, 12.5])
            w.append(t, a)
            samples.append((t, a))
            w.drop_before(t - 1.0 - 1e-9)
            while samples[0][0] < t - 1.0 - 1e-9:
                samples.pop(0)
            assert list(w.times) == [s[0] for s in samples]
            for side in (1, -1):
                since = t - rng.uniform(0.0, 1.2) if rng.random() < 0.9 else t
                expected = min(side * v for s, v in samples if s >= since) if any(s >= since for s, _ in samples) else None
                got = w.lowest(side, since) if expected is not None else None
                assert repr(got) == repr(expected)
        assert w.ordered is ordered


def test_the_world_makes_the_truth_for_every_step_a_wrapped_tick_sees():
    """The world asks the firmware's ``needs_truth`` alone: the simulated firmware's own is given no pose
    on the steps it does not read one; a tick wrapped on the instance that reads the pose at every step
    (bench/faults.py's recorder) says so by ``needs_truth``, and gets one at every step."""
    from teachrepeat.geo import UtmZone
    from teachrepeat.profile import load_profile
    from teachrepeat.sim.world import SimWorld

    world = SimWorld(load_profile(), 1, (0.0, 0.0, 0.0), UtmZone(17, "N"))
    fw, seen = world.firmware, []
    own = fw.tick
    fw.tick = lambda t, pose: (seen.append(pose), own(t, pose))[1]
    world.advance_to(0.5)  # wrapped, the firmware's own needs_truth: a pose only where its loop is due
    assert len(seen) == 100 and 0 < sum(p is not None for p in seen) < 100
    seen.clear()
    fw.needs_truth = lambda t: True  # what the recorder sets
    world.advance_to(1.0)
    assert len(seen) == 100 and all(p is not None for p in seen)


def _with_zeros(rng: np.random.Generator, shape) -> np.ndarray:
    """Random doubles over ten decades, with a fifth of them 0.0 and a sixth -0.0 (the signs a zero can take)."""
    a = rng.standard_normal(shape) * 10.0 ** rng.integers(-8, 3, shape)
    u = rng.random(shape)
    a[u < 0.2] = 0.0
    a[u > 0.83] = -0.0
    return a


def test_np_dot_is_matmul_to_the_bit_on_the_filters_shapes():
    """The filters call ``np.dot`` where they wrote ``@`` (less dispatch): the same BLAS call, the same doubles, on
    every shape they multiply (11 x 11 state, 7 x 7 parameters, 4 x 4 tilt with its 3 x 4 H, rows and columns), and
    the simulator's 3 x 3 rotations."""
    rng = np.random.default_rng(41)
    for _ in range(300):
        for n in (11, 7, 4, 3):
            A, B = _with_zeros(rng, (n, n)), _with_zeros(rng, (n, n))
            h, H3, v = _with_zeros(rng, (1, n)), _with_zeros(rng, (3, n)), _with_zeros(rng, n)
            K3 = np.dot(A, H3.T)
            for a, b in ((A, B), (A, B.T), (h, A), (A, h.T), (np.dot(h, A), h.T), (A, v), (H3, A), (A, H3.T),
                         (np.dot(H3, A), H3.T), (K3, _with_zeros(rng, (3, 3))), (K3, v[:3]), (K3, H3), (A, A.T)):
                assert np.dot(a, b).tobytes() == (a @ b).tobytes()
                assert fastnp.dot(a, b).tobytes() == (a @ b).tobytes()


def test_fastnp_dot_is_np_dots_own_implementation():
    """``fastnp.dot`` is the C function ``np.dot`` dispatches to (not a look-alike), and works on a scalar too."""
    assert fastnp.dot is getattr(np.dot, "__wrapped__", np.dot)
    assert fastnp.dot is not np.dot  # on this numpy (2.x) the dispatch is really skipped
    assert fastnp.dot(np.array([[1.0, 2.0]]), np.array([[3.0], [4.0]])).tolist() == [[11.0]]


def test_one_draw_of_normals_is_the_scalar_draws_in_order():
    """``SimWorld._emit_imus`` takes its 7 normals an IMU in one draw: a Generator's array of normals is the
    values its scalar and size-3 draws give, one after another, to the bit."""
    whole, parts = np.random.default_rng(12), np.random.default_rng(12)
    for _ in range(3000):
        one = whole.standard_normal(14).tolist()
        split = []
        for _imu in range(2):
            split += parts.standard_normal(3).tolist() + parts.standard_normal(3).tolist() + [parts.standard_normal()]
        assert [v.hex() for v in one] == [v.hex() for v in split]


def test_the_parameter_filters_predict_is_kf_predict_with_the_identity_to_the_bit():
    """``ParamFilter.predict_to`` adds ``Q`` to ``P`` and 0.0 to ``x`` instead of multiplying by ``F = I``
    (:func:`~teachrepeat.estimate.kalman.kf_predict`): the same doubles, zeros' signs included."""
    from teachrepeat.estimate.kalman import kf_predict
    from teachrepeat.estimate.params import ParamFilter, ParamPriors

    rng = np.random.default_rng(43)
    pf = ParamFilter(ParamPriors(n_imu=2))
    eye = np.eye(pf.dim)
    pf.predict_to(0.0)
    t = 0.0
    for _ in range(3000):
        x, P = _with_zeros(rng, pf.dim), _with_zeros(rng, (pf.dim, pf.dim))
        pf.kf.x, pf.kf.P = x, P
        dt = float(rng.uniform(0.001, 0.5))
        x1, P1 = kf_predict(x, P, eye, np.diag(pf._q * ((t + dt) - t)))
        t += dt
        pf.predict_to(t)
        assert pf.kf.x.tobytes() == x1.tobytes() and pf.P.tobytes() == P1.tobytes()


def test_csv_writer_rows_are_the_csv_modules_bytes(tmp_path):
    """A row no cell of which csv would quote is written as the join of its cells; any other goes through csv: either
    way the file's bytes are what ``csv.writer`` writes (commas, quotes, line breaks, empty cells, one column)."""
    import csv
    import io

    from teachrepeat.logs import CsvWriter, cells

    rng = random.Random(47)
    pieces = ["", "a", "1.5", "-0.0", "x,y", 'say "hi"', "two\nlines", "cr\r", " lead", "trail ", "nan", "é"]
    for ncol in (1, 2, 5):
        cols = [f"c{k}" for k in range(ncol)]
        w = CsvWriter(tmp_path / f"t{ncol}.csv", "test", cols)
        expected = io.StringIO()
        ref = csv.writer(expected, lineterminator="\n")
        ref.writerow(cols)
        for _ in range(400):
            row = {c: rng.choice(pieces + [None, 0.1 * rng.randint(-9, 9), rng.randint(-3, 3)]) for c in cols}
            w.write(row)
            ref.writerow(cells(row, cols))
        w.close()
        body = (tmp_path / f"t{ncol}.csv").read_bytes().split(b"\n", 1)[1]
        assert body == expected.getvalue().encode("utf-8")


def test_the_trackers_linspace_is_numpys():
    """``trackers._linspace`` against ``np.linspace`` for the tracker's counts: the same doubles, a zero span and
    negative, tiny and huge ends included."""
    from teachrepeat.control.trackers import _linspace

    rng = random.Random(53)
    ends = [0.0, -0.0, 1e-300, 5e-324, 4.0, 1234.5678, -3.0, 1e12, 0.1]
    for _ in range(5000):
        a = rng.choice(ends + [rng.uniform(-1e4, 1e4)])
        b = rng.choice(ends + [a, a + 4.0, rng.uniform(-1e4, 1e4)])
        for num in (8, 17):
            assert _linspace(a, b, num).tobytes() == np.linspace(a, b, num).tobytes(), (a, b, num)


class _LoopFramer:
    """The line framer as it was written: a find and a delete per line (the long way)."""

    def __init__(self, max_bytes: int = 512) -> None:
        self._buf = bytearray()
        self._max = max_bytes
        self.overflows = 0

    def feed(self, data: bytes) -> list[bytes]:
        self._buf.extend(data)
        lines = []
        while True:
            i = self._buf.find(b"\n")
            if i < 0:
                break
            lines.append(bytes(self._buf[: i + 1]))
            del self._buf[: i + 1]
        if len(self._buf) > self._max:
            self._buf.clear()
            self.overflows += 1
        return lines


@pytest.mark.parametrize("seed", range(4))
def test_the_line_framer_is_the_find_and_delete_loop_on_any_chunking(seed):
    rng = random.Random(seed)
    alphabet = [b"\n", b"\r", b"\r\n", b"$", b",", b"a", b"0", b"*", b"\x00", b"\xff", b"\x1c"]
    fast, slow = link.LineFramer(max_bytes=40), _LoopFramer(max_bytes=40)
    lines = 0
    for _ in range(3000):
        chunk = b"".join(rng.choice(alphabet) * rng.choice([1, 1, 2, 30]) for _ in range(rng.randint(0, 12)))
        chunk = rng.choice([chunk, b"", b"\n", b"x" * rng.randint(35, 90), chunk + b"\n"])
        if rng.random() < 0.1:
            chunk = bytearray(chunk)
        got, want = fast.feed(chunk), slow.feed(chunk)
        assert got == want and all(type(line) is bytes for line in got), chunk
        assert (fast.overflows, bytes(fast._buf)) == (slow.overflows, bytes(slow._buf))
        lines += len(got)
    assert lines > 1000 and slow.overflows > 10  # both kinds of event were compared, many times


def _loop_usual(name: str, message: tuple) -> bool:
    """Whether encode's one-format path takes ``message``, as it was written: a loop over the plan's tuples."""
    _, lows, highs, whole = link._encode_plan(link.MESSAGES[name], name)
    for v, lo, hi, is_int in zip(message, lows, highs, whole):
        if is_int:
            if type(v) is not int or not lo <= v <= hi:
                return False
        elif not lo < v < hi:
            return False
    return True


def test_encodes_usual_check_is_the_loop_over_the_plan():
    rng = random.Random(33)
    taken = 0
    for name, fields in link.MESSAGES.items():
        usual = link._ENCODE_PLAN[name][1]
        for _ in range(3000):
            msg = link.Messages[name](*(_random_value(rng, f) for f in fields))
            assert bool(usual(*msg)) is _loop_usual(name, msg), msg
            taken += _loop_usual(name, msg)
        plain = link.Messages[name](*(1 if f.decimals < 0 else 0.5 for f in fields))
        assert bool(usual(*plain)) is _loop_usual(name, plain) is (not any(f.unsigned and f.decimals >= 0 for f in fields))
    assert taken > 100


def test_the_physics_slip_walk_takes_one_scalar_draw_a_step():
    """``RoverPhysics.step`` takes its slip normals from blocks of 256: the walk it makes over 700 steps (past two
    blocks' ends) is, to the bit, the walk of one ``standard_normal()`` a step from a generator seeded alike."""
    from teachrepeat.profile import load_profile
    from teachrepeat.sim.physics import RoverPhysics

    ph = RoverPhysics(load_profile(), np.random.default_rng(8), (0.0, 0.0, 0.0))
    oracle = np.random.default_rng(8)
    oracle.standard_normal()  # the valve rate's draw in __init__
    walk = 0.0
    for _ in range(700):
        ph.step()
        walk = (walk + ph._slip_kick * oracle.standard_normal()) * ph._slip_decay
        assert ph.slip_walk.hex() == walk.hex()
    assert walk != 0.0
