"""The simulator's step, ROS-free: the one place it is written.

``SimCore`` holds the true plant (plant.py) and the run's clock: control
step k is sim time t_k = k * control_period (an integer number of ns, no
drift), and one command is held over the control period's ``n_sub`` RK4
sub-steps of dt. Per control step:

    odometry()                the sample published for t_k, in the sim's frames
    check_command(...)        the command policy: frame id, finiteness, stamps
    accept(stamp, tau)        the command to apply from now on
    advance(tau)              integrate one control period (``sim_step``); k += 1

The two hooks where the simulator meets the world are ``odometry`` (what the
vehicle's sensing reports) and ``advance`` (what its actuators do with the
command):

* sensing: without a sensor (the paper's runs), the exact state at t_k; with
  an ``rov_sim.sensing.OdometrySensor`` (rate = the control rate), the newest
  measurement available at t_k: taken at t_k - latency, with its noise and
  bias. The sensor sees every RK4 step, so any latency that is a whole number
  of plant steps is exact. Deviation from a driver that stamps its odometry
  with the measurement time: the simulator stamps it with t_k, the time it is
  published, and the latency is the age of the state it carries; so the
  lockstep protocol still pairs odometry and reference by stamp (the
  reference node publishes one per /clock tick). Before the first
  measurement has come through the delay line (t < latency) the vehicle is
  taken to have rested at its initial state: the odometry at t = 0 is a
  measurement of x0.
* actuators: without an actuator model the command is integrated as it is
  (``Plant(saturate=...)`` as before); with an ``rov_sim.actuators.Actuators``
  (ideal, box or the eight thrusters with dead band and first-order lag) the
  plant integrates the realised wrench of every RK4 step, and the period's
  realised wrench (B f for the thrusters' mean forces f) and the forces are
  kept for recording (``applied``, ``thrust``).

The period itself is one compiled function, ``rov_sim.step.sim_step``
(command check -> actuators -> RK4 sub-steps -> sensing), over the state
arrays this class owns (``arrays``: its own, the plant's, the actuators' and
the sensor's); ``advance`` calls it once. sim_node is decode -> this ->
encode (sim_node.py); the batch engine's Python loop calls the same object
once per step and its compiled loop calls ``sim_step`` on the same arrays
(rov_bringup/step/compiled.py), so the three agree to the last bit by
construction (tests/test_compiled_loop.py, tests/test_batch.py).
"""
from __future__ import annotations

import math

import numpy as np

from rov_description import frames
from rov_description.stamps import clock_check

from .plant import Plant
from .sensing import S_COUNT, S_NEXT, S_ZI
from .step import (A_DV, A_FCMD, A_QAVAIL, A_QMEAS, A_QSTAMP, A_SI, A_TAUS, A_X, A_Z, DIVERGED, DV_APPLIED,
                   DV_COMMAND, DV_SIZE, DV_STATE, FORCES, REJECTED, SENSING_OVERFLOW, SI_FORCES, SI_PK, SI_T0NS,
                   WRENCH, sim_arrays, sim_step, sim_step_plant)

NS = 1_000_000_000
_F64 = np.dtype(np.float64)


class SimCore:
    """The plant, the control-period clock and the command policy (module docstring).

    ``world_frame``, ``body_frame``: the frame ids of the odometry it publishes
    (NED or ENU, FRD or FLU); a command must come in ``body_frame``.
    ``k_end``: the run ends at control step k_end (0 = never)."""

    def __init__(self, plant: Plant, n_sub: int, control_period_ns: int, k_end: int = 0,
                 world_frame: str = "odom_ned", body_frame: str = "base_link_frd",
                 actuators=None, sensor=None, sensor_seed: int = 0):
        self.plant = plant
        self.n_sub, self.cp_ns, self.k_end = int(n_sub), int(control_period_ns), int(k_end)
        self.world_frame, self.body_frame = world_frame, body_frame
        self.world = frames.world_convention(world_frame)
        self.body = frames.body_convention(body_frame)
        self.ned_frd = self.world == "ned" and self.body == "frd"
        self.k = 0                    # control steps integrated
        self.last_applied_ns = None   # stamp of the last command accepted
        self.last_tau = np.zeros(6)   # the command held (FRD)
        self.last_forces = None       # or the per-thruster forces held
        self.actuators, self.sensor = actuators, sensor
        if actuators is not None and plant.saturate:
            raise ValueError("an actuator model and Plant(saturate=True) together would clip twice")
        if sensor is not None and sensor.period_ns != self.cp_ns:
            raise ValueError(f"sensing.rate_hz: the odometry period ({sensor.period_ns * 1e-9:g} s) "
                             f"must equal the control period ({self.cp_ns * 1e-9:g} s): the "
                             f"controller runs at the odometry's rate")
        #: the realised wrench of the last control period (FRD) and the thrusters'
        #: mean forces over it (None without an actuator model / thrusters)
        self.applied = None
        self.thrust = None
        self._meas = None             # the sensor's newest measurement (13)
        if sensor is not None:
            sensor.reset(sensor_seed, 0)
            x0 = plant.state_array
            sensor.sample(0, x0)              # the measurement taken at t = 0 ...
            self._meas = sensor.measure(x0)   # ... and what is published before it arrives
        if actuators is not None:
            actuators.reset()
        #: the arguments of the compiled step (rov_sim.step.sim_arrays): this core's
        #: state arrays, the plant's, the actuators' and the sensor's own
        self._bare = actuators is None and sensor is None
        self._args = list(sim_arrays(plant, actuators, sensor, self.n_sub, self.cp_ns,
                                     self._meas if self._meas is not None else np.zeros(13)))

    @classmethod
    def build(cls, spec, vehicle, eta0, nu0, world_frame: str = "odom_ned",
              body_frame: str = "base_link_frd") -> "SimCore":
        """The run's core from its validated fields (``rov_sim.schema.SimFields``:
        vehicle, dt, control_period, duration, uncertainty, disturbance, saturate,
        actuators, sensing), the loaded ``vehicle`` and the initial state: what
        sim_node and the batch engine both build. ``duration`` 0 = never ends."""
        from .actuators import Actuators
        from .plant import Disturbance, Uncertainty
        from .sensing import OdometrySensor

        plant = Plant(vehicle, dt=spec.dt, uncertainty=Uncertainty(**spec.uncertainty.model_dump()),
                      disturbance=Disturbance(**spec.disturbance.model_dump()),
                      saturate=spec.saturate)
        plant.reset(eta0, nu0, t0=0.0)
        cp = spec.control_period
        n_sub, cp_ns = round(cp / spec.dt), round(cp * NS)
        # the run ends at the first control instant at or after duration
        k_end = math.ceil(spec.duration / cp - 1e-9) if spec.duration > 0 else 0
        act = spec.actuators
        actuators = None if act.kind == "ideal" else Actuators(vehicle, act.config())
        scfg = spec.sensing.config()
        sensor = None if scfg is None else OdometrySensor(scfg, spec.dt)
        return cls(plant, n_sub, cp_ns, k_end, world_frame, body_frame, actuators, sensor,
                   spec.sensing.seed)

    # ---- clock ----------------------------------------------------------------------
    @property
    def stamp_ns(self) -> int:
        """Sim time of control step k, ns."""
        return self.k * self.cp_ns

    @property
    def finished(self) -> bool:
        """The last control step of the run is reached (its state is the final one)."""
        return bool(self.k_end) and self.k >= self.k_end

    # ---- the sensing hook --------------------------------------------------------------
    def odometry(self):
        """The odometry sample of the current state, in the sim's frame
        conventions: (position, quaternion [w x y z], twist [v, omega]), copies."""
        x = self.plant.state_array if self._meas is None else self._meas
        if self.ned_frd:   # views of one copy (one allocation instead of three)
            c = x.copy()
            return c[0:3], c[3:7], c[7:13]
        p, q = frames.pose_from_ned_frd(x[0:3], x[3:7], self.world, self.body)
        return p, q, frames.twist_from_frd(x[7:13], self.body)

    def truth(self):
        """The plant's exact state (NED position, quaternion [w x y z], FRD twist), copies."""
        x = self.plant.state_array
        return x[0:3].copy(), x[3:7].copy(), x[7:13].copy()

    # ---- the command policy -----------------------------------------------------------
    def check_command(self, stamp_ns: int, frame_id: str, tau, now_ns: int | None = None,
                      future_tolerance_ns: int = 0, timeout_ns: int | None = None):
        """-> (tau_frd, None, "") for a command to accept, (None, "duplicate", "") for
        the one already accepted (an answer to a re-published state), or
        (None, reason, text) for one to reject: a frame other than ``body_frame``,
        NaN/Inf, a stamp older than the last accepted command.

        Real time (``now_ns``, the simulator's wall clock): also a stamp more than
        ``future_tolerance_ns`` ahead of it ("future": a command stamped 1 h ahead
        would otherwise lock out every later, correctly stamped one until the
        clock passed it) or more than ``timeout_ns`` behind it ("stale"): the
        clock rule every node shares, ``rov_description.stamps.clock_check``."""
        if frame_id != self.body_frame:
            return None, "wrong_frame", f"frame_id {frame_id!r}, expected {self.body_frame!r}"
        vals = tau.tolist() if type(tau) is np.ndarray else tau   # Python floats: faster to check
        if not all(map(math.isfinite, vals)):
            return None, "non_finite", f"wrench {list(tau)} holds NaN/Inf"
        bad = self._check_stamp(stamp_ns, now_ns, future_tolerance_ns, timeout_ns)
        if bad is not None:
            return bad
        if self.body == "flu":
            return frames.wrench_to_frd(tau, "flu"), None, ""
        return np.array(vals, dtype=float), None, ""

    def _check_stamp(self, stamp_ns, now_ns, future_tolerance_ns, timeout_ns):
        """The stamp rules every command follows: None, or (None, reason, text) for
        one off the clock (real time), already applied, or older than the last."""
        bad = clock_check(stamp_ns, now_ns, timeout_ns, future_tolerance_ns)
        if bad is not None:   # the clock rule every node shares
            return None, *bad
        if stamp_ns == self.last_applied_ns:
            return None, "duplicate", ""
        if self.last_applied_ns is not None and stamp_ns < self.last_applied_ns:
            return None, "stamp_in_past", (
                f"stamp {stamp_ns * 1e-9:.9f} s is older than the last applied command "
                f"({self.last_applied_ns * 1e-9:.9f} s)")
        return None

    def check_thrust_command(self, stamp_ns: int, names, forces, now_ns: int | None = None,
                             future_tolerance_ns: int = 0, timeout_ns: int | None = None):
        """The command policy for per-thruster forces (a driver's thruster
        commands, rov_control's allocator_node): -> (forces in the order of the
        actuator model's thrusters, None, "") or (None, reason, text) as
        ``check_command`` (with its real-time stamp rules); every thruster named
        once, the forces finite."""
        act = self.actuators
        if act is None or act.kind != "thrusters":
            return None, "no_thrusters", "per-thruster commands need actuators.kind thrusters"
        if len(names) != len(forces) or sorted(names) != sorted(act.names):
            return None, "wrong_names", (f"names {list(names)}, expected each of "
                                         f"{list(act.names)} once")
        if not all(map(math.isfinite, forces)):
            return None, "non_finite", f"forces {list(forces)} hold NaN/Inf"
        bad = self._check_stamp(stamp_ns, now_ns, future_tolerance_ns, timeout_ns)
        if bad is not None:
            return bad
        by_name = dict(zip(names, forces))
        return np.array([by_name[n] for n in act.names], dtype=float), None, ""

    def accept(self, stamp_ns: int, tau_frd, forces=None) -> None:
        """The command stamped ``stamp_ns`` (FRD wrench, or per-thruster
        ``forces`` with the wrench B f) is the one held from now on."""
        self.last_applied_ns = stamp_ns
        self.last_tau = tau_frd
        self.last_forces = forces

    # ---- the actuator hook ------------------------------------------------------------
    def advance(self, tau_frd, forces=None) -> None:
        """Integrate one control period with ``tau_frd`` held (or, with
        ``forces``, the per-thruster force commands of ``check_thrust_command``):
        one call of the compiled step, ``rov_sim.step.sim_step``, on the arrays
        this core owns (``sim_step_plant`` without actuators and sensor: the
        same step, passed only the plant's arrays). Raises ValueError for a
        command that is not finite (nothing changes) and
        rov_sim.plant.PlantDiverged (k is not advanced)."""
        a, plant, sensor = self._args, self.plant, self.sensor
        if a[A_X] is not plant._xa:   # the plant was reset: its new state array
            a[A_X] = plant._xa
        si = a[A_SI]
        t0_ns = self.k * self.cp_ns
        si[SI_PK], si[SI_T0NS] = plant._k, t0_ns
        if sensor is not None:
            self._room_for_sensing(t0_ns)
        if forces is None:
            u, mode, n = tau_frd, WRENCH, 6
        else:
            u, mode, n = forces, FORCES, len(a[A_FCMD])
        if not (type(u) is np.ndarray and u.dtype is _F64 and u.shape == (n,)):
            u = np.array(u, dtype=float).reshape(-1)
            if u.shape != (n,):   # the compiled step reads n entries
                raise ValueError(f"{'forces' if mode == FORCES else 'tau'}: must be {n} "
                                 f"numbers, got {u.size}")
        if si[SI_FORCES] != mode:
            si[SI_FORCES] = mode
        if self._bare:   # neither actuators nor a sensor: only the plant's arrays
            # (sim_arrays' first eight: si, sf, P, x, tmax, dist, cur, wk)
            code = sim_step_plant(u, si, a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[A_TAUS],
                                  a[A_DV])
        else:
            code = sim_step(u, *a)
        plant._k = int(si[SI_PK])
        if code == REJECTED:
            raise ValueError(f"tau: every entry must be finite, got {np.asarray(u).tolist()}")
        act = self.actuators
        if act is not None:
            if act.kind == "thrusters":
                self.thrust = act.f_mean.copy()
                self.applied = act.model.B @ self.thrust   # numpy's B f, what is recorded
            else:
                self.applied = a[A_TAUS][0].copy()
        elif sensor is not None:
            self.applied = np.asarray(tau_frd, dtype=float)
        if code == DIVERGED:
            dv = a[A_DV]
            plant._diverged(dv[DV_STATE:DV_COMMAND].copy(), dv[DV_COMMAND:DV_APPLIED].copy(),
                            dv[DV_APPLIED:DV_SIZE].copy())
        if code == SENSING_OVERFLOW:   # cannot happen: _room_for_sensing made room
            raise RuntimeError("sensing: the delay line overflowed or ran out of normals")
        self.k += 1

    def _room_for_sensing(self, t0_ns: int) -> None:
        """Before a control period from t0_ns: the normals of the measurements it
        takes, drawn from the sensor's generator in its order (12 each), and room in
        the delay line for them."""
        sensor, a = self.sensor, self._args
        ss = sensor.ss
        t_max = t0_ns + self.n_sub * sensor.step_ns
        nxt = int(ss[S_NEXT])
        m = (t_max - nxt) // sensor.period_ns + 1 if t_max >= nxt else 0
        if ss[S_COUNT] + m > sensor.qavail.shape[0]:
            while ss[S_COUNT] + m > sensor.qavail.shape[0]:
                sensor._grow()
            a[A_QAVAIL], a[A_QSTAMP], a[A_QMEAS] = sensor.qavail, sensor.qstamp, sensor.qmeas
        ss[S_ZI] = 0
        if sensor._noisy and m:
            a[A_Z] = sensor.rng.standard_normal((m, 12))

    def arrays(self) -> list:
        """The arguments of ``sim_step`` after its ``t0_ns`` (``rov_sim.step.sim_arrays``):
        this core's state, for a compiled loop that steps it (rov_bringup.step.compiled)."""
        a = self._args
        a[A_X] = self.plant._xa
        a[A_SI][SI_PK] = self.plant._k
        return a
