"""The failure rules of a driver of a real vehicle: one small state machine, shared by
``ardusub_driver`` (MAVLink) and ``mavros_bridge`` (MAVROS), ROS-free and
clock-free (every call takes the time, s, on one monotonic clock).

States: ``no_link`` (no heartbeat of the vehicle yet, or lost), ``disarmed``,
``arming`` (asked, waiting for the vehicle's heartbeat to say armed in MANUAL),
``armed`` (the only state in which a command moves a thruster) and ``failsafe``
(a fault stopped it; latched until the next arm request).

Invariant (tests/test_ardusub_rules.py; the faults end to end in
tests/test_ardusub_driver.py): outside ``armed`` the overrides are neutral, and
each fault below leaves ``armed`` with a disarm to send and its reason:

| fault | rule |
|---|---|
| disarm request | ``disarmed``, neutral, disarm |
| shutdown | ``disarmed``, neutral, disarm |
| command older than ``cmd_timeout`` | ``failsafe``, neutral, disarm |
| no command within ``first_command_timeout`` of arming | ``failsafe``, neutral, disarm |
| no heartbeat of the vehicle for ``link_timeout`` | ``no_link``, neutral, disarm |
| the vehicle's mode is not MANUAL (a pilot switched it) | ``failsafe``, neutral, disarm |
| the vehicle disarmed itself (its own failsafe) | ``failsafe``, neutral, disarm |
| the autopilot rebooted (its boot clock went back) | ``failsafe``, neutral, disarm |
| a fault the driver saw (``fault``: its send thread failed, two vehicles) | ``failsafe``, neutral, disarm |

``disarm_pending`` stays true until a heartbeat says disarmed: the driver
repeats the disarm command until then (``disarm_due``).

The inputs themselves are judged here too, ROS-free (tests/test_ardusub_hostile.py):
``sample_problem`` (an attitude and position sample that is not finite, not a
unit quaternion within 10 %, or beyond what a BlueROV2 can be or do: never
published as odometry), ``command_problem`` (a wrench whose stamp, the
odometry's it answers, is unset, older than ``COMMAND_STALE`` or ahead of the
clock: not taken as a command, so a stream of them ends in the stale-command
failsafe), ``publishers_problem`` (more than one publisher on the command topic:
fail safe, arming refused) and ``connect_problem`` (a connection string pymavlink would fail on
with a traceback, or that points at nothing).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

#: ArduSub's mode numbers (ArduSub/mode.h)
MODES = {0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 7: "CIRCLE",
         9: "SURFACE", 16: "POSHOLD", 19: "MANUAL", 20: "MOTOR_DETECT", 21: "SURFTRAK"}
MANUAL = 19


#: plausibility bounds of a sample (rules.sample_problem): the position of the EKF's
#: estimate from its origin (10 km: far beyond any tether), the speed (a BlueROV2
#: Heavy makes about 1.5 m/s) and the body rates (ArduPilot's gyros read at most
#: 2000 deg/s = 34.9 rad/s); beyond them the estimate has diverged or the message is bogus
POSITION_MAX, SPEED_MAX, RATE_MAX = 1e4, 20.0, 35.0
#: how far ahead of the clock a command's stamp may be (s; the controller's
#: ``future_tolerance`` is 0.05 s), and how old (s): the odometry a live controller
#: answers is younger than its ``timeout`` (0.5 s by default) when it answers; 2 s
#: leaves room for a loaded machine and refuses a bag's old commands played on the topic
COMMAND_FUTURE, COMMAND_STALE = 0.1, 2.0


def sample_problem(pos, vel, q, w) -> str | None:
    """Why an attitude + position sample (NED m, m/s; quaternion w, x, y, z; body
    rad/s) must not become odometry, or None."""
    vals = [*pos, *vel, *q, *w]
    if not all(math.isfinite(float(x)) for x in vals):
        return "non-finite value"
    nq = math.sqrt(sum(float(x) ** 2 for x in q))
    if not 0.9 < nq < 1.1:
        return f"quaternion norm {nq:.6g} (not 1 within 10 %)"
    for name, v, hi in (("position", pos, POSITION_MAX), ("velocity", vel, SPEED_MAX),
                        ("body rate", w, RATE_MAX)):
        if max(abs(float(x)) for x in v) > hi:
            return f"{name} {[float(x) for x in v]} beyond {hi:g}"
    return None


def command_problem(stamp: float, now: float) -> str | None:
    """Why a wrench stamped ``stamp`` (s, the odometry's it answers) arriving at
    ``now`` (s, the same clock) must not drive the thrusters, or None."""
    if not math.isfinite(stamp) or stamp <= 0:
        return "not stamped"
    if now - stamp > COMMAND_STALE:
        return f"stamped {now - stamp:.3f} s ago (more than {COMMAND_STALE:g} s)"
    if stamp - now > COMMAND_FUTURE:
        return f"stamped {stamp - now:.3f} s ahead of the clock"
    return None


def publishers_problem(topic: str, n: int) -> str | None:
    """Why the command topic cannot be trusted with ``n`` publishers on it, or None:
    more than one (a second controller, a ``ros2 topic pub`` by hand, a bag played on
    it) and the newest of each would drive the thrusters in turn."""
    if n > 1:
        return (f"{n} publishers on {topic}: one controller must command the vehicle "
                "(a second controller, a 'ros2 topic pub', a bag played on it?); fail "
                "safe, arming refused until one is left")
    return None


def connect_problem(url) -> str | None:
    """Why a pymavlink connection string cannot work, or None: udpin/udpout/udp/
    udpbcast/tcp/tcpin:HOST:PORT (a port in [1, 65535], a HOST that resolves), or
    an existing serial device (optionally ``,BAUD``)."""
    import os
    import socket

    if not isinstance(url, str) or not url.strip():
        return "empty"
    kind, _, rest = url.partition(":")
    if kind in ("udpin", "udpout", "udp", "udpbcast", "tcp", "tcpin"):
        host, _, port = rest.rpartition(":")
        if not host or not port.isdigit() or not 1 <= int(port) <= 65535:
            return f"must be {kind}:HOST:PORT with a port in [1, 65535]"
        try:
            socket.getaddrinfo(host, int(port))
        except (OSError, UnicodeError) as exc:
            return f"host {host!r} does not resolve ({exc})"
        return None
    dev = url.split(",")[0]
    if dev.startswith("/") and not os.path.exists(dev):
        return f"serial device {dev} does not exist"
    if not os.path.exists(dev):
        return ("neither udpin:/udpout:/udp:/tcp:/tcpin:HOST:PORT nor an existing serial "
                "device")
    try:
        import serial  # noqa: F401  (pymavlink opens a serial device with pyserial)
    except ImportError:
        return "a serial device needs pyserial, which is not installed"
    return None


def command_wrench(msg):
    """A commanded geometry_msgs/WrenchStamped -> its wrench in FRD (6 floats), or
    None to refuse it (counted by the caller): a frame id that is not a body frame
    (rov_description.frames.body_convention), or a value that is not finite. A
    refused command is no command: the stale-command rule runs on."""
    from rov_description import frames

    f, m = msg.wrench.force, msg.wrench.torque
    tau = [f.x, f.y, f.z, m.x, m.y, m.z]
    try:
        body = frames.body_convention(msg.header.frame_id)
    except ValueError:
        return None
    if not all(math.isfinite(x) for x in tau):
        return None
    if body == "flu":
        import numpy as np
        return [float(x) for x in frames.wrench_to_frd(np.array(tau), body)]
    return tau


def mode_name(mode) -> str:
    if isinstance(mode, str):
        return mode
    return MODES.get(int(mode), f"mode {mode}")


@dataclass
class Rules:
    cmd_timeout: float = 0.5
    #: s after arming for the first command (neutral until it comes): the controller is
    #: armed after the vehicle, and may take a moment to answer
    first_command_timeout: float = 3.0
    link_timeout: float = 2.5
    #: how often a pending disarm is sent again (s)
    disarm_repeat: float = 0.5
    state: str = "no_link"
    reason: str = ""
    mode: object = None
    vehicle_armed: bool = False
    last_heartbeat: float | None = None
    last_command: float | None = None
    disarm_pending: bool = False
    last_disarm_sent: float = -1e18
    arm_requested_at: float | None = None
    armed_at: float | None = None
    events: list = field(default_factory=list)

    # -- inputs
    def heartbeat(self, t: float, mode, armed: bool) -> None:
        """A heartbeat of the vehicle: its mode and armed flag."""
        self.last_heartbeat = t
        self.mode, self.vehicle_armed = mode, bool(armed)
        if not armed:
            self.disarm_pending = False
        if self.state == "no_link":
            self._go("disarmed", "link up")
        if self.state == "arming" and armed and self._manual():
            self._go("armed", "armed in MANUAL")
            self.armed_at, self.last_command = t, None
        elif self.state == "armed":
            if not armed:
                self._fault("the vehicle disarmed itself (its own failsafe or another station)")
            elif not self._manual():
                self._fault(f"the mode changed to {mode_name(mode)} (someone else switched it)")

    def command(self, t: float) -> None:
        """A command arrived (the controller is alive)."""
        self.last_command = t

    def reboot(self, t: float) -> None:
        """The autopilot's boot clock went back: it rebooted."""
        if self.state in ("armed", "arming"):
            self._fault("the autopilot rebooted")
        else:
            self._note("the autopilot rebooted")

    def fault(self, t: float, reason: str) -> None:
        """A fault the driver saw itself (an error in its send thread; the vehicle
        speaking from two addresses): armed or arming -> ``failsafe``, neutral,
        disarm; otherwise noted."""
        if self.state in ("armed", "arming"):
            self._fault(reason)
        else:
            self._note(reason)

    def request_arm(self, t: float, refusal: str | None = None) -> str | None:
        """An operator asks to arm; -> the refusal (None: go on and arm). ``refusal``:
        a reason the caller knows (no position source, stale odometry...)."""
        if self.state == "no_link":
            return "no link to the vehicle (no heartbeat)"
        if refusal:
            return refusal
        self.arm_requested_at = t
        if self.state != "armed":
            self._go("arming", "arm requested")
        return None

    def arm_failed(self, t: float, reason: str) -> None:
        """The vehicle refused or never confirmed: back to disarmed, disarm to be sure."""
        self.disarm_pending = True
        self._go("disarmed", f"arming failed: {reason}")

    def request_disarm(self, t: float, reason: str = "disarm requested") -> None:
        self.disarm_pending = True
        if self.state != "no_link":
            self._go("disarmed", reason)

    def shutdown(self, t: float) -> None:
        self.request_disarm(t, "shutdown")

    def tick(self, t: float) -> None:
        """The timeouts: call at the override rate."""
        if self.last_heartbeat is not None and t - self.last_heartbeat > self.link_timeout:
            if self.state != "no_link":
                was_armed = self.state in ("armed", "arming")
                self.disarm_pending = True
                self._go("no_link", f"lost link (no heartbeat of the vehicle for "
                                    f"{self.link_timeout:g} s)")
                if not was_armed:
                    self.disarm_pending = self.vehicle_armed
        if self.state == "armed":
            if self.last_command is not None and self.last_command >= self.armed_at:
                if t - self.last_command > self.cmd_timeout:
                    self._fault(f"stale command (none for {self.cmd_timeout:g} s)")
            elif t - self.armed_at > self.first_command_timeout:
                self._fault(f"no command within {self.first_command_timeout:g} s of arming")

    # -- outputs
    @property
    def driving(self) -> bool:
        """Whether a command may reach the thrusters (else: neutral overrides): armed,
        and a command has arrived since the arming. A wrench received before the arming
        is no command (it may be minutes old): neutral until the first one after it, for
        at most ``first_command_timeout`` (tests/test_ardusub_rules.py::
        test_a_command_from_before_arming_never_drives)."""
        return self.state == "armed" and self.last_command is not None

    def disarm_due(self, t: float) -> bool:
        """Whether to send a disarm now (pending, not sent in the last disarm_repeat s)."""
        if self.disarm_pending and t - self.last_disarm_sent >= self.disarm_repeat:
            self.last_disarm_sent = t
            return True
        return False

    # -- internals
    def _manual(self) -> bool:
        return self.mode == MANUAL or self.mode == "MANUAL"

    def _fault(self, reason: str) -> None:
        self.disarm_pending = True
        self._go("failsafe", reason)

    def _go(self, state: str, reason: str) -> None:
        self.state, self.reason = state, reason
        self._note(reason)

    def status(self) -> dict:
        """The rules' part of a driver's diagnostics: link, state, reason, mode, armed."""
        return {"link": "up" if self.state != "no_link" else "down",
                "state": self.state, "reason": self.reason,
                "mode": mode_name(self.mode) if self.mode is not None else "unknown",
                "armed": self.vehicle_armed}

    def _note(self, reason: str) -> None:
        self.events.append((self.state, reason))
        del self.events[:-50]
