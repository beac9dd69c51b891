"""gbec.live and gbec record / --send-igtl: a pyigtl OpenIGTLink server in the test, on
127.0.0.1 and a port the OS picks, streams a simulated tracing session (gbec.sim) at 60 Hz with
dropouts; every socket wait has a timeout, and every server is stopped by its fixture."""

from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pyigtl
import pytest

import gbec
from gbec.cli import main
from gbec.examples import resolve_tool
from gbec.live import FrameClock, LinkError, Recorder, StreamError, live_status
from gbec.live.clock import MIN_INTERVALS
from gbec.live.igtl import MessageReader, parse_address, pose_from_message, send_transform, transform_status
from gbec.live.view import rich_view
from gbec.pose_stream import PoseStream
from gbec.sim import VirtualLab, load_error_model

RATE_HZ = 60.0
BASE_TIME = 1_700_000_000.25  # the sender's clock at frame 0, s since 1970
MARKER, PROBE = "CoilRefToTracker", "StylusToTracker"  # PLUS-style device names
GAP = 12  # frames with the probe out of view between features


# -- a pyigtl server that streams at a fixed rate ---------------------------------------------


class _QuietHandler(pyigtl.comm.TCPRequestHandler):
    """pyigtl's connection loop without its printed tracebacks when a client leaves (a recorder
    that stops resets the connection, as it would with PLUS Server)."""

    def handle(self) -> None:
        server = self.server
        server._connected = True
        self.request.settimeout(0.01)
        while not server.communication_thread_stop_requested:
            try:
                while server._receive_message_from_socket(self.request):
                    pass
                while server._send_queued_message_from_socket(self.request):
                    pass
            except OSError:
                server._communication_error_occurred()
                return


class Server:
    """pyigtl's OpenIGTLinkServer on 127.0.0.1, on a free port picked by the OS (port 0)."""

    def __init__(self) -> None:
        # pyigtl's server takes over SIGINT and SIGTERM when made; pytest keeps its own
        previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            self.igtl = pyigtl.OpenIGTLinkServer(port=0, local_server=True, start_now=False)
        finally:
            for s, h in previous.items():
                signal.signal(s, h)
        self.igtl.RequestHandlerClass = _QuietHandler
        self.port = self.igtl.server_address[1]
        self.address = f"127.0.0.1:{self.port}"
        # its serve_forever, polled every 50 ms so that stopping takes no longer
        threading.Thread(target=self.igtl.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True).start()
        self.sent: Counter = Counter()
        self.frames_sent = 0
        self._abort = threading.Event()
        self._thread: threading.Thread | None = None
        self._stopped = False

    def wait_connected(self, timeout: float = 5.0) -> bool:
        end = time.monotonic() + timeout
        while not self.igtl.is_connected():
            if time.monotonic() > end or self._abort.is_set():
                return False
            time.sleep(0.002)
        return True

    def _flush(self, timeout: float = 1.0) -> bool:
        end = time.monotonic() + timeout
        while self.igtl.outgoing_messages:
            if time.monotonic() > end or not self.igtl.is_connected():
                return False
            time.sleep(0.0005)
        return True

    def stream(self, frames: list[list], rate_hz: float | None = RATE_HZ, go_away: bool = False) -> None:
        """Send each frame's messages (a list of pyigtl messages per frame) once a client is
        connected, one frame per 1/rate_hz (None: as fast as the socket takes them, in bursts of
        up to 50 messages); with ``go_away`` the server closes after the last one."""

        def run() -> None:
            if not self.wait_connected():
                return
            t0 = time.monotonic()
            burst = 0
            for i, msgs in enumerate(frames):
                if self._abort.is_set() or not self.igtl.is_connected():
                    return
                for m in msgs:
                    self.igtl.send_message(m, wait=False)
                    self.sent[m.device_name] += 1
                burst += len(msgs)
                if rate_hz is not None or burst >= 50 or i == len(frames) - 1:
                    if not self._flush():
                        return
                    burst = 0
                self.frames_sent = i + 1
                if rate_hz is not None:
                    delay = t0 + (i + 1) / rate_hz - time.monotonic()
                    if delay > 0:
                        self._abort.wait(delay)
            if go_away:
                self.stop()

        self._thread = threading.Thread(target=run, daemon=True)
        self._thread.start()

    def join(self, timeout: float = 30.0) -> None:
        if self._thread is not None:
            self._thread.join(timeout)
            assert not self._thread.is_alive(), "the test server's sender did not finish in time"

    def stop(self) -> None:
        if not self._stopped:
            self._stopped = True
            self._abort.set()
            self.igtl.stop()


@pytest.fixture
def servers():
    """Makes servers, and stops them all at the end. One per connection: pyigtl's server serves
    one client at a time and does not notice a client that has gone."""
    made: list[Server] = []

    def make() -> Server:
        made.append(Server())
        return made[-1]

    yield make
    for s in made:
        s.stop()
        if s._thread is not None:
            s._thread.join(5.0)


@pytest.fixture
def server(servers):
    return servers()


def free_port() -> int:
    """A port nobody listens on (bound and released)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def transform(name: str, T: np.ndarray, ts: float, **meta) -> pyigtl.TransformMessage:
    m = pyigtl.TransformMessage(np.asarray(T), timestamp=ts, device_name=name)
    if meta:
        m.header_version = 2
        m.metadata = dict(meta)
    return m


def pose(i: int) -> np.ndarray:
    """A smooth synthetic tool pose, frame i (mm)."""
    a = 0.01 * i
    T = np.eye(4)
    T[:3, :3] = [[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = [10.0 + i, -20.0, 1400.0]
    return T


def simple_frames(n: int, marker=MARKER, probe=PROBE, bad: dict | None = None) -> list[list]:
    """n frames of both tools, PLUS-style (one timestamp per frame); ``bad`` {frame: matrix} for the probe."""
    out = []
    for i in range(n):
        ts = BASE_TIME + i / RATE_HZ
        T = (bad or {}).get(i, pose(i))
        out.append([transform(marker, pose(i), ts), transform(probe, T, ts)])
    return out


# -- the simulated tracing session ------------------------------------------------------------


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    """The grooves part of a simulated session of the TMS holder (vicra error model), and the
    frames of it a 60 Hz PLUS Server sends, with dropouts of each tool and of whole frames."""
    tool = resolve_tool("tms_holder")
    model = load_error_model("vicra").with_values({("operator", "gap_frames"): GAP})
    lab = VirtualLab(tool, model, 3)
    sess = lab.gbec_session(tmp_path_factory.mktemp("sim"), 0)
    marker, probe = sess.streams
    feats = sess.truth["features"]
    n = max(v["frames"][1] for v in feats.values() if v["kind"] == "groove") + GAP + 1  # the grooves and a gap
    rng = np.random.default_rng(2024)
    send_m = marker.valid.copy()
    send_p = probe.valid.copy()
    send_m[1:] &= rng.uniform(size=len(marker) - 1) > 0.03     # 3 % of the marker's messages lost
    send_p &= rng.uniform(size=len(probe)) > 0.03              # and of the probe's
    g2 = feats["G2"]["frames"][0] + 20
    send_m[g2:g2 + 3] = False                                  # 3 frames in which nothing is sent
    send_p[g2:g2 + 3] = False
    frames = []
    for i in range(n + 10):  # 10 more: the tracker goes on after the recording stops
        ts = BASE_TIME + i / RATE_HZ
        frames.append([transform(name, s.T[i], ts) for name, s, send in ((MARKER, marker, send_m), (PROBE, probe, send_p))
                       if send[i]])
    return {"tool": tool, "lab": lab, "truth": sess.truth, "marker": marker, "probe": probe, "n": n,
            "send_m": send_m[:n], "send_p": send_p[:n], "frames": frames, "both_lost_at": g2}


def _sent_file(session, path: Path) -> Path:
    """The simulated file with the same dropouts (what the server sent), NDI Track CSV."""
    n = session["n"]
    out = []
    for name, s, send in ((MARKER, session["marker"], session["send_m"]), (PROBE, session["probe"], session["send_p"])):
        s = s.between(None, n - 1)
        out.append(PoseStream(name=name, frame=s.frame, time=BASE_TIME + s.frame / RATE_HZ, T=s.T, valid=send,
                              status=np.where(send, "OK", "Missing"), error=np.full(n, np.nan)))
    gbec.io.write_ndi_track(path, out, digits=None)
    return path


def _rotation_deg(A: np.ndarray, B: np.ndarray) -> float:
    c = (np.trace(A[:3, :3].T @ B[:3, :3]) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


# -- gbec record against the streamed session -------------------------------------------------


def test_record_counts_every_message_at_60_hz_and_calibrates_as_the_simulated_file(server, session, tmp_path, capsys):
    n = session["n"]
    out = tmp_path / "recording.csv"
    server.stream(session["frames"])
    code = main(["record", "--igtl", server.address, "--marker", MARKER, "--probe", PROBE, "--frames", str(n),
                 "--wait", "5", "-o", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    server.stop()
    sent_m, sent_p = int(session["send_m"].sum()), int(session["send_p"].sum())
    # every message counts: received/expected per stream, expected = the n frames of the clock
    assert f"{MARKER}: received {sent_m} of {n} expected" in captured.out
    assert f"{PROBE}: received {sent_p} of {n} expected" in captured.out
    silent = int(np.count_nonzero(~session["send_m"] & ~session["send_p"]))  # the 3 and where both drops met
    assert "stopped by --frames" in captured.out and f"({silent} frames with no message at all" in captured.out

    streams = gbec.io.read_tracker(out)
    m, p = streams[MARKER], streams[PROBE]
    np.testing.assert_array_equal(m.frame, np.arange(n))  # the sender's frames, the 3 silent ones included
    np.testing.assert_array_equal(m.valid, session["send_m"])  # missing exactly where nothing was sent
    np.testing.assert_array_equal(p.valid, session["send_p"])
    assert set(m.status[~m.valid]) == {"Missing"} and set(p.status[~p.valid]) == {"Missing"}
    for s, sim in ((m, session["marker"]), (p, session["probe"])):
        T = sim.T[:n][s.valid]
        assert np.max(np.abs(s.T[s.valid][:, :3, 3] - T[:, :3, 3])) < 2e-4   # float32 on the wire, at 1.4 m
        assert np.max(np.abs(s.T[s.valid][:, :3, :3] - T[:, :3, :3])) < 1e-6
        np.testing.assert_allclose(s.time, BASE_TIME + np.arange(n) / RATE_HZ, rtol=0, atol=1e-6)  # the messages' times

    # gbec calibrate on the recording recovers the truth as it does from the simulated file
    tip = ",".join(repr(v) for v in session["truth"]["tip_used_mm"])
    results = {}
    for label, path in (("recording", out), ("simulated", _sent_file(session, tmp_path / "sent.csv"))):
        res = tmp_path / f"{label}.json"
        assert main(["calibrate", "--tool", "tms_holder", "--tracker", str(path), "--marker", MARKER, "--probe", PROBE,
                     f"--tip={tip}", "-o", str(res), "-q"]) == 0, capsys.readouterr().err
        results[label] = gbec.io.read_transform(res)
    truth = np.asarray(session["truth"]["T_eff_marker"])
    rec, sim = results["recording"], results["simulated"]
    assert np.max(np.abs(rec[:3, 3] - sim[:3, 3])) < 1e-3 and _rotation_deg(rec, sim) < 1e-4
    err_rec = np.linalg.norm(rec[:3, 3] - truth[:3, 3])
    err_sim = np.linalg.norm(sim[:3, 3] - truth[:3, 3])
    assert abs(err_rec - err_sim) < 1e-3 and err_sim < 1.0 and _rotation_deg(sim, truth) < 0.5


def test_a_server_that_goes_away_mid_stream_leaves_a_valid_recording_of_what_arrived(server, tmp_path, capsys):
    out = tmp_path / "cut.csv"
    server.stream(simple_frames(90), go_away=True)
    code = main(["record", "--igtl", server.address, "--marker", MARKER, "--probe", PROBE, "--wait", "5",
                 "--duration", "20", "-o", str(out)])
    captured = capsys.readouterr()
    assert code == 4, captured.err
    assert f"connection to {server.address} lost after 90 frames: the server closed it" in captured.err
    assert f"wrote {out} with what arrived (90 frames)" in captured.err
    streams = gbec.io.read_tracker(out)
    assert len(streams[MARKER]) == 90 and streams[PROBE].num_valid == 90
    np.testing.assert_allclose(streams[PROBE].T[:, :3, 3], np.array([pose(i)[:3, 3] for i in range(90)]), atol=2e-4)
    assert not list(tmp_path.glob(".cut.csv.*"))  # no temp file left behind


def test_record_stops_at_duration_and_keeps_the_recording(server, tmp_path, capsys):
    out = tmp_path / "d.csv"
    server.stream(simple_frames(240))
    code = main(["record", "--igtl", server.address, "--marker", MARKER, "--probe", PROBE, "--duration", "1.0",
                 "-o", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "stopped by --duration 1 s" in captured.out
    n = len(gbec.io.read_tracker(out)[MARKER])
    assert 20 <= n <= 75  # about a second at 60 Hz, counted from connecting


def test_frames_stops_when_the_last_frame_can_get_no_more(server, tmp_path, capsys):
    out = tmp_path / "f.csv"
    frames = simple_frames(30)
    frames[-1] = frames[-1][:1]  # the probe missing in the last frame, and then the server falls silent
    server.stream(frames)
    t0 = time.monotonic()
    assert main(["record", "--igtl", server.address, "--marker", MARKER, "--probe", PROBE, "--frames", "30",
                 "--duration", "20", "-o", str(out)]) == 0
    assert time.monotonic() - t0 < 5 and "stopped by --frames 30" in capsys.readouterr().out
    p = gbec.io.read_tracker(out)[PROBE]
    assert len(p) == 30 and p.num_valid == 29


def test_the_live_view_on_a_terminal(server, session, tmp_path):
    """gbec record --tool --tip draws the view on a terminal (a pseudo-terminal here)."""
    import pty
    import select

    n = session["truth"]["features"]["G2"]["frames"][1] + GAP
    out = tmp_path / "v.csv"
    server.stream(session["frames"][: n + 5])
    tip = ",".join(repr(v) for v in session["truth"]["tip_used_mm"])
    master, slave = pty.openpty()
    env = dict(os.environ, COLUMNS="160", LINES="40", TERM="xterm")
    proc = subprocess.Popen([sys.executable, "-m", "gbec", "record", "--igtl", server.address, "--marker", MARKER,
                             "--probe", PROBE, "--tool", "tms_holder", f"--tip={tip}", "--frames", str(n),
                             "--duration", "30", "-o", str(out)],
                            stdout=subprocess.PIPE, stderr=slave, stdin=subprocess.DEVNULL, text=True, env=env)
    os.close(slave)
    screen = b""
    try:
        end = time.monotonic() + 40
        while time.monotonic() < end:
            ready, _, _ = select.select([master], [], [], 0.2)
            if ready:
                try:
                    chunk = os.read(master, 65536)
                except OSError:  # the terminal closed: the process is done
                    break
                if not chunk:
                    break
                screen += chunk
            elif proc.poll() is not None:
                break
        stdout, _ = proc.communicate(timeout=20)
    finally:
        os.close(master)
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, screen.decode(errors="replace")[-2000:]
    text = screen.decode(errors="replace")
    assert "G1: traced, " in text and "G2: traced" in text and "G3: not traced" in text
    assert "provisional calibration (refine, 2 features)" in text
    assert f"received/expected: {MARKER}" in text and "stopped by --frames" in stdout


@contextlib.contextmanager
def children_take_ctrl_c():
    """Popen inside: the child gets SIGINT's default, so a Ctrl-C reaches it even where these tests
    run with SIGINT ignored (a background job of a non-interactive shell: SIG_IGN is inherited
    across exec, and Python then installs no KeyboardInterrupt handler). A handler in this
    process becomes the default in the child."""
    previous = signal.getsignal(signal.SIGINT)
    if previous == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        if previous == signal.SIG_IGN:
            signal.signal(signal.SIGINT, previous)


def test_ctrl_c_stops_gbec_record_and_keeps_what_was_recorded(server, tmp_path):
    out = tmp_path / "c.csv"
    server.stream(simple_frames(600))
    env = dict(os.environ, PYTHONWARNINGS="error")
    with children_take_ctrl_c():
        proc = subprocess.Popen([sys.executable, "-m", "gbec", "record", "--igtl", server.address, "--marker", MARKER,
                                 "--probe", PROBE, "--wait", "10", "-o", str(out)],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        end = time.monotonic() + 20
        while not out.exists() and time.monotonic() < end and proc.poll() is None:
            time.sleep(0.05)  # the first autosave, a second in
        assert out.exists(), "gbec record wrote nothing within 20 s"
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, stderr
    assert "stopped by Ctrl-C" in stdout and "Traceback" not in stderr
    assert len(gbec.io.read_tracker(out)[MARKER]) >= 30  # a second in, at 60 Hz


def test_ctrl_c_before_the_streams_arrive_writes_nothing(server, tmp_path):
    out = tmp_path / "c.csv"
    with children_take_ctrl_c():
        proc = subprocess.Popen([sys.executable, "-m", "gbec", "record", "--igtl", server.address, "--marker", MARKER,
                                 "--probe", PROBE, "--wait", "30", "-o", str(out)],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert server.wait_connected(20)
        time.sleep(0.3)  # waiting for the first messages, which never come
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130 and "interrupted before every stream had arrived; nothing written" in stderr
    assert "Traceback" not in stderr and not out.exists()


def test_recorder_counts_every_message_of_a_burst(server):
    """600 messages as fast as the socket takes them (pyigtl's own client keeps the latest per device)."""
    frames = simple_frames(300)
    server.stream(frames, rate_hz=None)
    with Recorder("127.0.0.1", server.port, [MARKER, PROBE]) as rec:
        rec.wait_for_streams(5)
        server.join()
        end = time.monotonic() + 5
        while rec.num_frames < 300 and time.monotonic() < end:
            time.sleep(0.01)
    st = rec.stats()
    assert server.sent == {MARKER: 300, PROBE: 300}
    assert st.frames == 300 and st.streams[MARKER] == {"received": 300, "expected": 300, "valid": 300}
    assert st.streams[PROBE]["received"] == 300 and st.filled_frames == 0
    s = rec.streams[PROBE]
    np.testing.assert_allclose(s.T[:, :3, 3], np.array([pose(i)[:3, 3] for i in range(300)]), atol=2e-4)


def test_recorder_saves_the_recording_while_it_runs(server, tmp_path):
    out = tmp_path / "auto.csv"
    server.stream(simple_frames(180))
    rec = Recorder("127.0.0.1", server.port, [MARKER, PROBE], autosave=out, autosave_interval_s=0.2).start()
    try:
        rec.wait_for_streams(5)
        end = time.monotonic() + 10
        while not out.exists() and time.monotonic() < end:
            time.sleep(0.02)
        first = len(gbec.io.read_tracker(out)[MARKER])  # a crash now loses at most the last 0.2 s
        assert 0 < first < 180
    finally:
        rec.stop()
    assert len(gbec.io.read_tracker(out)[MARKER]) == rec.num_frames >= first


def test_frames_and_plus_status_metadata_and_other_devices(server):
    """A tool PLUS marks MISSING (TransformStatus metadata) is missing with that state; other
    devices and message types are counted, not recorded."""
    frames = []
    for i in range(40):
        ts = BASE_TIME + i / RATE_HZ
        f = [transform(MARKER, pose(i), ts)]
        f.append(transform(PROBE, np.eye(4), ts, TransformStatus="MISSING", TransformValid="0") if i % 4 == 0
                 else transform(PROBE, pose(i), ts, TransformStatus="OK", TransformValid="1"))
        f.append(transform("ReferenceToTracker", pose(0), ts))
        f.append(pyigtl.StringMessage("hello", timestamp=ts, device_name="Note"))
        frames.append(f)
    server.stream(frames)
    with Recorder("127.0.0.1", server.port, [MARKER, PROBE], max_frames=39) as rec:
        rec.wait_for_streams(5)
        end = time.monotonic() + 10
        while rec.running and time.monotonic() < end:
            time.sleep(0.01)
    p = rec.streams[PROBE]
    assert len(p) == 39 and rec.error is None
    np.testing.assert_array_equal(p.valid, np.arange(39) % 4 != 0)
    assert set(p.status[~p.valid]) == {"MISSING"}
    st = rec.stats()
    assert st.streams[PROBE]["received"] == 39 and st.streams[PROBE]["valid"] == 29
    assert st.ignored[("TRANSFORM", "ReferenceToTracker")] >= 38 and st.ignored[("STRING", "Note")] >= 38


# -- errors -----------------------------------------------------------------------------------


def test_connection_refused_names_host_and_port_and_writes_nothing(tmp_path, capsys):
    port = free_port()
    out = tmp_path / "r.csv"
    assert main(["record", "--igtl", f"127.0.0.1:{port}", "--marker", MARKER, "--probe", PROBE, "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"gbec record: error: cannot connect to 127.0.0.1:{port}: connection refused" in err
    assert "Traceback" not in err and not out.exists()
    with pytest.raises(LinkError, match=f"127.0.0.1:{port}"):
        Recorder("127.0.0.1", port, [MARKER]).start()


def test_a_stream_that_never_arrives_lists_the_names_that_did(server, tmp_path, capsys):
    out = tmp_path / "r.csv"
    server.stream(simple_frames(120, probe="ProbeToTracker"))
    t0 = time.monotonic()
    code = main(["record", "--igtl", server.address, "--marker", MARKER, "--probe", PROBE, "--wait", "0.5",
                 "-o", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and time.monotonic() - t0 < 5
    assert f"no TRANSFORM named '{PROBE}' arrived from {server.address} within 0.5 s" in err
    assert "'ProbeToTracker' (TRANSFORM x" in err and f"'{MARKER}' (TRANSFORM x" in err
    assert not out.exists()


def test_nothing_arriving_at_all_says_so(server):
    with Recorder("127.0.0.1", server.port, [MARKER, PROBE]) as rec:
        with pytest.raises(StreamError, match="nothing arrived at all"):
            rec.wait_for_streams(0.3)


def test_a_non_rigid_matrix_stops_the_recording_and_keeps_the_frames_before(server, tmp_path, capsys):
    out = tmp_path / "r.csv"
    server.stream(simple_frames(60, bad={40: np.diag([1.1, 1.1, 1.1, 1.0]) @ pose(40)}))
    code = main(["record", "--igtl", server.address, "--marker", MARKER, "--probe", PROBE, "--wait", "5",
                 "--duration", "20", "-o", str(out)])
    err = capsys.readouterr().err
    assert code == 4, err
    assert f"TRANSFORM '{PROBE}' (message 41 of that device) holds a non-rigid matrix" in err
    streams = gbec.io.read_tracker(out)
    assert streams[PROBE].num_valid == 40


def test_a_non_finite_first_matrix_is_an_error_and_writes_nothing(server, tmp_path, capsys):
    out = tmp_path / "r.csv"
    bad = pose(0)
    bad[0, 3] = np.nan
    server.stream(simple_frames(30, bad={0: bad}))
    code = main(["record", "--igtl", server.address, "--marker", MARKER, "--probe", PROBE, "--wait", "5", "-o", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and f"TRANSFORM '{PROBE}' (message 1 of that device) holds a non-finite matrix" in err
    assert not out.exists()


@pytest.mark.parametrize(
    "extra, message",
    [
        (["-o", "r.txt"], "gbec record writes an NDI Track CSV: give -o NAME.csv"),
        (["-o", "nodir/r.csv"], "does not exist"),
        (["-o", "r.csv", "--tool", "tms_holder"], "needs both --tool"),
        (["-o", "r.csv", "--frames", "0"], "--frames must be a positive number"),
        (["-o", "r.csv", "--duration", "-1"], "--duration must be a positive number"),
        (["-o", "r.csv", "--probe", MARKER], "name the same stream"),
        (["-o", "r.csv", "--probe", "ThisNameIsLongerThan20"], "at most 20"),
    ],
)
def test_record_refuses_bad_options_before_connecting(tmp_path, capsys, monkeypatch, extra, message):
    monkeypatch.chdir(tmp_path)
    args = ["record", "--igtl", f"127.0.0.1:{free_port()}", "--marker", MARKER, "--probe", PROBE] + extra
    assert main(args) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and "connect" not in err


def test_addresses():
    assert parse_address("127.0.0.1:18944") == ("127.0.0.1", 18944)
    assert parse_address("localhost") == ("localhost", 18944)
    assert parse_address("[::1]:5000") == ("::1", 5000)
    for bad in ("host:port", "host:0", "a:1:2", ":18944", "host:70000"):
        with pytest.raises(ValueError, match="--igtl"):
            parse_address(bad)


def test_without_pyigtl_gbec_record_says_what_to_install(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "pyigtl", None)  # import pyigtl raises ImportError
    assert main(["record", "--igtl", "127.0.0.1:1", "--marker", MARKER, "--probe", PROBE,
                 "-o", str(tmp_path / "r.csv")]) == 2
    assert "pip install gbec[live]" in capsys.readouterr().err
    result = tmp_path / "r.json"
    gbec.io.write_json(result, np.eye(4))
    assert main(["convert", str(result), "--send-igtl", "127.0.0.1:1"]) == 2
    assert "pip install gbec[live]" in capsys.readouterr().err


# -- the wire and the frame clock, without sockets -------------------------------------------


def test_the_reader_parses_every_message_whatever_pieces_the_bytes_come_in():
    msgs = [transform(MARKER, pose(i), BASE_TIME + i / RATE_HZ) for i in range(5)]
    msgs.append(transform(PROBE, pose(9), BASE_TIME, TransformStatus="OUT_OF_VIEW"))
    data = b"".join(m.pack() for m in msgs)
    for piece in (1, 7, 58, 59, 1000):
        reader = MessageReader()
        got = []
        for k in range(0, len(data), piece):
            got += reader.feed(data[k:k + piece])
        assert [(g.device, g.timestamp) for g in got] == [(m.device_name, pytest.approx(m.timestamp, abs=1e-6)) for m in msgs]
        assert reader.pending_bytes == 0
        T, status = pose_from_message(got[2], 3)
        assert status == "OK" and np.max(np.abs(T - pose(2))) < 2e-4
        np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-15)  # made exactly orthonormal
        assert pose_from_message(got[5], 1) == (None, "OUT_OF_VIEW")
    corrupt = bytearray(msgs[0].pack())
    corrupt[-1] ^= 1
    (m,) = MessageReader().feed(bytes(corrupt))
    with pytest.raises(StreamError, match="CRC"):
        pose_from_message(m, 1)
    with pytest.raises(StreamError, match="malformed OpenIGTLink header"):
        MessageReader().feed(b"\xff" * 100)


def test_transform_status_from_plus_metadata():
    assert transform_status({}) == "OK"
    assert transform_status({"TransformStatus": "OK", "TransformValid": "1"}) == "OK"
    assert transform_status({"TransformStatus": "MISSING"}) == "MISSING"
    assert transform_status({"TransformValid": "false"}) == "INVALID"
    assert transform_status({"TransformValid": "0", "TransformStatus": "OUT_OF_VIEW"}) == "OUT_OF_VIEW"


def test_frame_clock_rules():
    c = FrameClock(["a", "b"])
    T = np.eye(4)
    t = BASE_TIME
    assert c.add("a", t, 0.0, T) == 0
    assert c.add("b", t, 0.030, T) == 0          # (a) same timestamp: same frame, however late
    assert c.add("b", t + 0.0002, 0.0301, T) == 1  # b is in frame 0 already: a new frame
    assert c.add("a", t + 0.0004, 0.0303, T) == 1  # (b) within the window in time and arrival
    assert c.add("a", t + 0.0004, 0.0304, T) == 2  # a again
    assert c.add("b", t + 0.1, 0.0305, T) == 3     # timestamps apart: a new frame
    assert c.add("a", 0.0, 0.5, T) == 4            # no timestamp: arrival alone ...
    assert c.add("b", 0.0, 0.502, None, "MISSING") == 4
    assert c.add("a", 0.0, 0.6, T) == 5            # ... and no frames filled
    s = c.streams()
    np.testing.assert_array_equal(s["a"].valid, [True, True, True, False, True, True])
    np.testing.assert_array_equal(s["b"].valid, [True, True, False, True, False, False])
    assert list(s["b"].status) == ["OK", "OK", "Missing", "OK", "MISSING", "Missing"]
    assert c.counts()["b"] == {"received": 4, "expected": 6, "valid": 3} and c.filled_frames == 0


def test_frame_clock_fills_steps_in_the_timestamps_once_it_knows_the_period():
    c = FrameClock(["a"])
    P = 1 / RATE_HZ
    for i in range(MIN_INTERVALS + 1):
        c.add("a", BASE_TIME + i * P, i * P, np.eye(4))
    assert c.period_s == pytest.approx(P)
    j = MIN_INTERVALS + 4                       # 3 frames with nothing
    assert c.add("a", BASE_TIME + j * P, j * P, np.eye(4)) == j
    s = c.streams()["a"]
    assert list(np.flatnonzero(~s.valid)) == [j - 3, j - 2, j - 1] and c.filled_frames == 3
    np.testing.assert_allclose(s.time, BASE_TIME + np.arange(j + 1) * P, atol=1e-9)
    off = FrameClock(["a"], fill_gaps=False)
    for i in list(range(MIN_INTERVALS + 1)) + [j]:
        off.add("a", BASE_TIME + i * P, i * P, np.eye(4))
    assert off.num_frames == MIN_INTERVALS + 2
    assert FrameClock(["a"], rate_hz=100.0).window == pytest.approx(0.005)
    assert FrameClock(["a"], rate_hz=500.0).window == pytest.approx(0.001)  # at most half a period


@pytest.mark.parametrize("stamps", ["plus", "slicer"])
def test_frame_clock_on_the_simulated_stream(session, stamps):
    """PLUS stamps both tools of a frame alike; a sender that stamps each message itself
    (Slicer) sends them within a fraction of a millisecond: both give the simulated frames."""
    n = session["n"]
    c = FrameClock([MARKER, PROBE])
    jitter = np.random.default_rng(5).uniform(0, 0.002, size=n)  # when each frame's messages go out
    for i in range(n):
        ts = BASE_TIME + i / RATE_HZ
        for k, (name, s, send) in enumerate(((MARKER, session["marker"], session["send_m"]),
                                             (PROBE, session["probe"], session["send_p"]))):
            if send[i]:
                own = ts + (0.0003 * k if stamps == "slicer" else 0.0)
                c.add(name, own, i / RATE_HZ + jitter[i] + 0.0002 * k, s.T[i])
    s = c.streams()
    assert c.num_frames == n and c.filled_frames == np.count_nonzero(~session["send_m"] & ~session["send_p"]) >= 3
    np.testing.assert_array_equal(s[MARKER].valid, session["send_m"])
    np.testing.assert_array_equal(s[PROBE].valid, session["send_p"])


# -- the live view ----------------------------------------------------------------------------


def _view_session(tmp_path, model: str, seed: int = 3):
    tool = resolve_tool("tms_holder")
    m = load_error_model(model).with_values({("operator", "gap_frames"): GAP, ("operator", "shortfall_mm"): [0.0, 3.0]})
    sess = VirtualLab(tool, m, seed).gbec_session(tmp_path, 0)
    marker, probe = sess.streams
    return tool, {"marker": marker, "probe": probe}, sess.truth


def test_the_view_measures_where_each_trace_stops_noise_free(tmp_path):
    tool, streams, truth = _view_session(tmp_path, "ideal")
    last = truth["features"]["G8"]["frames"][1] + GAP
    cut = {k: s.between(None, last) for k, s in streams.items()}
    st = live_status(tool, cut, "marker", "probe", truth["tip_used_mm"])
    assert [f.state for f in st.features] == ["traced"] * 8 and st.calibration is not None
    for f in st.features:
        t = truth["features"][f.name]
        assert f.points == 52
        assert f.short_of_start_mm == pytest.approx(t["shortfall_start_mm"], abs=1e-9)
        assert f.short_of_end_mm == pytest.approx(t["shortfall_end_mm"], abs=1e-9)
    np.testing.assert_allclose(st.calibration.T_eff_marker, truth["T_eff_marker"], atol=1e-9)
    g = next(f for f in st.features if f.name == "G3")
    assert f"  G3: traced, 52 points, {g.short_of_end_mm:.1f} mm short of the end" in st.lines()


def test_the_view_with_tracker_noise(tmp_path):
    tool, streams, truth = _view_session(tmp_path, "vicra")
    st = live_status(tool, streams, "marker", "probe", truth["tip_used_mm"], contents="both")
    assert all(f.state in ("traced", "touched") for f in st.features) and st.extra_pieces == 0
    for f in st.features:
        t = truth["features"][f.name]
        if f.kind == "groove":  # the extreme points of a trace carry the noise (vicra: 0.25 mm RMS)
            assert abs(f.short_of_start_mm - t["shortfall_start_mm"]) < 1.0
            assert abs(f.short_of_end_mm - t["shortfall_end_mm"]) < 1.0
        else:
            assert f.distance_mm < 1.0 and f.describe().startswith(f"{f.name}: touched, 20 points, ")


def test_the_view_while_tracing(tmp_path):
    tool, streams, truth = _view_session(tmp_path, "ideal")
    g1, g3 = truth["features"]["G1"]["frames"], truth["features"]["G3"]["frames"]
    during = {k: s.between(None, g3[0] + 20) for k, s in streams.items()}
    st = live_status(tool, during, "marker", "probe", truth["tip_used_mm"])
    assert [f.state for f in st.features] == ["traced", "traced", "tracing"] + ["not traced"] * 5
    g = st.features[2]
    assert g.points == 21 and g.short_of_end_mm > 10  # still on its way to the end
    assert "  G3: tracing, 21 points" in "\n".join(st.lines()) and "  G4: not traced" in st.lines()
    first = {k: s.between(None, g1[1] + 2) for k, s in streams.items()}
    st = live_status(tool, first, "marker", "probe", truth["tip_used_mm"])
    assert st.calibration is None and st.lines()[2].startswith("provisional calibration: not yet")
    assert st.features[0].state == "tracing" and st.features[0].short_of_end_mm is None
    empty = {k: s.between(None, 5) for k, s in streams.items()}
    st = live_status(tool, empty, "marker", "probe", truth["tip_used_mm"])
    assert st.lines()[1] == "probe probe: not tracked now (Missing), in 0 of 6 frames"
    assert st.lines()[2] == "provisional calibration: after the first features are traced"


def test_the_view_warns_of_more_pieces_than_features(tmp_path):
    tool, streams, truth = _view_session(tmp_path, "ideal")
    st = live_status(tool, streams, "marker", "probe", truth["tip_used_mm"], contents="grooves")
    assert st.extra_pieces == 16 and "gbec calibrate --tracker will refuse" in st.lines()[-1]


def test_the_terminal_view_shows_the_same_lines(tmp_path):
    from rich.console import Console

    tool, streams, truth = _view_session(tmp_path, "ideal")
    st = live_status(tool, streams, "marker", "probe", truth["tip_used_mm"], contents="both", header=["head"])
    buf = io.StringIO()
    Console(file=buf, width=400, color_system=None).print(rich_view(st.styled_lines()))
    assert buf.getvalue().splitlines() == st.lines()
    assert st.lines()[0] == "head"


# -- sending the result ----------------------------------------------------------------------


def _received(server: Server, name: str, timeout: float = 5.0):
    msg = server.igtl.wait_for_message(name, timeout=timeout)
    assert msg is not None, f"the server received no {name!r} within {timeout} s"
    return msg


def test_calibrate_sends_the_result_to_slicer(servers, tmp_path, capsys):
    server = servers()
    sess = VirtualLab(resolve_tool("tms_holder"), load_error_model("vicra"), 2).gbec_session(tmp_path, 0)
    res = tmp_path / "result.json"
    assert main(["calibrate", "--tool", "tms_holder", "--session", str(sess.files["session"]), "-o", str(res),
                 "--send-igtl", server.address]) == 0
    out = capsys.readouterr().out
    assert f"sent T_eff_marker to {server.address} as the OpenIGTLink TRANSFORM 'MarkerToEff' (mm)" in out
    msg = _received(server, "MarkerToEff")
    T = gbec.io.read_transform(res)
    np.testing.assert_allclose(msg.matrix, T, atol=1e-4, rtol=0)  # float32 on the wire
    assert abs(msg.timestamp - time.time()) < 60
    server = servers()
    assert main(["calibrate", "--tool", "tms_holder", "--session", str(sess.files["session"]), "--json",
                 "--send-igtl", server.address, "--send-name", "CoilToEff"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["sent_openigtlink"] == {"address": server.address, "device_name": "CoilToEff", "transform": "T_eff_marker",
                                     "units": "mm"}
    np.testing.assert_allclose(_received(server, "CoilToEff").matrix, T, atol=1e-4, rtol=0)


def test_convert_sends_a_result_file(servers, tmp_path, capsys):
    server = servers()
    T = gbec.sim.random_transform(np.random.default_rng(4))
    res = tmp_path / "r.txt"
    gbec.io.write_txt(res, T)
    assert main(["convert", str(res), "--send-igtl", server.address]) == 0
    assert "as the OpenIGTLink TRANSFORM 'MarkerToEff'" in capsys.readouterr().out
    np.testing.assert_allclose(_received(server, "MarkerToEff").matrix, T, atol=1e-4, rtol=0)
    server = servers()
    send_transform("127.0.0.1", server.port, T, "Direct")
    np.testing.assert_allclose(_received(server, "Direct").matrix, T, atol=1e-4, rtol=0)


def test_sending_errors(tmp_path, capsys):
    res = tmp_path / "r.txt"
    gbec.io.write_txt(res, np.eye(4))
    port = free_port()
    out = tmp_path / "out.json"
    assert main(["convert", str(res), "-o", str(out), "--send-igtl", f"127.0.0.1:{port}"]) == 2
    assert f"cannot connect to 127.0.0.1:{port}: connection refused" in capsys.readouterr().err
    assert not out.exists()  # connected before writing: nothing written
    assert main(["convert", str(res), "-o", str(out), "--send-name", "X"]) == 2
    assert "add --send-igtl" in capsys.readouterr().err
    assert main(["convert", str(res), "--send-igtl", f"127.0.0.1:{port}", "--send-name", "A" * 21]) == 2
    assert "at most 20" in capsys.readouterr().err
    assert main(["convert", str(res)]) == 2
    assert "give an output" in capsys.readouterr().err
    csv = tmp_path / "t.csv"
    gbec.io.write_ndi_track(csv, [PoseStream("m", np.arange(2), None, np.stack([np.eye(4)] * 2), np.ones(2, bool),
                                             np.array(["OK", "OK"]), np.full(2, np.nan))])
    assert main(["convert", str(csv), "-o", str(tmp_path / "o.csv"), "--send-igtl", f"127.0.0.1:{port}"]) == 2
    assert "--send-igtl is for transform files" in capsys.readouterr().err
    with pytest.raises(ValueError, match="not a rigid transform"):
        send_transform("127.0.0.1", port, np.diag([2.0, 1.0, 1.0, 1.0]))
