"""The MAVLink side of the driver (ROS-free): the ground station ArduSub takes pilot
input from, over pymavlink, with the failure rules (rules.py), the boot clock
(clock.py) and the mixer inverse (mixer.py).

``ArduSubLink(url, ...)`` opens the connection (pymavlink's connection strings:
``udpin:HOST:PORT``, ``udpout:HOST:PORT``, ``tcp:HOST:PORT``, a serial device),
then two threads:

* receive: HEARTBEAT (mode, armed; the rules' link), ATTITUDE_QUATERNION and
  LOCAL_POSITION_NED (an odometry sample per attitude, the position carried to
  the attitude's time: ``on_odometry``),
  SERVO_OUTPUT_RAW, STATUSTEXT, COMMAND_ACK, TIMESYNC;
* send, every 1 / ``rate`` s: the rules' timeouts, RC_CHANNELS_OVERRIDE (neutral
  unless armed; the newest wrench through the method's channels, unless
  ``set_wrench`` sent it within the period: a new command goes out from the
  thread that delivers it, at once), a disarm while
  one is pending; every 1 s a HEARTBEAT (MAV_TYPE_GCS) and a TIMESYNC request;
  every 2 s, the stream requests (MAV_CMD_SET_MESSAGE_INTERVAL) of the streams
  whose measured rate is below 80 % of the asked one.

MAVLink 2 (``MAVLINK20=1`` before pymavlink is imported): channels 9-18 of
RC_CHANNELS_OVERRIDE, needed by pass-through, exist only in MAVLink 2.

``udpin`` (the default: BlueOS sends to the topside's port) is received here,
not by pymavlink's ``recv_match``: pymavlink's UDP server sends every message to
every address a datagram ever came from (a ground station that sent one
packet, a second vehicle) and adds those addresses from the receiving thread
while the sending one iterates them ("Set changed size during iteration",
which stopped the thread that sent). Here each datagram is parsed on its
own (one parser per sender, so two senders never interleave into one frame;
udpin.py),
and the driver sends only to the addresses the vehicle (``target_system``,
``target_component``) spoke from within ``link_timeout``: normally one. Two
at once (two vehicles with one sysid on the network) fail safe and refuse
arming, the neutral overrides and disarms going to both
(tests/test_ardusub_hostile.py).
"""
from __future__ import annotations

import collections
import math
import os
import threading
import time

os.environ.setdefault("MAVLINK20", "1")

import numpy as np  # noqa: E402

from . import mixer  # noqa: E402
from .clock import BootClock  # noqa: E402
from .rules import MANUAL, Rules, mode_name, sample_problem  # noqa: E402
from .udpin import Datagrams  # noqa: E402
from rov_description.frames import quat_to_R  # noqa: E402

MSG_ATT_Q, MSG_LPOS, MSG_SERVO = 31, 32, 36
METHODS = ("pilot", "passthrough")


class ArduSubLink:
    def __init__(self, url: str, *, thrusters, method: str = "pilot", sysid: int = 255,
                 compid: int = 190, target_system: int = 1, target_component: int = 1,
                 directions=None, rate: float = 50.0, stream_rate: float = 50.0,
                 cmd_timeout: float = 0.5, link_timeout: float = 2.5,
                 position_timeout: float = 1.0, on_odometry=None, clock=time.time,
                 log=None):
        if method not in METHODS:
            raise ValueError(f"method: one of {METHODS}, got {method!r}")
        from pymavlink import mavutil

        self.mavutil = mavutil
        self.m = mavutil.mavlink
        self.method = method
        self.tm = thrusters
        self.inverse = mixer.PilotInverse(thrusters, directions)
        self.pairs = self.inverse.pairs
        self.directions = self.inverse.directions
        self.target = (int(target_system), int(target_component))
        self.rate = float(rate)
        self.stream_rate = float(stream_rate)
        self.position_timeout = float(position_timeout)
        self.rules = Rules(cmd_timeout=cmd_timeout, link_timeout=link_timeout)
        self.bootclock = BootClock()
        self.on_odometry = on_odometry
        self.clock = clock              # the ROS clock's time (s); wall time by default
        self.log = log or (lambda level, text: None)
        self.conn = mavutil.mavlink_connection(url, source_system=int(sysid),
                                               source_component=int(compid),
                                               dialect="ardupilotmega", autoreconnect=True)
        self.lock = threading.RLock()
        self.send_lock = threading.Lock()
        self._stop = threading.Event()
        self.last_driving_sent = -1e9     # monotonic time of set_wrench's last override
        self._threads = []
        self.tau = np.zeros(6)
        self.tau_stamp = None
        #: the odometry's age (s: the ROS clock minus its stamp) where it goes: when this
        #: link hands it to ROS, when the command answering it arrives, and when the
        #: driving override with that command is sent (the last 500 of each)
        self.publish_ages = collections.deque(maxlen=500)
        self.arrival_ages = collections.deque(maxlen=500)
        self.ages = collections.deque(maxlen=500)
        self.last_channels = mixer.neutral_override(method == "passthrough")
        self.realised = np.zeros(6)
        self.lpos = None                # (boot_ms, pos ned, vel ned, local time received)
        self.servo = None
        self.last_statustext = ""
        self.statustexts = collections.deque(maxlen=20)
        self.acks: dict[int, tuple[int, float]] = {}
        self.rx_lock = threading.Lock()
        self.rx_times = {MSG_ATT_Q: collections.deque(), MSG_LPOS: collections.deque(),
                         MSG_SERVO: collections.deque()}
        self.last_stream_request = -1e9
        self.ts_pending: dict[int, float] = {}
        self.counts = collections.Counter()
        # udpin: received by udpin.Datagrams, sent to the vehicle's address(es) only
        # (module doc)
        self._udp_server = bool(isinstance(self.conn, mavutil.mavudp) and self.conn.udp_server)
        self.link_timeout = float(link_timeout)
        self.vehicle_addrs: dict = {}     # udpin: address -> monotonic time of its last message
        self._datagrams = Datagrams(lambda: type(self.conn.mav)(None), self.counts)
        if self._udp_server:
            self.conn.clients = set()
            self.conn.clients_last_alive = {}
        # the first allocation imports numba and loads the compiled kernels (seconds):
        # here, before the threads, not in the override loop (seen: the send thread
        # stalled for good importing numba while the ROS executor spun)
        self.channels_for(np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0]))

    # -- life cycle
    def start(self):
        for fn in (self._rx_loop, self._tx_loop):
            th = threading.Thread(target=fn, daemon=True, name=f"ardusub{fn.__name__}")
            th.start()
            self._threads.append(th)
        return self

    def close(self, neutral_for: float = 0.3):
        """Shutdown: neutral overrides and a disarm (repeated for ``neutral_for`` s),
        then the threads stop and the connection closes."""
        t = time.monotonic()
        with self.lock:
            self.rules.shutdown(t)
        end = t + neutral_for
        while time.monotonic() < end:
            self._send_override(mixer.neutral_override(self.method == "passthrough"))
            self._send_disarm()
            time.sleep(0.05)
        self._stop.set()
        for th in self._threads:
            th.join(timeout=1.0)
        try:
            self.conn.close()
        except OSError:
            pass

    # -- commands from ROS
    def set_wrench(self, tau_frd, stamp: float | None = None) -> bool:
        """The newest commanded body wrench (FRD, N and N m) and its stamp (s, the ROS
        clock: the odometry's measurement time it answers); False if refused (non-finite)."""
        tau = np.asarray(tau_frd, dtype=float)
        if tau.shape != (6,) or not np.all(np.isfinite(tau)):
            self.counts["rejected_command"] += 1
            return False
        with self.lock:
            self.tau = tau
            self.tau_stamp = stamp
            self.rules.command(time.monotonic())
            driving = self.rules.driving
            if stamp is not None and driving:
                self.arrival_ages.append(self.clock() - stamp)
        if driving:
            # sent from here, at once: handing it to the send thread cost a wake-up of
            # that thread (a scheduler slice on a loaded machine) on every command
            try:
                ch, real = self.channels_for(tau)
            except (ValueError, FloatingPointError):
                return True               # the send thread's next tick says neutral
            with self.lock:               # the rules may have left armed meanwhile
                if self.rules.driving and self.tau is tau:
                    self._send_override(ch)
                    self.last_channels, self.realised = ch, real
                    self.last_driving_sent = time.monotonic()
                    if stamp is not None:
                        self.ages.append(self.clock() - stamp)
        return True

    def position_ok(self) -> bool:
        lp = self.lpos
        return lp is not None and time.monotonic() - lp[3] < self.position_timeout

    def arm(self, timeout: float = 4.0) -> tuple[bool, str]:
        """Arm: refused without a position source or a link; MANUAL set and
        confirmed by the heartbeat, MAV_CMD_COMPONENT_ARM_DISARM acknowledged,
        armed confirmed by the heartbeat. A refusal carries ArduSub's STATUSTEXT."""
        t = time.monotonic()
        refusal = None
        if not self.position_ok():
            refusal = ("no position source: ArduSub sends no LOCAL_POSITION_NED (a DVL or "
                       "USBL is needed); odometry is not published and arming is refused")
        two = self.vehicle_conflict(t)
        if two:
            refusal = two
        with self.lock:
            refusal = self.rules.request_arm(t, refusal)
            n_text = len(self.statustexts)
        if refusal:
            return False, refusal
        deadline = t + timeout
        if self.rules.mode != MANUAL:
            self._send(self.conn.mav.command_long_send, *self.target,
                       self.m.MAV_CMD_DO_SET_MODE, 0,
                       self.m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MANUAL, 0, 0, 0, 0, 0)
            while self.rules.mode != MANUAL and time.monotonic() < deadline:
                time.sleep(0.02)
            if self.rules.mode != MANUAL:
                return self._arm_failed(f"the vehicle did not switch to MANUAL (mode "
                                        f"{mode_name(self.rules.mode)})", n_text)
        self.acks.pop(self.m.MAV_CMD_COMPONENT_ARM_DISARM, None)
        self._send(self.conn.mav.command_long_send, *self.target,
                   self.m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        while time.monotonic() < deadline:
            ack = self.acks.get(self.m.MAV_CMD_COMPONENT_ARM_DISARM)
            if ack is not None and ack[0] != self.m.MAV_RESULT_ACCEPTED:
                time.sleep(0.1)       # the reason's STATUSTEXT comes with (or just before) it
                return self._arm_failed(f"ArduSub refused to arm (result {ack[0]})", n_text)
            if self.rules.state == "armed":
                return True, "armed in MANUAL (acknowledged, confirmed by the heartbeat)"
            if self.rules.state in ("no_link", "failsafe", "disarmed") and ack is not None:
                break
            time.sleep(0.02)
        return self._arm_failed("no confirmation of arming within "
                                f"{timeout:g} s", n_text)

    def _arm_failed(self, reason, n_text):
        texts = list(self.statustexts)[n_text:] if len(self.statustexts) >= n_text else []
        if texts:
            reason += ": " + "; ".join(texts)
        with self.lock:
            self.rules.arm_failed(time.monotonic(), reason)
        return False, reason

    def fault(self, reason: str) -> None:
        """A fault the driver saw outside the link (two publishers of the command):
        armed or arming -> failsafe, neutral overrides and a disarm at once."""
        with self.lock:
            was = self.rules.state
            self.rules.fault(time.monotonic(), reason)
            failed = self.rules.state == "failsafe" and was != "failsafe"
        if failed:
            self.log("warn", f"{was} -> failsafe: {reason}")
            self._send_override(mixer.neutral_override(self.method == "passthrough"))
            self._send_disarm()

    def disarm(self, reason: str = "disarm requested") -> tuple[bool, str]:
        with self.lock:
            self.rules.request_disarm(time.monotonic(), reason)
        self._send_override(mixer.neutral_override(self.method == "passthrough"))
        self._send_disarm()
        return True, f"disarmed ({reason}): neutral overrides and a disarm sent"

    # -- sending
    def _send(self, fn, *args):
        with self.send_lock:
            try:
                fn(*args)
            except Exception as exc:  # noqa: BLE001 - OSError, and whatever pymavlink raises:
                # a send that fails must not stop the thread that sends the keep-alive
                self.counts["send_error"] += 1
                if not isinstance(exc, OSError):
                    self.counts["send_exception"] += 1

    def _send_override(self, ch):
        self._send(self.conn.mav.rc_channels_override_send, *self.target, *ch)
        self.counts["override"] += 1

    def _send_disarm(self):
        self._send(self.conn.mav.command_long_send, *self.target,
                   self.m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0)
        self.counts["disarm_sent"] += 1

    def channels_for(self, tau) -> tuple[list[int], np.ndarray]:
        """The 18 override values and the realised wrench (model) for a wrench."""
        if self.method == "pilot":
            ch6, _, real = self.inverse.solve(tau)
            return ch6 + [mixer.LEAVE, mixer.LEAVE] + [mixer.RELEASE_LOW] * 10, real
        pwm = mixer.passthrough_pwm(self.tm, tau, self.pairs, self.directions)
        out = mixer.neutral_override(True)
        out[8:16] = pwm
        return out, mixer.passthrough_realised(self.tm, pwm, self.pairs, self.directions)

    def _tx_loop(self):
        period = 1.0 / self.rate
        self._nxt = time.monotonic()
        self._next_hb = 0.0
        while not self._stop.is_set():
            try:
                self._tx_tick(period)
            except Exception as exc:  # noqa: BLE001 - the keep-alive thread never stops:
                # an error in a tick fails safe (neutral, disarm) and the next tick runs
                self.counts["tx_error"] += 1
                now = time.monotonic()
                with self.lock:
                    self.rules.fault(now, f"error in the send thread: {exc!r}")
                    disarm = self.rules.disarm_due(now)
                try:
                    self._send_override(mixer.neutral_override(self.method == "passthrough"))
                    if disarm:
                        self._send_disarm()
                    self.log("warn", f"send thread: {exc!r}; fail safe (neutral, disarm)")
                except Exception:  # noqa: BLE001
                    pass
                self._nxt = time.monotonic() + period
                self._stop.wait(period)

    def _tx_tick(self, period):
        now = time.monotonic()
        with self.lock:
            before = self.rules.state
            self.rules.tick(now)
            if self.rules.state != before:
                self.log("warn", f"{before} -> {self.rules.state}: {self.rules.reason}")
            driving = self.rules.driving
            tau = self.tau.copy()
            tau_stamp = self.tau_stamp
            disarm = self.rules.disarm_due(now)
            # a command sent by set_wrench within the period is the keep-alive
            fresh = driving and now - self.last_driving_sent < 0.9 * period
        if fresh:
            pass
        elif driving:
            try:
                ch, real = self.channels_for(tau)
            except (ValueError, FloatingPointError):
                ch, real = mixer.neutral_override(self.method == "passthrough"), np.zeros(6)
        else:
            ch, real = mixer.neutral_override(self.method == "passthrough"), np.zeros(6)
        if not fresh:
            with self.lock:
                if self.rules.driving == driving:   # else: the next tick sends it
                    self._send_override(ch)
                    self.last_channels, self.realised = ch, real
                    if driving and tau_stamp is not None:
                        self.ages.append(self.clock() - tau_stamp)
        if disarm:
            self._send_disarm()
        if now >= self._next_hb:
            self._next_hb = now + 1.0
            self._send(self.conn.mav.heartbeat_send, self.m.MAV_TYPE_GCS,
                       self.m.MAV_AUTOPILOT_INVALID, 0, 0, self.m.MAV_STATE_ACTIVE)
            ts = time.monotonic_ns()
            self.ts_pending[ts] = time.monotonic()
            while len(self.ts_pending) > 10:
                self.ts_pending.pop(next(iter(self.ts_pending)))
            self._send(self.conn.mav.timesync_send, 0, ts)
        if now - self.last_stream_request >= 2.0 and self.rules.state != "no_link":
            self.last_stream_request = now
            self._request_streams(now)
        self._nxt += period
        delay = self._nxt - time.monotonic()
        if delay < -0.2:
            self._nxt = time.monotonic()
        # every period: the keep-alive ArduSub's pilot-input failsafe needs (a new
        # command goes out at once from set_wrench)
        self._stop.wait(max(0.0, delay))

    def stream_rates(self, now=None) -> dict:
        now = time.monotonic() if now is None else now
        out = {}
        with self.rx_lock:
            for mid, dq in self.rx_times.items():
                while dq and now - dq[0] > 2.0:
                    dq.popleft()
                # over the last 2 s, or since the stream's first sample when that is later
                out[mid] = len(dq) / max(0.25, now - dq[0]) if dq else 0.0
        return out

    def _request_streams(self, now):
        rates = self.stream_rates(now)
        want = {MSG_ATT_Q: self.stream_rate, MSG_LPOS: self.stream_rate, MSG_SERVO: 5.0}
        for mid, hz in want.items():
            if rates.get(mid, 0.0) < 0.8 * hz:
                self._send(self.conn.mav.command_long_send, *self.target,
                           self.m.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mid, 1e6 / hz, 0, 0, 0, 0, 0)
                self.counts["stream_request"] += 1

    # -- receiving
    def _rx_loop(self):
        while not self._stop.is_set():
            if self._udp_server:
                try:
                    got = self._datagrams.read(self.conn.port)
                except Exception as exc:  # noqa: BLE001 - never stop receiving
                    self.counts["receive_error"] += 1
                    got = ()
                    if not isinstance(exc, OSError):
                        self.log("warn", f"MAVLink receive: {exc!r}")
                    time.sleep(0.05)
            else:
                try:
                    msg = self.conn.recv_match(blocking=True, timeout=0.05)
                except Exception as exc:  # noqa: BLE001 - OSError, and pymavlink's own
                    self.counts["receive_error"] += 1
                    if not isinstance(exc, OSError):
                        self.log("warn", f"MAVLink receive: {exc!r}")
                    time.sleep(0.05)
                    continue
                got = () if msg is None else ((msg, None),)
            for msg, addr in got:
                try:
                    self._handle(msg, addr)
                except Exception as exc:  # noqa: BLE001 - a bad message must not stop the link
                    self.counts["bad_message"] += 1
                    try:
                        self.log("warn", f"MAVLink message {msg.get_type()} not handled: {exc}")
                    except Exception:  # noqa: BLE001
                        pass

    def _vehicle_address(self, addr, now):
        """udpin: the vehicle spoke from ``addr``: sends go to the addresses it spoke
        from within link_timeout; a second one at once fails safe (module doc)."""
        known = addr in self.vehicle_addrs
        self.vehicle_addrs[addr] = now
        for a, t in list(self.vehicle_addrs.items()):
            if now - t > self.link_timeout:
                del self.vehicle_addrs[a]
        if not known:
            with self.send_lock:
                self.conn.clients = set(self.vehicle_addrs)
                self.conn.clients_last_alive = {a: time.time() for a in self.vehicle_addrs}
            two = self.vehicle_conflict(now)
            if two:
                self.counts["vehicle_address_conflict"] += 1
                with self.lock:
                    self.rules.fault(now, two)
                self.log("warn", two)
        elif len(self.conn.clients) != len(self.vehicle_addrs):
            with self.send_lock:
                self.conn.clients = set(self.vehicle_addrs)
                self.conn.clients_last_alive = {a: time.time() for a in self.vehicle_addrs}

    def vehicle_conflict(self, now=None) -> str | None:
        """udpin: why the vehicle is not one (it spoke from two addresses within
        link_timeout), or None."""
        now = time.monotonic() if now is None else now
        alive = sorted(f"{a[0]}:{a[1]}" for a, t in list(self.vehicle_addrs.items())
                       if now - t <= self.link_timeout)
        if len(alive) < 2:
            return None
        return (f"system {self.target[0]} component {self.target[1]} speaks from "
                f"{len(alive)} addresses ({', '.join(alive)}) within {self.link_timeout:g} s: "
                "two vehicles with one sysid, or a second route; fail safe, arming refused")

    def _handle(self, msg, addr=None):
        t = msg.get_type()
        # the autopilot only: another component of system 1 (a camera's or the companion's
        # heartbeat, a gimbal's attitude) is not the vehicle's state
        if (msg.get_srcSystem(), msg.get_srcComponent()) != self.target:
            return
        now = time.monotonic()
        if addr is not None:
            self._vehicle_address(addr, now)
        if t == "HEARTBEAT":
            if msg.type == self.m.MAV_TYPE_GCS:
                return
            armed = bool(msg.base_mode & self.m.MAV_MODE_FLAG_SAFETY_ARMED)
            two = addr is not None and self.vehicle_conflict(now)
            with self.lock:
                before = self.rules.state
                self.rules.heartbeat(now, int(msg.custom_mode), armed)
                if two:   # one vehicle's 'disarmed' says nothing of the other: disarm both
                    self.rules.disarm_pending = True
                if self.rules.state != before:
                    self.log("info" if self.rules.state in ("armed", "disarmed") else "warn",
                             f"{before} -> {self.rules.state}: {self.rules.reason}")
        elif t == "ATTITUDE_QUATERNION":
            self._boot(msg.time_boot_ms, now)
            with self.rx_lock:
                self.rx_times[MSG_ATT_Q].append(now)
            self._odometry(msg, now)
        elif t == "LOCAL_POSITION_NED":
            self._boot(msg.time_boot_ms, now)
            with self.rx_lock:
                self.rx_times[MSG_LPOS].append(now)
            self.lpos = (msg.time_boot_ms, np.array([msg.x, msg.y, msg.z]),
                         np.array([msg.vx, msg.vy, msg.vz]), now)
        elif t == "SERVO_OUTPUT_RAW":
            with self.rx_lock:
                self.rx_times[MSG_SERVO].append(now)
            self.servo = [getattr(msg, f"servo{i}_raw") for i in range(1, 17)]
        elif t == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
            text = text.rstrip("\x00")
            self.last_statustext = text
            self.statustexts.append(text)
            self.log("warn" if msg.severity <= 4 else "info", f"ArduSub: {text}")
        elif t == "COMMAND_ACK":
            self.acks[msg.command] = (msg.result, now)
        elif t == "TIMESYNC":
            if msg.tc1 != 0:
                t1 = self.ts_pending.pop(msg.ts1, None)
                if t1 is not None:
                    # on the ROS clock: the midpoint shifted by (ROS - monotonic)
                    shift = self.clock() - time.monotonic()
                    self.bootclock.timesync(t1 + shift, now + shift, msg.tc1)

    def _boot(self, boot_ms, now):
        local = now + (self.clock() - time.monotonic())
        if self.bootclock.observe(boot_ms, local):
            with self.lock:
                self.rules.reboot(now)
            self.lpos = None
            self.last_stream_request = -1e9
            self.log("warn", "the autopilot rebooted (its boot clock went back): fail safe, "
                             "disarm; streams asked again")

    def _odometry(self, att, now):
        """One odometry sample per attitude, stamped with the attitude's boot time
        on the ROS clock (its measurement time), with the newest position carried to
        that time along its own NED velocity: ArduSub schedules each stream on its own,
        so the position was measured up to a stream period before or after the
        attitude (tests/test_ardusub_link.py
        test_odometry_position_at_the_attitudes_time). The age at publication is
        kept for the diagnostics."""
        if self.on_odometry is None:
            return
        lp = self.lpos
        if lp is None or now - lp[3] > self.position_timeout:
            self.counts["odometry_without_position"] += 1
            return
        stamp = self.bootclock.to_local(att.time_boot_ms)
        if stamp is None or not math.isfinite(stamp):
            return
        # never after its arrival: a sample is measured before it is received, and the
        # offset's error (up to half a TIMESYNC round trip, more on a loaded machine)
        # must not stamp it in the future
        stamp = min(stamp, now + (self.clock() - time.monotonic()))
        q = np.array([att.q1, att.q2, att.q3, att.q4], dtype=float)
        w = np.array([att.rollspeed, att.pitchspeed, att.yawspeed], dtype=float)
        bad = sample_problem(lp[1], lp[2], q, w)   # NaN, |q| off 1, 1e30 m: not odometry
        if bad is not None:
            self.counts["rejected_sample"] += 1
            return
        q = q / float(np.linalg.norm(q))
        dt = (int(att.time_boot_ms) - int(lp[0])) * 1e-3
        pos = lp[1] + lp[2] * min(max(dt, -self.position_timeout), self.position_timeout)
        v_body = quat_to_R(q).T @ lp[2]
        self.on_odometry(stamp, pos, q, v_body, w)
        self.publish_ages.append(self.clock() - stamp)

    # -- diagnostics
    def status(self) -> dict:
        now = time.monotonic()
        r = self.rules
        rates = self.stream_rates(now)
        with self.lock:
            return {
                **r.status(),
                "rate.ATTITUDE_QUATERNION": rates[MSG_ATT_Q],
                "rate.LOCAL_POSITION_NED": rates[MSG_LPOS],
                "rate.SERVO_OUTPUT_RAW": rates[MSG_SERVO],
                "position": self.position_ok(),
                "time.offset": self.bootclock.offset,
                "time.jitter": self.bootclock.jitter,
                "time.source": self.bootclock.source,
                "time.reboots": self.bootclock.reboots,
                "statustext": self.last_statustext,
                "method": self.method,
                "override": list(self.last_channels),
                "realised_wrench": self.realised.tolist(),
                "servo_output_raw": list(self.servo) if self.servo else [],
                "odometry.age_at_publish_median_ms": _median_ms(self.publish_ages),
                "command.age_at_arrival_median_ms": _median_ms(self.arrival_ages),
                "command.odom_age_median_ms": _median_ms(self.ages),
                "counts": dict(self.counts),
                **({"vehicle_addresses": sorted(f"{a[0]}:{a[1]}" for a in self.vehicle_addrs)}
                   if self._udp_server else {}),
            }


def _median_ms(ages):
    return float(np.median(ages)) * 1e3 if ages else None
