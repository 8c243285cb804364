"""Hostile inputs, round 3: one test named after each defect found, each failing
on the code before its fix. The nodes' decode -> core path is also fuzzed
(tests/test_fuzz_realtime.py)."""
from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest
from rcl_interfaces.msg import ParameterType

from conftest import signal_and_time, wait_for
from test_nodes import BIN, controller_args, driver, wrench  # noqa: F401 (fixture)
from test_vehicle_path import GAP, arm, armed, sender, set_param, stats_of  # noqa: F401

# ---- 1., 2. freshness and arming judged on accepted odometry --------------------------


def test_rejected_odometry_zeroes_the_command_after_timeout(procs, driver, armed):
    """A stream stamped now whose values the core rejects (w = 2, w = 1.3, the zero
    quaternion, an overflowing twist) holds the last command for at most the
    timeout (0.4 s here), then zero, as NaN and future stamps do."""
    p, send, stats = armed
    for _ in range(3):
        send()
        time.sleep(GAP)
    t_good = time.monotonic()
    assert any(wrench(m).any() for _, m in driver.commands()), "nothing non-zero commanded"
    bad = [dict(quat=(2.0, 0, 0, 0)), dict(quat=(1.3, 0, 0, 0)), dict(quat=(0, 0, 0, 0)),
           dict(quat=(0.7071, 0, 0.7071, 0), nu=(0, 0, 0, 0, 1.7e308, 1.7e308))]
    t_end = t_good + 1.4
    i = 0
    while time.monotonic() < t_end:
        send(**bad[i % len(bad)])
        i += 1
        time.sleep(0.05)
    late = [m for t, m in driver.commands() if t > t_good + 0.4 + 0.2]
    assert late, "no command while the rejected stream came"
    assert all(not wrench(m).any() for m in late), [wrench(m) for m in late if wrench(m).any()]
    st, _ = stats_of(procs, p, stats)
    assert st["rejected"].get("odometry", 0) >= i - 2, st


def test_arming_refused_without_valid_odometry(procs, driver, tmp_path):
    """Only w = 2 odometry (a fresh stamp, no unit quaternion) and a fresh
    reference: the arm is refused, naming why; valid odometry then arms."""
    p = procs.start(controller_args())
    assert wait_for(driver.matched, 20.0), "controller did not connect"
    send = sender(driver)
    r = arm(driver, send=lambda: send(quat=(2.0, 0, 0, 0)), tries=8)
    assert not r.success, r.message
    assert "valid odometry" in r.message and "/rov/odom" in r.message, r.message
    assert not any(wrench(m).any() for _, m in driver.commands())
    r = arm(driver, send=send)
    assert r.success, r.message
    procs.stop(p)


# ---- 3., 4. run-time parameters -------------------------------------------------------


def test_trajectory_node_refuses_a_non_finite_reference_at_run_time(procs, driver):
    from trajectory_msgs.msg import JointTrajectory

    refs = []
    driver.node.create_subscription(JointTrajectory, "/rov/reference", refs.append, 100)
    p = procs.start([str(BIN / "trajectory_node"), "--ros-args", "-p", "lockstep:=false",
                     "-p", "trajectory:=helix", "-p", "rate:=50.0"])
    assert wait_for(lambda: len(refs) > 3, 20.0), "no reference"
    r = set_param(driver, "helix.angular_rate", 1e308, node="trajectory_node")
    assert not r.successful and "non-finite" in r.reason, r.reason
    r = set_param(driver, "helix.depth_rate", 1e305, node="trajectory_node")
    assert not r.successful, r.reason
    n = len(refs)
    assert wait_for(lambda: len(refs) > n + 5, 10.0), "it stopped publishing"
    assert p.poll() is None
    for m in refs:
        pt = m.points[0]
        assert np.isfinite([*pt.positions, *pt.velocities, *pt.accelerations]).all()
    procs.stop(p)


def test_sim_node_refuses_use_sim_time_at_run_time(procs, driver):
    from nav_msgs.msg import Odometry

    odom = []
    driver.node.create_subscription(Odometry, "/rov/odom", odom.append, 100)
    p = procs.start([str(BIN / "sim_node"), "--ros-args", "-p", "lockstep:=false",
                     "-p", "control_period:=0.02"])
    assert wait_for(lambda: len(odom) > 3, 30.0), "no odometry"
    r = set_param(driver, "use_sim_time", True, ParameterType.PARAMETER_BOOL, node="sim_node")
    assert not r.successful and "use_sim_time" in r.reason, r.reason
    n = len(odom)
    assert wait_for(lambda: len(odom) > n + 10, 5.0), "odometry stopped"
    procs.stop(p)


# ---- 5. allocator_node on absurd finite wrenches ---------------------------------------


def test_allocator_survives_absurd_finite_wrenches(procs, rclpy_context, tmp_path):
    from rov_control.messages import wrench_to_msg
    from test_allocator_node import Peer

    stats = tmp_path / "alloc.json"
    p = procs.python("rov_control.allocator_node", "--ros-args", "-p", f"stats_file:={stats}")
    peer = Peer(rclpy_context)
    try:
        assert wait_for(peer.matched, timeout=30), "allocator_node did not come up"
        cases = [(1_000, [-1.79e308] * 6), (2_000, [1.7e308, -1.7e308] * 3),
                 (3_000, [1.7e308, -1.7e308, 1e-300, 0.0, -1.7e308, 5.0]),
                 (4_000, [10.0, 0, 0, 0, 0, 0])]
        for stamp, tau in cases:
            peer.pub.publish(wrench_to_msg(stamp, tau, "base_link_frd"))
        assert wait_for(lambda: all(peer.both(s) for s, _ in cases), timeout=20), \
            procs.output(p) if getattr(p, "_log_path", None) else ""
        assert p.poll() is None
        for stamp, _ in cases:
            assert np.isfinite(peer.forces[stamp].effort).all()
            assert np.isfinite(peer.pwms[stamp].position).all()
    finally:
        peer.close()
    rc, out = procs.stop(p)
    assert rc == 0 and "Traceback" not in out, out
    st = json.loads(stats.read_text())
    assert st["scaled"] == 3, st


# ---- 7., 8. start-up errors in one line -------------------------------------------------


@pytest.mark.parametrize("exe, args, words", [
    ("controller_node", ["cmd_topic:=/rov/odom"], ["cmd_topic", "odom_topic"]),
    ("controller_node", ["qos_overrides./rov/odom.subscription.depth:=-1"],
     ["qos_overrides./rov/odom.subscription.depth", "[1, 100,000]"]),
    ("controller_node", ["qos_overrides./rov/odom.subscription.reliability:=bogus"],
     ["reliability", "best_effort", "bogus"]),
    ("trajectory_node", ["lockstep:=false", "rate:=1e-300"], ["rate", "[0.01, 1000] Hz"]),
    ("trajectory_node", ["topic:=bad topic"], ["topic", "bad topic"]),
    ("trajectory_node", ["period:=1e300"], ["period", "[0, 3600]"]),
    ("trajectory_node", ["trajectory:=helix", "helix.angular_rate:=1e308"],
     ["non-finite", "angular_rate"]),
])
def test_node_startup_tracebacks_are_one_line(procs, exe, args, words):
    argv = [str(BIN / exe), "--ros-args"]
    for a in args:
        argv += ["-p", a]
    p = procs.start(argv)
    out, _ = p.communicate(timeout=30)
    assert p.returncode == 2, out
    assert "Traceback" not in out, out
    line = [ln for ln in out.splitlines() if ln.startswith(f"{exe}: error:")]
    assert len(line) == 1, out
    for w in words:
        assert w in line[0], out


# ---- rov-bringup: one line and exit 2, never a hang ------------------------------------
import os  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402


def _bringup(*args, env=None, timeout=60, cwd=None):
    return subprocess.run([sys.executable, "-m", "rov_bringup.commands.main", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, env=env, cwd=cwd)


def _one_line(r, *words, code=2):
    assert r.returncode == code, (r.returncode, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr, r.stderr
    lines = [ln for ln in r.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


@pytest.mark.parametrize("engine", ["batch", "graph"])
def test_duration_below_one_control_period_is_refused(engine, tmp_path):
    """--duration 1e-300 passed "> 0": the batch engine failed (AttributeError),
    the graph never ended. Now refused at once, naming the lower bound."""
    r = _bringup("run", "smoke", "--engine", engine, "--duration", "1e-300",
                 "--out", tmp_path / "o", timeout=30)
    _one_line(r, "duration", "at least one control period", "0.001 s")
    assert not (tmp_path / "o").exists()


def test_play_rate_bounds(run_bag):
    for rate in ("1e-300", "1e-9", "1e9"):
        r = _bringup("play", run_bag, "--rate", rate, timeout=30)
        _one_line(r, "--rate", "[0.01, 1000]")


@pytest.mark.parametrize("value", ["abc", "-5", "233"])
def test_vehicle_refuses_a_bad_ros_domain_id(value, tmp_path):
    env = dict(os.environ, ROS_DOMAIN_ID=value)
    r = _bringup("vehicle", "--duration", "1", "--out", tmp_path / "v", env=env, timeout=30)
    _one_line(r, "ROS_DOMAIN_ID", repr(value), "[0, 232]")
    assert not (tmp_path / "v").exists()


@pytest.mark.parametrize("cmd", ["play", "replay", "rov-analyze"])
def test_a_fifo_bag_file_is_refused_at_once(cmd, run_bag, tmp_path):
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text((Path(run_bag) / "metadata.yaml").read_text())
    os.mkfifo(bag / "bag_0.mcap")
    if cmd == "rov-analyze":
        r = subprocess.run([sys.executable, "-m", "rov_bringup.analysis.cli", str(bag),
                            "--out", str(tmp_path / "a")],
                           capture_output=True, text=True, timeout=30)
        assert "FIFO, not a regular file" in r.stdout + r.stderr, (r.stdout, r.stderr)
        assert "Traceback" not in r.stderr
        return
    args = [cmd, bag] + (["--out", tmp_path / "o"] if cmd == "replay" else [])
    r = _bringup(*args, timeout=30)
    _one_line(r, "FIFO, not a regular file")
    (bag / "metadata.yaml").unlink()     # an unfinalised bag: found by its name
    r = _bringup(*args, timeout=30)
    _one_line(r, "FIFO, not a regular file")


def test_play_never_imports_a_type_name_from_the_bag(tmp_path):
    from rov_bringup.bag.writer import BagWriter

    bag = tmp_path / "evil"
    with BagWriter(bag) as w:
        w.add_topic("/x", "this/msg/X", schema_text="int32 a\n")
        w.write("/x", b"\x00\x01\x00\x00\x07\x00\x00\x00", 1, 1)
    r = _bringup("play", bag, timeout=30)
    line = _one_line(r, "this/msg/X", "installed interface package")
    assert "Beautiful is better than ugly" not in r.stdout + r.stderr, line


def test_experiment_nested_10000_deep_is_one_line(tmp_path):
    f = tmp_path / "deep.yaml"
    f.write_text("a: " + "[" * 10_000 + "]" * 10_000 + "\n")
    r = _bringup("run", f, "--engine", "batch", "--out", tmp_path / "o", timeout=30)
    _one_line(r, "deep.yaml", "nested deeper than 64 levels")


def test_montecarlo_results_line_nested_100000_deep_is_one_line(tmp_path):
    (tmp_path / "results.jsonl").write_text("[" * 100_000 + "]" * 100_000 + "\n"
                                            + '{"run_id": 1}\n')
    r = subprocess.run([sys.executable, "-m", "rov_bringup.analysis.cli", "--montecarlo",
                        str(tmp_path), "--out", str(tmp_path / "a")],
                       capture_output=True, text=True, timeout=60)
    _one_line(r, "results.jsonl:1", "nested too deep")


def test_a_damaged_zstd_chunk_is_a_bag_error():
    """64 flipped bytes inside a zstd frame: zstandard's ZstdError reached play
    and replay as a traceback; the reader raises BagError (one line there)."""
    import zstandard
    from rov_bringup.bag.errors import BagError
    from rov_bringup.bag.reader import _decompress

    good = zstandard.ZstdCompressor().compress(bytes(range(256)) * 64)
    bad = bytearray(good)
    for i in range(8, min(72, len(bad))):
        bad[i] ^= 0xFF
    with pytest.raises(BagError, match="zstd chunk is damaged"):
        _decompress("zstd", bytes(bad), 256 * 64)
    assert _decompress("zstd", good, 256 * 64) == bytes(range(256)) * 64


def test_vehicle_arm_does_not_override_an_operator_disarm(procs, rclpy_context, tmp_path):
    """`vehicle --arm` retries its arm while the controller refuses (only w = 2
    odometry); an operator's disarm in that window must stick: with valid
    odometry afterwards, nothing arms the controller."""
    from std_msgs.msg import Header
    from std_srvs.srv import SetBool
    from conftest import call_service
    from rov_description.ros_params import armed_qos
    from test_nodes import Driver, odom_msg
    from test_vehicle_path import _time

    d = Driver(rclpy_context, name="hostile_driver", reference=False)
    armed = []
    d.node.create_subscription(Header, "/rov/armed", lambda m: armed.append(m.frame_id),
                               armed_qos())
    clock = d.node.get_clock()

    def odom(quat):
        d.pub_odom.publish(odom_msg(_time(clock.now().nanoseconds), (0, 0, 0), quat,
                                    (0, 0, 0, 0, 0, 0)))

    p = procs.start(["rov-bringup", "vehicle", "--arm", "--duration", "30", "--silence", "5",
                     "--out", str(tmp_path / "v")], log=tmp_path / "v.log")
    try:
        c = d.node.create_client(SetBool, "/controller_node/arm")
        assert wait_for(lambda: (odom((2.0, 0, 0, 0)) or True) and c.service_is_ready()
                        and d.pub_odom.get_subscription_count() >= 1, 60.0), procs.output(p)
        for _ in range(20):                  # the launcher retries; the controller refuses
            odom((2.0, 0, 0, 0))
            time.sleep(0.05)
        assert "armed" not in armed, armed
        r = call_service(c, SetBool.Request(data=False))
        assert r.success, r.message
        t_end = time.monotonic() + 2.5
        while time.monotonic() < t_end:      # valid odometry now: the retry would arm
            odom((1.0, 0, 0, 0))
            time.sleep(0.05)
        assert "armed" not in armed, (armed, procs.output(p))
        assert "disarmed by an operator" in procs.output(p), procs.output(p)
    finally:
        rc, out = procs.stop(p)
        d.close()
    assert rc in (0, 130), out


@pytest.mark.parametrize("address", ["bogus", "", "tcp://[::1", "http://127.0.0.1:8786",
                                     "tcp://127.0.0.1:99999"])
def test_a_malformed_scheduler_address_is_one_line_at_once(address, tmp_path):
    sweep = tmp_path / "s.yaml"
    sweep.write_text("base: smoke\nruns: 2\ndraws: {tc: {uniform: [1, 2]}}\n")
    t0 = time.monotonic()
    r = _bringup("sweep", sweep, "--out", tmp_path / "o", "--scheduler", address, timeout=60)
    took = time.monotonic() - t0
    _one_line(r, "--scheduler", "tcp://HOST:PORT")
    assert took < 15.0, took          # not the 21 s of a half-made client's close
    assert not (tmp_path / "o").exists()


def test_rov_analyze_on_a_full_disk_is_one_line(run_bag, tmp_path):
    """A figure that cannot be written (RLIMIT_FSIZE: EFBIG, as a full disk) ends
    in one line, exit 1, as run, replay, sweep and vehicle do."""
    import resource

    def limited():
        resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))

    r = subprocess.run([sys.executable, "-m", "rov_bringup.analysis.cli", str(run_bag),
                        "--out", str(tmp_path / "a")], capture_output=True, text=True,
                       timeout=120, preexec_fn=limited)
    _one_line(r, "cannot write the output", code=1)


class _SilentServer:
    """A TCP socket that accepts every connection and never sends a byte."""

    def __init__(self):
        import socket
        import threading

        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(16)
        self.port = self.sock.getsockname()[1]
        self.conns = []
        self._th = threading.Thread(target=self._accept, daemon=True)
        self._th.start()

    def _accept(self):
        while True:
            try:
                c, _ = self.sock.accept()
            except OSError:
                return
            self.conns.append(c)

    def close(self):
        for c in self.conns:
            c.close()
        self.sock.close()


@pytest.fixture
def silent_scheduler():
    s = _SilentServer()
    yield f"tcp://127.0.0.1:{s.port}"
    s.close()


def _sweep_file(tmp_path):
    sweep = tmp_path / "s.yaml"
    sweep.write_text("base: smoke\nruns: 2\ndraws: {tc: {uniform: [1, 2]}}\n")
    return sweep


def test_a_scheduler_that_accepts_and_never_answers_is_one_line_after_its_timeout(
        silent_scheduler, tmp_path):
    """distributed's Client bounds the TCP connect but not the handshake read that
    follows: against a socket that accepts and never answers the sweep never
    ended. Now: the documented one line (no answer within 10 s), exit 2, no folder."""
    r = _bringup("sweep", _sweep_file(tmp_path), "--out", tmp_path / "o",
                 "--scheduler", silent_scheduler, timeout=90)
    _one_line(r, "--scheduler", silent_scheduler, "no Dask scheduler answered within 10 s")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("after", [1.0, 12.0])
def test_sigint_stops_a_sweep_waiting_on_a_silent_scheduler_at_once(silent_scheduler, tmp_path,
                                                                     after):
    """SIGINT ``after`` s into the wait on the silent scheduler: the command ends
    within 5 s of it in one line, exit 130 (or it had already ended on its 10 s
    timeout, exit 2). Before: 12 s in, a TimeoutError traceback from the
    half-made client's close, 20 s after the SIGINT."""
    import signal

    p = subprocess.Popen([sys.executable, "-m", "rov_bringup.commands.main", "sweep",
                          str(_sweep_file(tmp_path)), "--out", str(tmp_path / "o"),
                          "--scheduler", silent_scheduler],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        # the command imports (seconds on a loaded machine), then waits on the socket
        assert wait_for(lambda: p.poll() is not None or len(_open_conns(p.pid)) > 0, 60.0)
        assert p.poll() is None, p.communicate()
        time.sleep(after)
        out, err, took = signal_and_time(p, signal.SIGINT)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    r = subprocess.CompletedProcess(p.args, p.returncode, out, err)
    if r.returncode == 2:
        _one_line(r, "no Dask scheduler answered within 10 s")
    else:
        _one_line(r, "interrupted", code=130)
    assert took < 5.0, took
    assert not (tmp_path / "o").exists()


def _open_conns(pid):
    """The TCP connections process ``pid`` holds open (its /proc/<pid>/fd sockets
    that /proc/net/tcp lists as established)."""
    import glob

    inodes = set()
    for fd in glob.glob(f"/proc/{pid}/fd/*"):
        try:
            link = os.readlink(fd)
        except OSError:
            continue
        if link.startswith("socket:["):
            inodes.add(link[8:-1])
    est = set()
    try:
        for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
            f = line.split()
            if f[3] == "01":            # ESTABLISHED
                est.add(f[9])
    except OSError:
        return []
    return sorted(inodes & est)


def _flip_chunk(src_bag, dst_bag, where: str, n: int = 64):
    """A copy of ``src_bag`` with ``n`` bytes flipped in its largest chunk (zstd, as
    the writer's default): at the start of the compressed frame (``header``:
    zstandard's ZstdError) or in its middle (``middle``: the data or its CRC);
    -> the chunk's byte offset."""
    import shutil

    from mcap.reader import make_reader

    shutil.copytree(src_bag, dst_bag)
    f = Path(dst_bag) / "bag_0.mcap"
    with open(f, "rb") as fh:
        chunks = make_reader(fh).get_summary().chunk_indexes
    c = max(chunks, key=lambda c: c.compressed_size)
    assert c.compression == "zstd", c.compression
    # Chunk record: opcode, length, start, end, uncompressed size, crc, compression, records
    data = c.chunk_start_offset + 1 + 8 + 8 + 8 + 8 + 4 + 4 + len(c.compression) + 8
    at = data + 4 if where == "header" else data + c.compressed_size // 2
    b = bytearray(f.read_bytes())
    for i in range(at, at + n):
        b[i] ^= 0xFF
    f.write_bytes(bytes(b))
    return c.chunk_start_offset


@pytest.mark.parametrize("where", ["header", "middle"])
@pytest.mark.parametrize("cmd", ["play", "replay"])
def test_play_and_replay_of_a_bag_with_64_flipped_bytes_in_a_chunk_is_one_line_exit_2(
        cmd, where, run_bag, tmp_path):
    """A project bag (zstd chunks) with 64 flipped bytes in a chunk: one line naming
    the file and the chunk, exit 2 (before: the BagError line with exit 1 and the
    advice for an output bag); replay's output bag, if begun, stays readable."""
    from rov_bringup.bag.reader import BagReader

    off = _flip_chunk(run_bag, tmp_path / "bad", where)
    args = [cmd, tmp_path / "bad"] + (["--out", tmp_path / "o"] if cmd == "replay" else [])
    r = _bringup(*args, timeout=120)
    line = _one_line(r, "bag_0.mcap", f"the chunk at byte {off} is damaged", code=2)
    if where == "header":
        assert "zstd chunk is damaged" in line, line
    if (tmp_path / "o" / "bag").exists():
        with BagReader(tmp_path / "o" / "bag") as rd:
            assert not rd.truncated, rd.notes


def test_rov_analyze_of_a_bag_with_64_flipped_bytes_in_a_chunk_names_the_damage(
        run_bag, tmp_path):
    """rov-analyze skips it (exit 1: nothing analysed, docs/analysis.md), saying the
    chunk is damaged, where it said the bag was truncated."""
    off = _flip_chunk(run_bag, tmp_path / "bad", "header")
    r = subprocess.run([sys.executable, "-m", "rov_bringup.analysis.cli", str(tmp_path / "bad"),
                        "--out", str(tmp_path / "a")], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 1, (r.stdout, r.stderr)
    assert "Traceback" not in r.stderr, r.stderr
    skipped = [ln for ln in r.stderr.splitlines() if ln.startswith("skipped ")]
    assert len(skipped) == 1, r.stderr
    assert f"the chunk at byte {off} is damaged" in skipped[0], skipped[0]
    assert "truncated" not in skipped[0], skipped[0]
