"""RTK corrections from an NTRIP caster to the receiver (issue 14), against a caster in the test.

The caster is a socket server on 127.0.0.1 speaking NTRIP 1 (``ICY 200 OK``,
raw stream) or NTRIP 2 (``HTTP/1.1 200 OK``, chunked), serving RTCM3 frames
built with pyrtcm; the receiver is a pseudo-terminal. ``record --gnss PTY
--ntrip ...`` must relay every frame byte for byte and in order within 0.2 s,
reconnect when the caster drops it, send the receiver's GGA back, fail fast on
bad credentials or an unknown mountpoint, and never write the password.
"""

from __future__ import annotations

import base64
import datetime as dt
import os
import re
import select
import socket
import subprocess
import threading
import time
import tty
from pathlib import Path

import pytest
from pyrtcm import RTCMMessage, RTCMReader

from helpers import EXE, read_csv
from teachrepeat.devices.nmea import FixQuality
from teachrepeat.devices.ntrip import (BaseStation, NtripAuth, RtcmWatch, _Dechunk, arp_payload, parse_base_header,
                                       parse_ntrip_url, read_password_file)
from teachrepeat.errors import TeachRepeatError
from teachrepeat.sim.gnss import gga

USER = "rover7"
PASSWORD = "Zq8-s3cret-pw!"  # searched for in every byte the product writes
MOUNT = "FIELD1"
BASE_ECEF_M = (538_383.1234, -5_395_124.5678, 3_345_678.9012)  # about Tifton, GA


def frames(n: int) -> list[bytes]:
    """``n`` RTCM3 frames through pyrtcm: a 1005 every 5th, the rest proprietary (4072) payloads whose
    bytes include CR, LF, ^C, XON/XOFF and the preamble 0xD3, which a tty that cooks its bytes would change."""
    out = []
    for i in range(n):
        if i % 5 == 0:
            payload = arp_payload(2301, BASE_ECEF_M)
        else:
            head = (4072 << 4).to_bytes(2, "big")
            payload = head + bytes([0x0D, 0x0A, 0x03, 0x11, 0x13, 0xD3, i % 256, 0x00, 0xFF]) * (1 + i % 7)
        out.append(RTCMMessage(payload=payload).serialize())
    return out


class Caster:
    """An NTRIP caster of one mountpoint, serving ``frames`` in order, each once, ``period_s`` apart.

    ``drop_after`` frames into the first connection it closes the socket (the caster or the link
    dropped); the next connection goes on with the next frame. ``close`` is the caster killed: every
    connection and the listening socket closed; a new one on the same ``port`` is its restart. ``sent`` holds (monotonic time, frame
    index) of each frame sent; ``uploads`` the bytes clients sent after their request.
    """

    def __init__(self, version: int, frames: list[bytes], period_s: float = 0.05, drop_after: int | None = None,
                 port: int = 0):
        self.version = version
        self.frames = frames
        self.period_s = period_s
        self.drop_after = drop_after
        self.sent: list[tuple[float, int]] = []
        self.uploads = bytearray()
        self.requests: list[bytes] = []
        self.connections = 0
        self._next = 0
        self._stop = threading.Event()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind(("127.0.0.1", port))  # a given port: the same caster started again after a kill
        self.sock.listen(4)
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self._thread = threading.Thread(target=self._accept, daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self.sock.close()

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except socket.timeout:
                continue
            threading.Thread(target=self._serve, args=(conn,), daemon=True).start()

    def _answer(self, request: bytes) -> bytes | None:
        """The status and headers for ``request``, or None to stream."""
        line = request.split(b"\r\n", 1)[0].split(b" ")
        auth = b"Basic " + base64.b64encode(f"{USER}:{PASSWORD}".encode())
        authorised = any(h.strip() == b"Authorization: " + auth for h in request.split(b"\r\n"))
        if len(line) < 2 or line[1] != f"/{MOUNT}".encode():
            if self.version == 1:  # NTRIP 1: an unknown mountpoint gets the source table
                return b"SOURCETABLE 200 OK\r\nContent-Type: text/plain\r\n\r\nSTR;OTHER;x\r\nENDSOURCETABLE\r\n"
            return b"HTTP/1.1 404 Not Found\r\nNtrip-Version: Ntrip/2.0\r\n\r\n"
        if not authorised:
            return b"HTTP/1.%d 401 Unauthorized\r\n\r\n" % (self.version - 1)
        if self.version == 2 and b"Ntrip-Version: Ntrip/2.0" not in request:
            return b"HTTP/1.1 400 Bad Request\r\n\r\n"
        return None

    def _serve(self, conn: socket.socket) -> None:
        with conn:
            self.connections += 1
            first = self.connections == 1
            data = b""
            conn.settimeout(5)
            while b"\r\n\r\n" not in data:
                more = conn.recv(4096)
                if not more:
                    return
                data += more
            request, _, rest = data.partition(b"\r\n\r\n")
            self.requests.append(request)
            self.uploads += rest
            refusal = self._answer(request)
            if refusal is not None:
                conn.sendall(refusal)
                return
            if self.version == 1:
                conn.sendall(b"ICY 200 OK\r\n\r\n")
            else:
                conn.sendall(b"HTTP/1.1 200 OK\r\nNtrip-Version: Ntrip/2.0\r\nContent-Type: gnss/data\r\n"
                             b"Transfer-Encoding: chunked\r\n\r\n")
            conn.setblocking(False)
            served_here = 0
            while not self._stop.is_set() and self._next < len(self.frames):
                if first and self.drop_after is not None and served_here >= self.drop_after:
                    return  # dropped: the socket closes
                i = self._next
                self._next += 1
                frame = self.frames[i]
                wire = frame if self.version == 1 else b"%x\r\n%s\r\n" % (len(frame), frame)
                conn.setblocking(True)
                conn.sendall(wire)
                conn.setblocking(False)
                self.sent.append((time.monotonic(), i))
                served_here += 1
                end = time.monotonic() + self.period_s
                while time.monotonic() < end:
                    try:
                        got = conn.recv(4096)
                        if got:
                            self.uploads += got
                    except (BlockingIOError, socket.timeout):
                        pass
                    time.sleep(0.005)
            while not self._stop.is_set():  # all served: keep the connection open, as a caster does
                try:
                    got = conn.recv(4096)
                    if got:
                        self.uploads += got
                    elif got == b"":
                        return
                except BlockingIOError:
                    pass
                time.sleep(0.02)


class Receiver:
    """The receiver's side of a pseudo-terminal: what the product writes (timed), GGA sent at 5 Hz."""

    def __init__(self) -> None:
        self.master, slave = os.openpty()
        tty.setraw(slave)  # bytes pass unchanged both ways, as over a USB receiver's port
        self.name = os.ttyname(slave)
        self._slave = slave
        self.got: list[tuple[float, bytes]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        i = 0
        next_gga = time.monotonic()
        while not self._stop.is_set():
            r, _, _ = select.select([self.master], [], [], 0.01)
            if r:
                try:
                    data = os.read(self.master, 65536)
                except OSError:
                    data = b""
                if data:
                    self.got.append((time.monotonic(), data))
            if time.monotonic() >= next_gga:
                t = dt.datetime(2019, 10, 21, 14, 0, 0) + dt.timedelta(seconds=0.2 * i)
                try:
                    os.write(self.master, gga(t, 31.47 + 2e-6 * i, -83.53, FixQuality.RTK_FIXED, 16, 0.6, 110.0))
                except OSError:
                    pass
                i += 1
                next_gga += 0.2

    @property
    def data(self) -> bytes:
        return b"".join(d for _, d in self.got)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        os.close(self.master)
        os.close(self._slave)


def record(tmp_path: Path, receiver: Receiver, port: int, *extra, duration_s: float = 3.0, mount: str = MOUNT,
           password: str | None = PASSWORD, user: str = USER) -> subprocess.CompletedProcess:
    env = dict(os.environ, COLUMNS="100")
    env.pop("TEACHREPEAT_NTRIP_PASSWORD", None)
    if password is not None:
        env["TEACHREPEAT_NTRIP_PASSWORD"] = password
    args = [str(EXE), "record", "--gnss", receiver.name, "--baud", "115200", "--min-spacing", "0",
            "--ntrip", f"ntrip://{user}@127.0.0.1:{port}/{mount}", "--duration", str(duration_s),
            "--out", str(tmp_path / "wp.csv"), *extra]
    res = subprocess.run(args, cwd=tmp_path, capture_output=True, text=True, timeout=60, env=env)
    assert "Traceback" not in res.stderr, res.stderr
    return res


def assert_no_password(tmp_path: Path, res: subprocess.CompletedProcess, skip: tuple[str, ...] = ()) -> None:
    """The password is in no byte the product wrote: stdout, stderr, every file under ``tmp_path``."""
    secret = PASSWORD.encode()
    token = base64.b64encode(f"{USER}:{PASSWORD}".encode())
    for what, blob in (("stdout", res.stdout.encode()), ("stderr", res.stderr.encode())):
        assert secret not in blob and token not in blob, what
    files = [f for f in tmp_path.rglob("*") if f.is_file() and f.name not in skip]
    for f in files:
        blob = f.read_bytes()
        assert secret not in blob and token not in blob, f


def received_in_order_within(caster: Caster, receiver: Receiver, limit_s: float) -> float:
    """Check the receiver got every frame served, byte for byte and in order; returns the worst delay, s."""
    served = b"".join(caster.frames[i] for _, i in caster.sent)
    assert [i for _, i in caster.sent] == list(range(len(caster.frames))), "the caster did not serve every frame"
    assert receiver.data == served
    # arrival time of each byte offset, from the reader's timed chunks
    ends, offset = [], 0
    for t, d in receiver.got:
        offset += len(d)
        ends.append((offset, t))
    worst, k, done = 0.0, 0, 0
    for t_sent, i in caster.sent:
        done += len(caster.frames[i])
        while ends[k][0] < done:
            k += 1
        worst = max(worst, ends[k][1] - t_sent)
    assert worst <= limit_s, f"a frame took {worst:.3f} s to reach the receiver"
    return worst


@pytest.fixture
def receiver():
    r = Receiver()
    yield r
    r.close()


@pytest.mark.parametrize("version", [1, 2])
def test_record_relays_every_frame_unchanged_and_sends_gga(tmp_path, receiver, version):
    caster = Caster(version, frames(40), period_s=0.05)
    try:
        res = record(tmp_path, receiver, caster.port, duration_s=3.5)
    finally:
        caster.close()
    assert res.returncode == 0, res.stderr
    received_in_order_within(caster, receiver, 0.2)
    assert caster.connections == 1
    assert b"$GNGGA," in caster.uploads  # the receiver's position went back to the caster
    _, rows = read_csv(tmp_path / "wp.csv")
    assert rows, "the teach kept its fixes"
    assert_no_password(tmp_path, res)


@pytest.mark.parametrize("version", [1, 2])
def test_a_dropped_caster_is_reconnected_and_nothing_is_lost_or_repeated(tmp_path, receiver, version):
    caster = Caster(version, frames(30), period_s=0.04, drop_after=10)
    try:
        res = record(tmp_path, receiver, caster.port, duration_s=4.5)
    finally:
        caster.close()
    assert res.returncode == 0, res.stderr
    assert caster.connections == 2
    served = b"".join(caster.frames[i] for _, i in caster.sent)
    assert receiver.data == served and len(caster.sent) == 30
    assert_no_password(tmp_path, res)


@pytest.mark.parametrize("version", [1, 2])
def test_bad_credentials_fail_fast_with_exit_3(tmp_path, receiver, version):
    caster = Caster(version, frames(5))
    try:
        t0 = time.monotonic()
        res = record(tmp_path, receiver, caster.port, password="wrong-" + PASSWORD[::-1])
        took = time.monotonic() - t0
    finally:
        caster.close()
    assert res.returncode == 3
    lines = res.stderr.strip().splitlines()
    assert lines == [f"teachrepeat: caster 127.0.0.1:{caster.port} refused the user name or password for "
                     f"'{USER}' (mountpoint {MOUNT})"]
    assert took < 3.0 and not (tmp_path / "wp.csv").exists()  # before any teach began
    assert receiver.data == b""


@pytest.mark.parametrize("version", [1, 2])
def test_unknown_mountpoint_fails_fast_with_exit_3(tmp_path, receiver, version):
    caster = Caster(version, frames(5))
    try:
        res = record(tmp_path, receiver, caster.port, mount="NOPE")
    finally:
        caster.close()
    assert res.returncode == 3
    assert res.stderr.strip().startswith(f"teachrepeat: mountpoint 'NOPE' is not on caster 127.0.0.1:{caster.port}")
    assert len(res.stderr.strip().splitlines()) == 1
    assert_no_password(tmp_path, res)


def test_password_file_is_used_and_refused_when_others_can_read_it(tmp_path, receiver):
    pw = tmp_path / "caster.pw"
    pw.write_text(PASSWORD + "\n")
    pw.chmod(0o644)
    caster = Caster(2, frames(10), period_s=0.02)
    try:
        res = record(tmp_path, receiver, caster.port, "--ntrip-password-file", str(pw), password=None)
        assert res.returncode == 2
        assert res.stderr.strip() == (f"teachrepeat: --ntrip-password-file {pw}: readable by group or others "
                                      "(mode 644); chmod 600 it")
        pw.chmod(0o600)
        res = record(tmp_path, receiver, caster.port, "--ntrip-password-file", str(pw), password=None,
                     duration_s=1.5)
    finally:
        caster.close()
    assert res.returncode == 0, res.stderr
    assert receiver.data == b"".join(caster.frames[i] for _, i in caster.sent) and caster.sent
    assert_no_password(tmp_path, res, skip=("caster.pw",))


def test_no_password_or_one_in_the_url_is_refused_without_echoing_it(tmp_path, receiver):
    res = record(tmp_path, receiver, 9, password=None)
    assert res.returncode == 2 and "TEACHREPEAT_NTRIP_PASSWORD" in res.stderr
    res = record(tmp_path, receiver, 9, user=f"{USER}:{PASSWORD}")
    assert res.returncode == 2 and PASSWORD not in res.stderr and "must not hold the password" in res.stderr
    assert not (tmp_path / "wp.csv").exists()


def test_ntrip_needs_a_real_receiver(tmp_path):
    res = subprocess.run([str(EXE), "record", "--sim", "--ntrip", f"ntrip://{USER}@127.0.0.1:2101/{MOUNT}",
                          "--out", str(tmp_path / "wp.csv")], cwd=tmp_path, capture_output=True, text=True,
                         timeout=60, env=dict(os.environ, TEACHREPEAT_NTRIP_PASSWORD=PASSWORD))
    assert res.returncode == 2 and "--ntrip goes with --gnss" in res.stderr


# -- the pieces ------------------------------------------------------------------------------

def test_url_parsing_and_display():
    u = parse_ntrip_url("ntrip://bob@caster.example.org/MNT01")
    assert (u.user, u.host, u.port, u.mountpoint) == ("bob", "caster.example.org", 2101, "MNT01")
    assert str(parse_ntrip_url("ntrip://bob@10.0.0.2:2102/X")) == "ntrip://bob@10.0.0.2:2102/X"
    for bad in ("http://bob@h/M", "ntrip://h:2101/M", "ntrip://bob@h:99999/M", "ntrip://bob@h:2101/"):
        with pytest.raises(TeachRepeatError):
            parse_ntrip_url(bad)


def test_password_is_not_in_repr_or_str():
    from teachrepeat.runtime.options import NtripOptions

    o = NtripOptions.from_flags(f"ntrip://{USER}@h:1/{MOUNT}", None, {"TEACHREPEAT_NTRIP_PASSWORD": PASSWORD})
    a = o.auth()
    for text in (repr(o), str(o), repr(a), str(a), repr(a.url)):
        assert PASSWORD not in text
    # ...and it does reach the caster, as HTTP Basic of "user:password" (RFC 7617)
    assert b"Authorization: Basic " + base64.b64encode(f"{USER}:{PASSWORD}".encode()) in a.request("t")


def test_password_file_first_line(tmp_path):
    f = tmp_path / "pw"
    f.write_text("abc def\r\nsecond line\n")
    f.chmod(0o600)
    assert read_password_file(str(f)) == "abc def"
    f.write_text("\n")
    with pytest.raises(TeachRepeatError, match="empty"):
        read_password_file(str(f))


def test_arp_payload_round_trips_through_pyrtcm():
    msg = RTCMReader.parse(RTCMMessage(payload=arp_payload(17, (1.0, -2.5, 3.25), 1.5)).serialize())
    assert (msg.identity, msg.DF003, msg.DF025, msg.DF026, msg.DF027, msg.DF028) == ("1006", 17, 1.0, -2.5, 3.25, 1.5)


def test_watch_finds_frames_split_anywhere_and_skips_corrupt_ones():
    fs = frames(6)
    bad = bytearray(fs[1])
    bad[10] ^= 0x40  # one flipped bit: the CRC fails
    w = RtcmWatch()
    clean = b"noise" + fs[0] + b"".join(fs[2:])
    assert sum(w.feed(clean[i:i + 7]) for i in range(0, len(clean), 7)) == 5 and w.bad_frames == 0
    assert w.base == BaseStation(2301, BASE_ECEF_M)
    # After a corrupt frame the watch hunts for the next preamble; one inside a payload may claim up
    # to 1029 bytes, so a flowing stream resynchronises within that many bytes: every frame after
    # the first 1029 bytes past the corruption is found again.
    more = frames(60)[1:]
    w = RtcmWatch()
    w.feed(fs[0] + bytes(bad))
    seen = [w.feed(f) for f in more]
    after, count = 0, 0
    for f, n in zip(more, seen):
        after += len(f)
        if after - len(f) > 1029:
            assert n == 1
            count += 1
    assert count > 20 and w.bad_frames >= 1


def test_dechunk_across_splits():
    wire = b"4\r\nabcd\r\n3;ext=1\r\nefg\r\n"
    d = _Dechunk()
    assert b"".join(d.feed(wire[i:i + 1]) for i in range(len(wire))) == b"abcdefg"
    with pytest.raises(EOFError):
        _Dechunk().feed(b"0\r\n\r\n")


def test_base_distance_is_the_ecef_distance():
    a = BaseStation(1, (0.0, 0.0, 0.0))
    assert a.distance_m(BaseStation(1, (0.03, 0.04, 0.0))) == pytest.approx(0.05)
    assert a.distance_m(BaseStation(1)) is None
    assert parse_base_header("id 7") == BaseStation(7) and parse_base_header("junk") is None


# -- the corrections' age in the pass --------------------------------------------------------

def test_supervisor_slows_then_stops_on_old_corrections():
    from teachrepeat.control.safety import StopCode, Supervisor, SupervisorInput, corrections_speed_cap_mps
    from teachrepeat.profile import load_profile

    s = load_profile().safety  # slow above 5 s at 0.5 m/s, stop above 15 s
    assert corrections_speed_cap_mps(None, s) is None and corrections_speed_cap_mps(5.0, s) is None
    assert corrections_speed_cap_mps(5.1, s) == 0.5
    sup = Supervisor(s, 0.5, 1000.0)

    def at(age):
        return sup.check(SupervisorInput(t_s=10.0, last_fix_s=9.9, last_telemetry_s=9.99, cross_track_m=0.0,
                                         position_sd_m=0.02, fw_faults=0, articulation_target_deg=0.0,
                                         articulation_deg=0.0, commanded_forward=False, wheel_speed_mps=1.0,
                                         distance_to_end_m=50.0, stopping_distance_m=1.0, past_end=False,
                                         corrections_age_s=age))

    assert at(None) is None and at(15.0) is None
    stop = at(15.04)
    assert stop.code is StopCode.CORRECTIONS_STALE
    assert str(stop) == "RTK corrections 15.0 s old (limit 15 s): caster or radio or mobile link down?"


def test_corrections_outage_scenario_slows_and_stops_before_the_fix_degrades(tmp_path, shared_dir):
    from sim_passes import sim_pass, teach_on_sim
    from teachrepeat.control.safety import StopCode
    from teachrepeat.profile import load_profile

    profile = load_profile()
    path = teach_on_sim(profile, tmp_path, 1, shared_dir=shared_dir)
    scenario = Path(__file__).resolve().parents[2] / "profiles" / "scenarios" / "corrections-outage.toml"
    summary = sim_pass(profile, path, str(tmp_path / "run.csv"), seed=1, scenario_file=str(scenario))
    assert summary.stop.code is StopCode.CORRECTIONS_STALE
    _, rows = read_csv(tmp_path / "run.csv")
    last = rows[-1]
    # decided on the first sensing step (20 ms) past 15 s; the rows after it are the rover coasting
    assert last["stop_reason"] == "RTK corrections 15.0 s old (limit 15 s): caster or radio or mobile link down?"
    # every fix until the stop was still RTK fixed (the receiver holds it 30 s)
    assert {r["fix_quality"] for r in rows if r["fix_quality"]} == {"4"}
    # slowed first: no control tick with corrections older than 5.2 s asked for more than 0.5 m/s
    slow = [r for r in rows if r["control_tick"] == "1" and r["corrections_age_s"]
            and float(r["corrections_age_s"]) > 5.2]
    assert slow and max(float(r["speed_target_mps"]) for r in slow) <= 0.5
    fast = [float(r["speed_target_mps"]) for r in rows if r["corrections_age_s"]
            and 2.0 < float(r["corrections_age_s"]) < 4.5]
    assert fast and max(fast) > 1.0  # and not before


def test_link_state_connected_then_reconnecting_then_refused_never_the_password():
    """NtripRelay.link_state (the live view's corrections line): the caster HOST:PORT/MOUNT, connected with the
    bytes of the last 2 s, "reconnecting in N s" once the link drops, "refused, retry in N s" once the caster
    answers with a refusal; the password in none of it."""
    from helpers import wait_until
    from teachrepeat.devices.ntrip import NtripRefused, NtripRelay

    frame = frames(1)[0]
    calls = []
    a, b = socket.socketpair()

    def connector(auth, software, gga):
        calls.append(time.monotonic())
        if len(calls) == 1:
            return a, (lambda x: x), frame  # the first frame with the answer: 1 frame's bytes in the window
        raise NtripRefused(f"caster {auth.url.host}:{auth.url.port} refused the user name or password")

    class Sink:
        def write(self, data):
            return len(data)

    url = parse_ntrip_url(f"ntrip://{USER}@caster.example:2101/{MOUNT}")
    relay = NtripRelay(NtripAuth(url, PASSWORD), Sink(), time.monotonic, connector=connector,
                       backoff_s=(0.3, 30.0))
    relay.start()
    try:
        up = relay.link_state()
        assert up.caster == f"caster.example:2101/{MOUNT}" and up.state == "connected"
        assert up.bytes_per_s == pytest.approx(len(frame) / 2.0)  # one frame in the 2 s window
        b.close()  # the caster goes away: the relay sees the end of the stream
        wait_until("the drop seen", lambda: relay.link_state().state.startswith("reconnecting in"))
        assert re.fullmatch(r"reconnecting in [01] s", relay.link_state().state)
        wait_until("the refusal", lambda: relay.link_state().state.startswith("refused"))
        assert re.fullmatch(r"refused, retry in (29|30) s", relay.link_state().state)  # the next wait, 30 s
        assert PASSWORD not in repr(relay.link_state())
    finally:
        relay.close()
    assert relay.link_state().state == "closed"
