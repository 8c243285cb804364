"""What RViz, Foxglove and robot_state_publisher users expect beside a run's
topics: the vehicle's transforms on ``/tf``, the fixed ones on ``/tf_static``,
and the URDF on ``/robot_description``; published on DDS and written to the
bag with the same bytes.

The TF tree (one parent per frame, as tf2 and the viewers require)::

    odom (ENU, REP-105) --/tf_static--> odom_ned (NED) --/tf--> base_link_frd (FRD) --/tf_static--> thruster_i
         `------------------/tf------------------> base_link (FLU, REP-103)

* ``/tf`` (tf2_msgs/TFMessage): per odometry sample, ``odom_ned`` ->
  ``base_link_frd`` (the NED/FRD pose, Fossen's, what the simulator integrates)
  and ``odom`` -> ``base_link`` (the same pose in REP-105's ENU/FLU), one
  message with both, stamped with the odometry's stamp.
* ``/tf_static`` (reliable, transient local, depth 1, as tf2's static
  broadcaster): ``odom`` -> ``odom_ned`` (the fixed rotation between the two
  world conventions, ``frames.Q_ENU_NED``) and the URDF's fixed joints
  (``base_link_frd`` -> ``thruster_i``), so RViz's RobotModel finds every link
  without a robot_state_publisher.
* ``/robot_description`` (std_msgs/String, reliable, transient local, depth 1,
  as robot_state_publisher's): the URDF of ``rov_description``, whose root is
  ``base_link_frd``.

Only one world->body edge per body frame: the body rotation FLU -> FRD is
not on /tf_static, because ``base_link_frd`` already has ``odom_ned`` as its
parent; a lookup ``base_link`` -> ``base_link_frd`` composes the two /tf edges
and the world rotation, which gives the fixed rotation by pi about x at every
stamp (tests/test_scene.py holds it).

* ``/rov/path`` and ``/rov/reference_path`` (nav_msgs/Path, reliable, transient
  local, depth 1: each message is the whole trail, so the latest one is all a
  viewer that joins later needs): the vehicle's poses (from the odometry) and
  the reference poses (eta_d, ZYX Euler angles), in ``odom_ned`` (NED
  positions, FRD -> NED orientations; ``/tf`` resolves it), a ring of the last
  ``PATH_POSES`` poses, one pose per ``PATH_SAMPLE_NS`` of stamps, one message
  per ``PATH_PERIOD_NS`` of stamps and a last one at the end of the run
  (``SceneRecorder.finish``). tests/test_scene.py holds the ring, the sampling
  and the bytes against an independent encoder (rosbags).

Deviation: ``/tf`` carries at most one message per ``TF_PERIOD_NS`` of stamps
(20 ms, 50 Hz) rather than one per odometry sample (1 kHz in the paper's
runs): the viewers interpolate between transforms, and 1 kHz would add a
``/tf`` message per step to the run's bag and to the recorder's work.
The odometry itself stays in the bag at its full rate.
"""
from __future__ import annotations

import itertools
import struct
import xml.etree.ElementTree as ET

import numpy as np

from rov_description import contract
from rov_description.frames import (Q_ENU_NED, euler_to_quat, ned_to_enu_vec,
                                    quat_ned_frd_to_enu_flu)

TF = "/tf"
TF_STATIC = "/tf_static"
ROBOT_DESCRIPTION = "/robot_description"
TF_TYPE = "tf2_msgs/msg/TFMessage"
DESCRIPTION_TYPE = "std_msgs/msg/String"
#: the REP-105 twins of contract.WORLD_FRAME / BODY_FRAME
ENU_WORLD_FRAME = "odom"
FLU_BODY_FRAME = "base_link"
#: at most one /tf message per this span of stamps (ns): 50 Hz
TF_PERIOD_NS = 20_000_000

PATH = "/rov/path"
REFERENCE_PATH = "/rov/reference_path"
PATH_TYPE = "nav_msgs/msg/Path"
#: one pose enters a path's ring per this span of stamps (ns): 10 Hz
PATH_SAMPLE_NS = 100_000_000
#: a path holds at most this many poses (the newest): 100 s of trail at 10 Hz,
#: at most 80 kB of CDR per message
PATH_POSES = 1000
#: at most one path message per this span of stamps (ns): 1 Hz
PATH_PERIOD_NS = 1_000_000_000

#: the topics this module adds to a run, with their types
TOPICS = {TF: TF_TYPE, TF_STATIC: TF_TYPE, ROBOT_DESCRIPTION: DESCRIPTION_TYPE,
          PATH: PATH_TYPE, REFERENCE_PATH: PATH_TYPE}

_VOLATILE = {"history": "keep_last", "depth": 100, "reliability": "reliable",
             "durability": "volatile"}
_LATCHED = {"history": "keep_last", "depth": 1, "reliability": "reliable",
            "durability": "transient_local"}
#: the QoS of each topic (tf2_ros's dynamic and static broadcasters, robot_state_publisher)
QOS = {TF: _VOLATILE, TF_STATIC: _LATCHED, ROBOT_DESCRIPTION: _LATCHED,
       PATH: _LATCHED, REFERENCE_PATH: _LATCHED}


def rclpy_qos(policies: dict):
    """An rclpy QoSProfile of a ``QOS`` entry."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(history=HistoryPolicy[policies["history"].upper()],
                      depth=policies["depth"],
                      reliability=ReliabilityPolicy[policies["reliability"].upper()],
                      durability=DurabilityPolicy[policies["durability"].upper()])


def urdf_path():
    from pathlib import Path

    import rov_description
    return Path(rov_description.__file__).with_name("urdf") / "bluerov2_heavy.urdf"


def _rpy_quat_wxyz(r: float, p: float, y: float) -> np.ndarray:
    """URDF rpy (fixed axes x, y, z: R = Rz(y) Ry(p) Rx(r)) as a quaternion."""
    return euler_to_quat(r, p, y)


def urdf_fixed_joints(urdf_text: str) -> list[tuple[str, str, tuple, np.ndarray]]:
    """[(parent, child, xyz, quat_wxyz)] of the URDF's fixed joints."""
    root = ET.fromstring(urdf_text)
    out = []
    for j in root.findall("joint"):
        if j.get("type") != "fixed":
            continue
        origin = j.find("origin")
        xyz = tuple(float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None
                                       else "0 0 0").split())
        rpy = tuple(float(v) for v in (origin.get("rpy", "0 0 0") if origin is not None
                                       else "0 0 0").split())
        out.append((j.find("parent").get("link"), j.find("child").get("link"), xyz,
                    _rpy_quat_wxyz(*rpy)))
    return out


def _transform(stamp_ns: int, parent: str, child: str, xyz, q_wxyz):
    """One geometry_msgs/TransformStamped as (sec, nanosec, parent, child, 7 doubles:
    translation x y z, rotation x y z w)."""
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    w, x, y, z = (float(v) for v in q_wxyz)
    return sec, nsec, parent, child, tuple(float(v) for v in xyz) + (x, y, z, w)


def _cdr_string(buf: bytearray, text: str) -> None:
    b = text.encode() + b"\0"
    _align(buf, 4)
    buf += struct.pack("<I", len(b)) + b


def _align(buf: bytearray, n: int) -> None:
    """Zero padding to an n-byte boundary (offsets count from after the 4-byte
    encapsulation header)."""
    buf += bytes(-(len(buf) - 4) % n)


def tf_message_cdr(transforms) -> bytes:
    """tf2_msgs/TFMessage as little-endian plain CDR, padding zeroed (rclpy's
    serialize_message leaves the padding after a frame id uninitialised, so
    the same message would not give the same bytes twice, and an independent
    reader's re-serialisation would differ: tests/test_bag_kinds.py)."""
    buf = bytearray(b"\x00\x01\x00\x00")
    buf += struct.pack("<I", len(transforms))
    for sec, nsec, parent, child, v in transforms:
        _align(buf, 4)
        buf += struct.pack("<iI", sec, nsec)
        _cdr_string(buf, parent)
        _cdr_string(buf, child)
        _align(buf, 8)
        buf += struct.pack("<7d", *v)
    return bytes(buf)


def _pose_stamped(buf: bytearray, stamp_ns: int, frame: str, v) -> None:
    """One geometry_msgs/PoseStamped appended to ``buf`` (aligned as CDR needs
    from where ``buf`` ends): stamp, frame id, 7 doubles (position x y z,
    orientation x y z w)."""
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    _align(buf, 4)
    buf += struct.pack("<iI", sec, nsec)
    _cdr_string(buf, frame)
    _align(buf, 8)
    buf += struct.pack("<7d", *v)


class PathRing:
    """The poses of one nav_msgs/Path: a ring of the newest ``size`` poses,
    one per ``sample_ns`` of stamps (``add``), and ``cdr(stamp)``, the whole
    ring as one message in ``frame``. Each pose is encoded once when it enters
    the ring: a PoseStamped ends right after its 8-aligned doubles, so every
    pose after the first starts 8-aligned and its bytes do not depend on where
    it sits; only the first one is encoded again for its place."""

    def __init__(self, frame: str, size: int = PATH_POSES, sample_ns: int = PATH_SAMPLE_NS):
        from collections import deque
        if isinstance(size, bool) or not isinstance(size, int) or size < 1:
            raise ValueError(f"path size = {size!r}: must be an integer >= 1")
        self.frame, self.sample_ns = frame, int(sample_ns)
        self.poses = deque(maxlen=size)       # (stamp_ns, 7 doubles)
        self._aligned = deque(maxlen=size)    # their bytes, 8-aligned
        self._last_ns = None

    def due(self, stamp_ns: int) -> bool:
        """Whether a pose stamped ``stamp_ns`` enters the ring (as Scene.due)."""
        last = self._last_ns
        return last is None or not last <= stamp_ns < last + self.sample_ns

    def add(self, stamp_ns: int, pos, q_wxyz) -> bool:
        """Add the pose (NED position, FRD -> NED quaternion w x y z) if due and
        finite; -> whether it was added."""
        if not self.due(stamp_ns):
            return False
        w, x, y, z = (float(c) for c in q_wxyz)
        v = (*(float(c) for c in pos), x, y, z, w)
        if not all(np.isfinite(v)):
            return False
        self._last_ns = int(stamp_ns)
        buf = bytearray(4)   # offsets count from after the encapsulation header
        _pose_stamped(buf, stamp_ns, self.frame, v)
        self.poses.append((int(stamp_ns), v))
        self._aligned.append(bytes(buf[4:]))
        return True

    def cdr(self, stamp_ns: int) -> bytes:
        """nav_msgs/Path of the ring, header stamp ``stamp_ns``, as little-endian
        plain CDR with zeroed padding."""
        buf = bytearray(b"\x00\x01\x00\x00")
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        buf += struct.pack("<iI", sec, nsec)
        _cdr_string(buf, self.frame)
        _align(buf, 4)
        buf += struct.pack("<I", len(self.poses))
        if not self.poses:
            return bytes(buf)
        first_ns, first = self.poses[0]
        _pose_stamped(buf, first_ns, self.frame, first)   # ends 8-aligned: the rest follow
        return b"".join((buf, *itertools.islice(self._aligned, 1, None)))


def string_cdr(text: str) -> bytes:
    """std_msgs/String as little-endian plain CDR."""
    buf = bytearray(b"\x00\x01\x00\x00")
    _cdr_string(buf, text)
    return bytes(buf)


class Scene:
    """The bytes of the three topics for one vehicle (``urdf_text``, default the
    shipped URDF). ``static_cdr(stamp)``, ``description_cdr()``;
    ``tf_cdr(stamp, pos_ned, q_frd_to_ned)``; ``tf_from_odometry(data)`` ->
    (stamp, bytes) of the /tf message for that odometry sample, or None when it
    falls within ``TF_PERIOD_NS`` of the previous one (or does not decode)."""

    def __init__(self, urdf_text: str | None = None, *, period_ns: int = TF_PERIOD_NS):
        self.urdf = urdf_path().read_text() if urdf_text is None else urdf_text
        self.joints = urdf_fixed_joints(self.urdf)
        self.period_ns = int(period_ns)
        self._last_ns = None

    def static_cdr(self, stamp_ns: int = 0) -> bytes:
        ts = [_transform(stamp_ns, ENU_WORLD_FRAME, contract.WORLD_FRAME, (0.0, 0.0, 0.0),
                         Q_ENU_NED)]
        ts += [_transform(stamp_ns, p, c, xyz, q) for p, c, xyz, q in self.joints]
        return tf_message_cdr(ts)

    def description_cdr(self) -> bytes:
        return string_cdr(self.urdf)

    def tf_cdr(self, stamp_ns: int, pos_ned, q_frd_to_ned) -> bytes:
        q = np.asarray(q_frd_to_ned, dtype=float)
        return tf_message_cdr([
            _transform(stamp_ns, contract.WORLD_FRAME, contract.BODY_FRAME, pos_ned, q),
            _transform(stamp_ns, ENU_WORLD_FRAME, FLU_BODY_FRAME, ned_to_enu_vec(pos_ned),
                       quat_ned_frd_to_enu_flu(q))])

    def due(self, stamp_ns: int) -> bool:
        """Whether a sample stamped ``stamp_ns`` gets a /tf message: the first, or
        ``period_ns`` after the last one sent (a stamp before the last one, a
        bag played again, starts anew)."""
        last = self._last_ns
        return last is None or not last <= stamp_ns < last + self.period_ns

    def tf_from_pose(self, stamp_ns: int, pos, quat, world: str, body: str):
        """(stamp, bytes) of /tf for a pose in the ``world``/``body`` conventions
        ('ned'/'enu', 'frd'/'flu': frames.world_convention), or None (not due,
        or not finite)."""
        from rov_description.frames import pose_to_ned_frd
        if not self.due(stamp_ns):
            return None
        pos, quat = pose_to_ned_frd(pos, quat, world, body)
        if not (np.isfinite(pos).all() and np.isfinite(quat).all()):
            return None
        self._last_ns = stamp_ns
        return stamp_ns, self.tf_cdr(stamp_ns, pos, quat)

    def tf_from_odometry(self, data) -> tuple[int, bytes] | None:
        import struct

        from rov_control.messages import odometry_from_cdr
        if len(data) < 12:
            return None
        sec, nsec = struct.unpack_from("<iI" if data[1] == 1 else ">iI", data, 4)
        if not self.due(sec * 1_000_000_000 + nsec):   # decoded only when due
            return None
        try:
            stamp, pos, quat = odometry_from_cdr(bytes(data))[:3]
        except ValueError:  # not a usable odometry sample: no transform for it
            return None
        if not (np.isfinite(pos).all() and np.isfinite(quat).all()):
            return None
        self._last_ns = stamp
        return stamp, self.tf_cdr(stamp, pos, quat)


def _peek_stamp(data) -> int | None:
    """The leading header stamp of a CDR message (ns), None if too short."""
    if len(data) < 12:
        return None
    sec, nsec = struct.unpack_from("<iI" if data[1] == 1 else ">iI", data, 4)
    return sec * 1_000_000_000 + nsec


class SceneRecorder:
    """The topics of ``TOPICS`` for a run: publishes them on ``node``
    (optional) and writes the same bytes to ``writer`` (a BagWriter, optional).

    ``start(stamp_ns)`` adds the topics, writes and publishes /tf_static and
    /robot_description (latched: a viewer that joins later still gets them);
    ``odometry(data)`` turns one odometry sample into /tf (at most one per
    ``TF_PERIOD_NS``) and a pose of /rov/path, ``reference(data)`` one
    reference sample into a pose of /rov/reference_path (``pose`` and
    ``reference_pose`` the same for values not yet CDR); ``finish()`` sends
    each path once more with its newest poses. Call them from the thread that
    writes the bag. ``topics``: the subset of ``TOPICS`` to make (default all;
    a played bag gets only those it lacks)."""

    def __init__(self, node=None, writer=None, scene: Scene | None = None, tap=None,
                 topics=None):
        """``tap(topic, type, data)``: also called with each message (the live
        view's ``Bridge.offer``, where nothing records)."""
        self.scene = scene or Scene()
        self.node, self.writer, self.tap = node, writer, tap
        self.topics = {t: TOPICS[t] for t in (TOPICS if topics is None else topics)}
        self.pubs: dict = {}
        self.counts = {t: 0 for t in self.topics}
        #: topic -> its ring of poses (the paths this recorder makes)
        self.paths = {t: PathRing(contract.WORLD_FRAME) for t in (PATH, REFERENCE_PATH)
                      if t in self.topics}
        self._path_sent: dict = {}   # topic -> stamp of its last message
        self._path_dirty: set = set()
        if node is not None:
            from nav_msgs.msg import Path as PathMsg
            from std_msgs.msg import String
            from tf2_msgs.msg import TFMessage
            classes = {TF_TYPE: TFMessage, DESCRIPTION_TYPE: String, PATH_TYPE: PathMsg}
            for topic, typ in self.topics.items():
                self.pubs[topic] = node.create_publisher(classes[typ], topic,
                                                         rclpy_qos(QOS[topic]))
        self._started = False

    def _emit(self, topic: str, data: bytes, stamp_ns: int) -> None:
        if self.writer is not None:
            self.writer.write(topic, data, stamp_ns, stamp_ns)
        pub = self.pubs.get(topic)
        if pub is not None:
            pub.publish(data)
        if self.tap is not None:
            self.tap(topic, TOPICS[topic], data)
        self.counts[topic] += 1

    def start(self, stamp_ns: int = 0) -> None:
        if self._started:
            return
        self._started = True
        if self.writer is not None:
            from rov_bringup.bag import qos as bag_qos
            for topic, typ in self.topics.items():
                pub = self.pubs.get(topic)
                offered = (bag_qos.from_rclpy(pub.qos_profile) if pub is not None
                           else bag_qos.qos_profile(**QOS[topic]))
                self.writer.add_topic(topic, typ, [offered])
        if TF_STATIC in self.topics:
            self._emit(TF_STATIC, self.scene.static_cdr(stamp_ns), stamp_ns)
        if ROBOT_DESCRIPTION in self.topics:
            self._emit(ROBOT_DESCRIPTION, self.scene.description_cdr(), stamp_ns)

    def _path_pose(self, topic: str, stamp_ns: int, pos, q_wxyz) -> None:
        ring = self.paths[topic]
        if not ring.add(stamp_ns, pos, q_wxyz):
            return
        self._path_dirty.add(topic)
        last = self._path_sent.get(topic)
        if last is None or not last <= stamp_ns < last + PATH_PERIOD_NS:
            self._send_path(topic, stamp_ns)

    def _send_path(self, topic: str, stamp_ns: int) -> None:
        self._path_sent[topic] = stamp_ns
        self._path_dirty.discard(topic)
        self._emit(topic, self.paths[topic].cdr(stamp_ns), stamp_ns)

    def odometry(self, data) -> None:
        """One odometry sample (CDR bytes, as recorded)."""
        if TF in self.topics:
            got = self.scene.tf_from_odometry(data)
            if got is not None:
                self._emit(TF, got[1], got[0])
        ring = self.paths.get(PATH)
        if ring is None:
            return
        stamp = _peek_stamp(data)
        if stamp is None or not ring.due(stamp):   # decoded only when due
            return
        from rov_control.messages import odometry_from_cdr
        try:
            stamp, pos, quat = odometry_from_cdr(bytes(data))[:3]
        except ValueError:  # not a usable odometry sample: no pose for it
            return
        self._path_pose(PATH, stamp, pos, quat)

    def reference(self, data) -> None:
        """One reference sample (trajectory_msgs/JointTrajectory CDR, as recorded)."""
        ring = self.paths.get(REFERENCE_PATH)
        if ring is None:
            return
        stamp = _peek_stamp(data)
        if stamp is None or not ring.due(stamp):
            return
        from rov_control.messages import reference_from_cdr
        try:
            stamp, eta_d = reference_from_cdr(bytes(data))[:2]
        except ValueError:  # not a usable reference (frame, shape): no pose for it
            return
        self.reference_pose(stamp, eta_d)

    def reference_pose(self, stamp_ns: int, eta_d) -> None:
        """One reference pose: eta_d = (x, y, z, phi, theta, psi), NED and ZYX Euler
        angles (Eq. 1's eta)."""
        if REFERENCE_PATH not in self.paths or not self.paths[REFERENCE_PATH].due(stamp_ns):
            return
        eta = [float(v) for v in eta_d]
        self._path_pose(REFERENCE_PATH, stamp_ns, eta[:3], euler_to_quat(*eta[3:6]))

    def pose(self, stamp_ns: int, pos, quat, world: str, body: str) -> None:
        """One pose (the batch engine's odometry, before it is CDR), in the
        ``world``/``body`` conventions ('ned'/'enu', 'frd'/'flu')."""
        ring = self.paths.get(PATH)
        tf_due = TF in self.topics and self.scene.due(stamp_ns)
        if not (tf_due or (ring is not None and ring.due(stamp_ns))):
            return
        if tf_due:
            got = self.scene.tf_from_pose(stamp_ns, pos, quat, world, body)
            if got is not None:
                self._emit(TF, got[1], got[0])
        if ring is not None and ring.due(stamp_ns):
            from rov_description.frames import pose_to_ned_frd
            p, q = pose_to_ned_frd(pos, quat, world, body)
            self._path_pose(PATH, stamp_ns, p, q)

    def finish(self) -> None:
        """Send each path that got poses since its last message once more, stamped
        with its newest pose, so the bag's last path holds the whole trail."""
        for topic in sorted(self._path_dirty):
            ring = self.paths[topic]
            self._send_path(topic, ring.poses[-1][0])
