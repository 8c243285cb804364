"""A test double of ArduSub on a BlueROV2 Heavy, around the project's plant (a test helper).

    python tests/ardusub_double.py --connect udpout:127.0.0.1:14550 [--truth LOG.jsonl]
        [--run-for S] [--boot-time S] [--no-position] [--passthrough] [--seed N]

It speaks MAVLink 2 (pymavlink) as the vehicle (sysid 1, compid 1) over
loopback UDP, as BlueOS sends to the topside's 14550, and reproduces at the
MAVLink boundary what ArduSub does, each behaviour from the file of ArduSub's
source (ArduPilot/ardupilot) it was read in; written here, not copied:

* HEARTBEAT at 1 Hz: MAV_TYPE_SUBMARINE, MAV_AUTOPILOT_ARDUPILOTMEGA, armed in
  base_mode, custom_mode = the mode number (ArduSub/mode.h); boots in MANUAL.
* No stream until asked (every SRn_ rate 0, ArduSub/GCS_Mavlink.cpp): each
  message at the interval MAV_CMD_SET_MESSAGE_INTERVAL set (acknowledged,
  libraries/GCS_MAVLink/GCS_Common.cpp): ATTITUDE_QUATERNION, LOCAL_POSITION_NED
  (only with a position source), SERVO_OUTPUT_RAW, ATTITUDE.
* Its own boot clock (``boot_time``: seconds since its boot at start, arbitrary)
  in every time_boot_ms; TIMESYNC answered with the boot time in ns;
  ``reboot()`` restarts it from 0, disarmed, in MANUAL, with no streams.
* The sysid gate (ArduSub/GCS_MAVLink_Sub.cpp): RC_CHANNELS_OVERRIDE is taken only
  from SYSID_MYGCS (255) and for target system 1; the rest dropped silently.
  Override values (GCS_Common.cpp handle_rc_channels_override): channels 1-8
  65535 = leave unchanged, 0 = release; 9-18: 0 or 65535 = leave, 65534 =
  release. No RC receiver: a released channel keeps its last value
  (libraries/RC_Channel/RC_Channel.cpp), and so does a channel whose overrides
  stopped (RC_OVERRIDE_TIME changes nothing without a receiver).
* Arming (COMMAND_LONG MAV_CMD_COMPONENT_ARM_DISARM -> COMMAND_ACK;
  ArduSub/AP_Arming_Sub.cpp, libraries/AP_Arming): refused with a STATUSTEXT
  when the throttle channel (RC3) is off its trim; disarm always accepted.
  Modes by SET_MODE or MAV_CMD_DO_SET_MODE; ``set_mode()`` is a pilot
  switching it from another station.
* MANUAL (ArduSub/mode_manual.cpp): the channels' norm_input straight to the
  mixer, SUB_FRAME_VECTORED_6DOF with its two normalisations
  (libraries/AP_Motors/AP_Motors6DOF.cpp; this file's own ``_mix``), output
  1500 + 400 u truncated, 1100..1900; disarmed or in another mode, 1500.
  (Modes other than MANUAL are not modelled beyond their number.)
* Pass-through (``passthrough``: SERVOn_FUNCTION = RCIN(8+n),
  libraries/SRV_Channel/SRV_Channel_aux.cpp): motor n copies RC channel 8 + n,
  armed or not.
* Failsafes (ArduSub/failsafe.cpp, defaults ArduSub/Parameters.cpp): pilot input
  (FS_PILOT_INPUT 2 = disarm, FS_PILOT_TIMEOUT 3 s): no override for 3 s ->
  STATUSTEXT "Lost manual control", channels 1-6 to neutral, disarm, once until
  input resumes (pass-through channels untouched); GCS (FS_GCS_ENABLE disarm,
  FS_GCS_TIMEOUT 5 s): only after a GCS was seen and while armed.

The plant is rov_sim.plant.Plant (BlueROV2 Heavy, 1 ms RK4 steps, 10 ms ticks
in real time, stepped to the boot clock's time at each tick, which every
message's time_boot_ms then carries), driven by the eight T200 (the vehicle file's curve at
``voltage``) with the motors paired to the project's thrusters by geometry
(rov_ardusub.mixer.motor_map). The truth (its exact state) is kept in
``truth`` (and written to ``--truth``: one JSON line per tick, monotonic and
wall time, eta, servo outputs).
"""
from __future__ import annotations

import argparse
import json
import os
import random
import sys
import threading
import time

os.environ.setdefault("MAVLINK20", "1")

import numpy as np  # noqa: E402

#: ArduSub's factors of SUB_FRAME_VECTORED_6DOF, read again here from
#: AP_Motors6DOF.cpp (roll, pitch, yaw, throttle, forward, lateral), so the
#: driver's mixer is checked against an independent reading
_FACTORS = [
    (0, 0, 1, 0, -1, 1), (0, 0, -1, 0, -1, -1), (0, 0, -1, 0, 1, 1), (0, 0, 1, 0, 1, -1),
    (1, -1, 0, -1, 0, 0), (-1, -1, 0, -1, 0, 0), (1, 1, 0, -1, 0, 0), (-1, 1, 0, -1, 0, 0),
]
MANUAL, STABILIZE = 19, 0
MSG_ATTITUDE, MSG_ATT_Q, MSG_LPOS, MSG_SERVO = 30, 31, 32, 36


def _mix(ch, directions):
    """MANUAL's motor pulses for RC channels 1..6 (channel map of ArduSub/radio.cpp)."""
    def n(c):
        return max(-1.0, min(1.0, (c - 1500) / 400.0))
    pitch, roll, thr, yaw, fwd, lat = (n(c) for c in ch[:6])
    rpt = [r * roll + p * pitch + t * thr for r, p, _, t, _, _ in _FACTORS]
    yfl = [y * yaw + f * fwd + lt * lat for _, _, y, _, f, lt in _FACTORS]
    mr = max(1.0, max(abs(x) for x in rpt))
    my = max(1.0, max(abs(x) for x in yfl))
    out = []
    for i in range(8):
        u = max(-1.0, min(1.0, directions[i] * (rpt[i] / mr + yfl[i] / my)))
        out.append(int(min(1900, max(1100, int(1500 + 400 * u + 1e-6)))))
    return out


class ArduSubDouble:
    def __init__(self, connect: str, boot_time: float | None = None, initial_eta=None,
                 position: bool = True, passthrough: bool = False, directions=None,
                 sysid_mygcs: int = 255, fs_pilot_timeout: float = 3.0,
                 fs_gcs_timeout: float = 5.0, voltage: float = 16.0, seed: int = 0,
                 truth_file: str | None = None):
        from pymavlink import mavutil

        from rov_ardusub.mixer import motor_map
        from rov_description.thrusters import ThrusterModel
        from rov_description.vehicle import load_vehicle
        from rov_sim.plant import Plant

        self.mavutil = mavutil
        self.conn = mavutil.mavlink_connection(connect, source_system=1, source_component=1,
                                               dialect="ardupilotmega")
        self.mav = self.conn.mav
        rng = random.Random(seed)
        self._boot0 = (rng.uniform(60.0, 3600.0) if boot_time is None else float(boot_time))
        self._t0 = time.monotonic()
        vehicle = load_vehicle("bluerov2_heavy")
        self.tm = ThrusterModel(vehicle, voltage=voltage)
        self.pairs = motor_map(self.tm.B)
        self.directions = list(directions or [1] * 8)
        self.plant = Plant(vehicle, dt=0.001)
        eta0 = list(initial_eta) if initial_eta is not None else [2.3, 0.2, 1.2, 0.0, 0.0, 1.4]
        self.plant.reset(eta0, [0.0] * 6, t0=0.0)
        self.plant.step(np.zeros(6), 1)      # compile or load the plant's kernel now, not
        self.plant.reset(eta0, [0.0] * 6, t0=0.0)   # in the loop that sends the heartbeat
        self.position = position
        self.passthrough = passthrough
        self.sysid_mygcs = sysid_mygcs
        self.fs_pilot_timeout = fs_pilot_timeout
        self.fs_gcs_timeout = fs_gcs_timeout
        self.lock = threading.RLock()
        self.mode = MANUAL
        self.armed = False
        self.rc = [1500] * 18          # the RC inputs the overrides wrote (no receiver)
        self.intervals: dict[int, float] = {}
        self.next_due: dict[int, float] = {}
        self.last_pilot_input = self.boot_s()   # ArduSub: 0 at boot
        self.fs_pilot = False
        self.gcs_last_seen = None
        self.fs_gcs = False
        self.servo = [1500] * 16
        self.truth: list = []
        self.statustexts: list[str] = []
        self.overrides_dropped = 0
        self.overrides_taken = 0
        self.link_paused = False
        #: a degraded link: the odometry messages no more often than this (s), 0 = as asked
        self.odometry_interval_floor = 0.0
        #: degrade the link this long (s) after the first arming (None = never)
        self.degrade_after_arm: float | None = None
        self.degrade_interval = 0.0
        self._armed_at: float | None = None
        #: a failing pre-arm check (AP_Arming's "PreArm: ..." STATUSTEXT), None = all pass
        self.prearm_failure = None
        self._truth_file = open(truth_file, "w") if truth_file else None
        self._stop = threading.Event()
        self._threads = []

    # -- clock
    def boot_s(self) -> float:
        return self._boot0 + time.monotonic() - self._t0

    def boot_ms(self) -> int:
        return int(self.boot_s() * 1000.0) & 0xFFFFFFFF

    # -- fault injection (a pilot, a power cycle, a cut tether)
    def set_mode(self, mode: int) -> None:
        with self.lock:
            self.mode = int(mode)

    def reboot(self) -> None:
        with self.lock:
            self._boot0 = 0.0
            self._t0 = time.monotonic()
            self.armed, self.mode = False, MANUAL
            self.intervals.clear()
            self.next_due.clear()
            self.rc = [1500] * 18
            self.last_pilot_input = 0.0
            self.fs_pilot = False
            self.gcs_last_seen = None

    def degrade_link(self, interval: float) -> None:
        """The odometry (ATTITUDE, ATTITUDE_QUATERNION, LOCAL_POSITION_NED) at most
        every ``interval`` s whatever was asked (a link that slows, e.g. a tether's
        bandwidth shared with video); 0 = back to the intervals asked."""
        self.odometry_interval_floor = float(interval)

    def pause_link(self, paused: bool = True) -> None:
        """Drop everything both ways (a cut tether)."""
        self.link_paused = paused

    # -- outputs
    def _send(self, fn, *args):
        if self.link_paused:
            return
        try:
            fn(*args)
        except OSError:
            pass

    def _text(self, sev, text):
        self.statustexts.append(text)
        self._send(self.mav.statustext_send, sev, text.encode()[:50])

    def _heartbeat(self):
        m = self.mavutil.mavlink
        base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (m.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
        self._send(self.mav.heartbeat_send, m.MAV_TYPE_SUBMARINE, m.MAV_AUTOPILOT_ARDUPILOTMEGA,
                   base, self.mode, m.MAV_STATE_ACTIVE if self.armed else m.MAV_STATE_STANDBY)

    def _motors(self):
        """The 8 motor pulses now (AP_Motors6DOF / SRV_Channel_aux)."""
        if self.passthrough:
            return [self.rc[8 + i] for i in range(8)]
        if not self.armed or self.mode != MANUAL:
            return [1500] * 8
        return _mix(self.rc, self.directions)

    def _wrench(self, pwm):
        esc = self.tm.thrust(np.asarray(pwm, dtype=float))
        f = np.zeros(8)
        for i, (j, s) in enumerate(self.pairs):
            f[j] = self.directions[i] * s * esc[i]
        return self.tm.B @ f

    def _streams(self, now_b):
        x = self.plant.state_array
        bms = int(round(now_b * 1000.0)) & 0xFFFFFFFF
        if self.armed and self._armed_at is None:
            self._armed_at = now_b
        if (self.degrade_after_arm is not None and self._armed_at is not None
                and now_b >= self._armed_at + self.degrade_after_arm):
            self.degrade_after_arm = None
            self.degrade_link(self.degrade_interval)
            print(f"link degraded: odometry every {self.degrade_interval:g} s "
                  f"at {time.time():.3f}", flush=True)
        for msg, iv in list(self.intervals.items()):
            if iv > 0 and msg in (MSG_ATTITUDE, MSG_ATT_Q, MSG_LPOS):
                iv = max(iv, self.odometry_interval_floor)
            if iv <= 0 or now_b < self.next_due.get(msg, 0.0):
                continue
            self.next_due[msg] = max(self.next_due.get(msg, now_b) + iv, now_b)
            q = x[3:7]
            if msg == MSG_ATT_Q:
                self._send(self.mav.attitude_quaternion_send, bms, *(float(c) for c in q),
                           float(x[10]), float(x[11]), float(x[12]), [0.0, 0.0, 0.0, 0.0])
            elif msg == MSG_ATTITUDE:
                from rov_description.frames import quat_to_euler
                e = quat_to_euler(q)
                self._send(self.mav.attitude_send, bms, *(float(c) for c in e),
                           float(x[10]), float(x[11]), float(x[12]))
            elif msg == MSG_LPOS and self.position:
                from rov_description.frames import quat_to_R
                v = quat_to_R(q) @ x[7:10]
                self._send(self.mav.local_position_ned_send, bms, *(float(c) for c in x[0:3]),
                           *(float(c) for c in v))
            elif msg == MSG_SERVO:
                self._send(self.mav.servo_output_raw_send, int(now_b * 1e6) & 0xFFFFFFFF, 0,
                           *self.servo[:16])

    # -- inputs
    def _handle(self, msg):
        t = msg.get_type()
        src = msg.get_srcSystem()
        m = self.mavutil.mavlink
        with self.lock:
            if t == "HEARTBEAT":
                if src == self.sysid_mygcs:
                    self.gcs_last_seen = self.boot_s()
            elif t == "RC_CHANNELS_OVERRIDE":
                if src != self.sysid_mygcs or msg.target_system != 1:
                    self.overrides_dropped += 1
                    return
                self.overrides_taken += 1
                vals = [getattr(msg, f"chan{i}_raw", 0) for i in range(1, 19)]
                for i, v in enumerate(vals):
                    if i < 8:
                        if v in (0, 65535):
                            continue       # 0: released -> keeps its value; 65535: unchanged
                    elif v in (0, 65535, 65534):
                        continue
                    self.rc[i] = int(v)
                self.last_pilot_input = self.boot_s()
                self.gcs_last_seen = self.boot_s()
                self.fs_pilot = False
            elif t == "COMMAND_LONG":
                self._command(msg, src)
            elif t == "SET_MODE":
                if msg.target_system == 1:
                    self.mode = int(msg.custom_mode)
            elif t == "TIMESYNC":
                if msg.tc1 == 0:
                    self._send(self.mav.timesync_send, int(self.boot_s() * 1e9), msg.ts1)

    def _command(self, msg, src):
        m = self.mavutil.mavlink
        if msg.target_system != 1:
            return
        cmd, result = msg.command, m.MAV_RESULT_ACCEPTED
        if cmd == m.MAV_CMD_COMPONENT_ARM_DISARM:
            if msg.param1 == 1.0:
                if not self.armed:
                    if self.prearm_failure:
                        self._text(m.MAV_SEVERITY_CRITICAL, f"PreArm: {self.prearm_failure}")
                        result = m.MAV_RESULT_FAILED
                    elif abs(self.rc[2] - 1500) > 25:
                        self._text(m.MAV_SEVERITY_CRITICAL, "Arm: Throttle (RC3) not neutral")
                        result = m.MAV_RESULT_FAILED
                    else:
                        self.armed = True
                        self.fs_pilot = False
                        self.last_pilot_input = self.boot_s()
            else:
                self.armed = False
        elif cmd == m.MAV_CMD_SET_MESSAGE_INTERVAL:
            mid, iv = int(msg.param1), msg.param2
            if iv < 0 or iv == 0:
                self.intervals.pop(mid, None)
            else:
                self.intervals[mid] = iv * 1e-6
                self.next_due[mid] = 0.0
        elif cmd == m.MAV_CMD_DO_SET_MODE:
            self.mode = int(msg.param2)
        else:
            result = m.MAV_RESULT_UNSUPPORTED
        self._send(self.mav.command_ack_send, cmd, result)

    # -- loops
    def _rx(self):
        while not self._stop.is_set():
            try:
                msg = self.conn.recv_match(blocking=True, timeout=0.05)
            except (OSError, ConnectionError):
                msg = None
            if msg is None or self.link_paused:
                continue
            self._handle(msg)

    def _failsafes(self, now_b):
        m = self.mavutil.mavlink
        if now_b >= self.last_pilot_input + self.fs_pilot_timeout:
            if not self.fs_pilot:
                self.fs_pilot = True
                self._text(m.MAV_SEVERITY_CRITICAL, "Lost manual control")
                self.rc[:6] = [1500] * 6          # set_neutral_controls: the pilot channels only
                self.armed = False
        if self.gcs_last_seen is not None:
            if now_b - self.gcs_last_seen >= self.fs_gcs_timeout:
                if self.armed and not self.fs_gcs:
                    self.fs_gcs = True
                    self._text(m.MAV_SEVERITY_WARNING, f"MYGCS: {self.sysid_mygcs}, heartbeat lost")
                    self.armed = False
            else:
                self.fs_gcs = False

    def _physics(self):
        tick = 0.01
        next_t = time.monotonic()
        next_hb = 0.0
        plant_b = None        # the boot time the plant's state is at (s, whole 1 ms steps)
        while not self._stop.is_set():
            with self.lock:
                now_b = self.boot_s()
                if plant_b is None or now_b < plant_b:     # start, or a reboot
                    plant_b = now_b
                self._failsafes(now_b)
                pwm = self._motors()
                self.servo[:8] = pwm
                tau = self._wrench(pwm)
                # the plant follows the boot clock (a late tick steps it further), so
                # a message's time_boot_ms is the time of the state it carries
                n = int((now_b - plant_b) / 0.001)
                if n > 0:
                    self.plant.step(tau, n)
                    plant_b += n * 0.001
                if now_b >= next_hb or now_b < next_hb - 2.0:
                    next_hb = now_b + 1.0
                    self._heartbeat()
                self._streams(plant_b)
                x = self.plant.state_array
                rec = (time.monotonic(), time.time(), x.copy(), list(pwm), self.armed)
                self.truth.append(rec)
                del self.truth[:-20000]
            if self._truth_file is not None:
                from rov_description.frames import quat_to_euler
                self._truth_file.write(json.dumps({
                    "t": rec[1], "mono": rec[0], "pos": x[0:3].tolist(),
                    "eta": [*x[0:3].tolist(), *[float(e) for e in quat_to_euler(x[3:7])]],
                    "pwm": rec[3], "armed": rec[4]}) + "\n")
            next_t += tick
            time.sleep(max(0.0, next_t - time.monotonic()))
            if time.monotonic() - next_t > 0.5:      # fell behind (a loaded machine): resync
                next_t = time.monotonic()

    def start(self):
        for fn in (self._rx, self._physics):
            th = threading.Thread(target=fn, daemon=True, name=f"double{fn.__name__}")
            th.start()
            self._threads.append(th)
        return self

    def stop(self):
        self._stop.set()
        for th in self._threads:
            th.join(timeout=2.0)
        try:
            self.conn.close()
        except OSError:
            pass
        if self._truth_file is not None:
            self._truth_file.close()

    def all_motors_neutral(self) -> bool:
        with self.lock:
            return all(p == 1500 for p in self.servo[:8])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", default="udpout:127.0.0.1:14550")
    ap.add_argument("--truth")
    ap.add_argument("--run-for", type=float, default=0.0, help="s (0 = until Ctrl-C / SIGTERM)")
    ap.add_argument("--boot-time", type=float)
    ap.add_argument("--no-position", action="store_true")
    ap.add_argument("--passthrough", action="store_true")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--initial-eta", type=float, nargs=6)
    ap.add_argument("--degrade-after-arm", type=float, metavar="S",
                    help="S s after the first arming, send the odometry at most every "
                         "--degrade-interval s (a slowed link)")
    ap.add_argument("--degrade-interval", type=float, default=0.25, metavar="I")
    a = ap.parse_args(argv)
    import signal

    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    d = ArduSubDouble(a.connect, boot_time=a.boot_time, position=not a.no_position,
                      passthrough=a.passthrough, seed=a.seed, truth_file=a.truth,
                      initial_eta=a.initial_eta)
    d.degrade_after_arm, d.degrade_interval = a.degrade_after_arm, a.degrade_interval
    d.start()
    print(f"ardusub double on {a.connect}, boot time {d.boot_s():.1f} s", flush=True)
    t0 = time.monotonic()
    try:
        while a.run_for <= 0 or time.monotonic() - t0 < a.run_for:
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    finally:
        d.stop()
    return 0


if __name__ == "__main__":
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    sys.exit(main())
