"""robust_ptnftsmc against ptnftsmc (sign) under suite-R-like conditions, seeded.

    python benchmarks/bench_robust.py [--runs 20] [--controllers robust_ptnftsmc,ptnftsmc]
                                      [--rate 50] [--latency 0.02] [--tc-scale 1]

One run (``run(seed, conditions) -> metrics dict``, reusable by a Monte Carlo
engine): the project's plant (rov_sim.plant.Plant, RK4 at 1 ms, wrench clipped
to the box Vehicle.tau_max: ``saturate=True``) with, drawn per run from the
seed:

* model error: dM, dC, dD, dg each uniform in [-0.2, 0.2] (rov_sim Uncertainty);
* water current: speed uniform in [0, 0.2] m/s, random direction (horizontal
  +- 30 deg from level);
* disturbance: 5 N on X, Y, Z and 0.5 N m on K, M, N, sin at 0.125 Hz (8 s, a
  wave-like period), random phase per axis;
* initial error: position 1-5 m in a random direction, attitude 0-0.5 rad about
  a random axis, from rest;
* odometry: sampled at the control rate (default 50 Hz), latency 20 ms, Gaussian
  noise (sigma) 0.01 m on position, 0.005 rad on attitude (rotation vector),
  0.01 m/s on linear and 0.005 rad/s on angular velocity (the figures are this
  benchmark's choice; docs/controllers.md states them);
* reference: helix of radius 5 m at 0.03 rad/s (0.15 m/s along the path),
  depth rate -0.05 m/s, heading along the path: a path the BlueROV2 Heavy can
  follow inside the box (its surge drag at 0.15 + 0.2 m/s of head current is ~22 N).

Metrics (true state, not the noisy odometry): converged = position error <=
0.05 m and geodesic attitude error <= 0.05 rad from T_conv to the end;
T_conv/Tc (Tc the controller's own estimate, robust_ptnftsmc: the T it planned
with); steady RMS position / attitude error over the last 15 s; total
variation of the commanded (clipped) wrench per second, sum_k |tau_k -
tau_k-1|_1 / duration (N/s, forces and moments summed as numbers).
"""
from __future__ import annotations

import argparse
import math
import time

import numpy as np

from rov_description import load_vehicle
from rov_description.frames import euler_to_quat, quat_angle_between, quat_mul
from rov_description.model import VehicleModel
from rov_control.controllers import default_params, load_controller
from rov_control.measurement import AttitudeUnwrapper, measurement_from_state
from rov_control.reference import make_trajectory
from rov_sim.plant import Disturbance, Plant, Uncertainty

DEFAULTS = dict(
    rate_hz=50.0, latency=0.02, duration=60.0, model_error=0.2, current_max=0.2,
    dist_force=5.0, dist_moment=0.5, dist_freq=0.125, e0_pos=(1.0, 5.0), e0_att=(0.0, 0.5),
    noise_pos=0.01, noise_att=0.005, noise_vel=0.01, noise_rate=0.005,
    helix=dict(radius=5.0, angular_rate=0.03, depth_rate=-0.05, center_x=0.0, center_y=0.0,
               z0=5.0),
    band_pos=0.05, band_att=0.05, steady_window=15.0, gains=None, tc_scale=1.0, tc_mode="fixed",
)


def _rotvec_quat(r):
    a = float(np.linalg.norm(r))
    if a < 1e-15:
        return np.array([1.0, 0.0, 0.0, 0.0])
    return np.concatenate(([math.cos(a / 2)], math.sin(a / 2) * np.asarray(r) / a))


def _unit(rng):
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def draw(seed: int, conditions: dict | None = None) -> dict:
    """The per-run random draws of ``run`` (model error, current, phases, initial error)."""
    c = {**DEFAULTS, **(conditions or {})}
    rng = np.random.default_rng(seed)
    me = c["model_error"]
    unc = dict(zip(("dM", "dC", "dD", "dg"), rng.uniform(-me, me, 4).tolist()))
    speed = rng.uniform(0.0, c["current_max"])
    az, el = rng.uniform(0, 2 * math.pi), rng.uniform(-math.pi / 6, math.pi / 6)
    current = speed * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az),
                                math.sin(el)])
    phase = rng.uniform(0, 2 * math.pi, 6)
    dpos = _unit(rng) * rng.uniform(*c["e0_pos"])
    datt = _unit(rng) * rng.uniform(*c["e0_att"])
    noise_seed = int(rng.integers(2 ** 31))
    return dict(unc=unc, current=current, phase=phase, dpos=dpos, datt=datt, noise_seed=noise_seed)


def run(seed: int, conditions: dict | None = None, controller: str = "robust_ptnftsmc") -> dict:
    """One seeded closed-loop run (module docstring) -> metrics dict."""
    c = {**DEFAULTS, **(conditions or {})}
    d = draw(seed, c)
    veh = load_vehicle()
    amp = np.array([c["dist_force"]] * 3 + [c["dist_moment"]] * 3)
    dist = Disturbance(amplitude=amp, frequency_hz=np.full(6, c["dist_freq"]), phase=d["phase"],
                       current_ned=d["current"])
    plant = Plant(veh, dt=0.001, uncertainty=Uncertainty(**d["unc"]), disturbance=dist,
                  saturate=True)
    traj = make_trajectory("helix", c["helix"])
    ref0 = traj.sample(0.0)
    q_d0 = euler_to_quat(*ref0.eta_d[3:])
    q0 = quat_mul(q_d0, _rotvec_quat(d["datt"]))
    from rov_description.frames import quat_to_euler
    eta0 = np.concatenate((ref0.eta_d[:3] + d["dpos"], quat_to_euler(q0)))
    plant.reset(eta0)
    gains = {**default_params(controller), **(c["gains"] or {})}
    ctrl = load_controller(controller)(VehicleModel(veh), gains)
    if controller == "robust_ptnftsmc":
        # this plant takes the wrench at once: no thruster lag for the observer to model
        ctrl.configure({"control_period": 1.0 / c["rate_hz"], "actuator_time_constant": 0.0})
    if c["tc_scale"] != 1.0 and "Tc" in ctrl.params:
        ctrl.configure({"Tc": ctrl.params["Tc"] * c["tc_scale"]})
    lim = np.array(getattr(ctrl, "tau_limit", plant.tau_max), dtype=float)
    peak = 0.0   # largest |tau_raw_i| / limit_i (robust: its box; others: Vehicle.tau_max)
    rng = np.random.default_rng(d["noise_seed"])
    unwrap = AttitudeUnwrapper(seed=eta0[3:])
    h_ms = int(round(1000.0 / c["rate_hz"]))
    lat_ms = int(round(1000.0 * c["latency"]))
    n_ms = int(round(1000.0 * c["duration"]))
    hist = {}            # ms -> true state (13), kept for the latency
    t_log, ep_log, ea_log = [], [], []
    tau = np.zeros(6)
    tv = 0.0
    tau_prev = None
    k_ms = 0
    x = plant.state_array
    hist[0] = x.copy()
    while k_ms < n_ms:
        # measurement: the true state lat_ms ago (the initial state before t = lat)
        xm = hist.get(max(0, k_ms - lat_ms))
        p = xm[0:3] + rng.normal(scale=c["noise_pos"], size=3)
        q = quat_mul(xm[3:7], _rotvec_quat(rng.normal(scale=c["noise_att"], size=3)))
        nu = xm[7:13] + np.concatenate((rng.normal(scale=c["noise_vel"], size=3),
                                        rng.normal(scale=c["noise_rate"], size=3)))
        meas = measurement_from_state(p, q, nu, unwrap)
        ref = traj.sample(k_ms / 1000.0 - 0.0)
        if k_ms == 0 and c["tc_mode"] != "fixed" and controller == "robust_ptnftsmc":
            tmin = ctrl.min_feasible_tc(meas, ref)
            ctrl.configure({"Tc": tmin * (2.0 if c["tc_mode"] == "twice" else 1.0)})
        out = ctrl.compute(meas, ref)
        if k_ms == 0:   # long enough to see the steady state after the planned T
            tc0 = ctrl.convergence_estimate() or 0.0
            n_ms = max(n_ms, int(round(1000.0 * (tc0 + c["steady_window"] + 5.0))))
        tau = np.clip(out.tau, -plant.tau_max, plant.tau_max)
        peak = max(peak, float(np.max(np.abs(out.tau_raw) / lim)))
        if tau_prev is not None:
            tv += float(np.abs(tau - tau_prev).sum())
        tau_prev = tau
        # integrate one control period in chunks, keeping the states the latency needs
        # (the measurement of step j is the state at j h - lat)
        end = k_ms + h_ms
        while k_ms < end:
            nxt = end
            snap = ((k_ms + lat_ms) // h_ms + 1) * h_ms - lat_ms   # next j h - lat > k_ms
            if k_ms < snap < end:
                nxt = snap
            plant.step(tau, nxt - k_ms)
            k_ms = nxt
            if (k_ms + lat_ms) % h_ms == 0:
                hist[k_ms] = plant.state_array.copy()
        for key in [kk for kk in hist if kk < k_ms - lat_ms - h_ms]:
            del hist[key]
        # log the true error once per control period
        r = traj.sample(k_ms / 1000.0)
        xs = plant.state_array
        t_log.append(k_ms / 1000.0)
        ep_log.append(float(np.linalg.norm(xs[0:3] - r.eta_d[:3])))
        ea_log.append(quat_angle_between(xs[3:7], euler_to_quat(*r.eta_d[3:])))
    t = np.array(t_log)
    ep, ea = np.array(ep_log), np.array(ea_log)
    inside = (ep <= c["band_pos"]) & (ea <= c["band_att"])
    if inside[-1]:
        out_idx = np.nonzero(~inside)[0]
        t_conv = float(t[out_idx[-1] + 1]) if out_idx.size else float(t[0])
    else:
        t_conv = math.inf
    tc = ctrl.convergence_estimate()
    tc = math.nan if tc is None else float(tc)   # NFTSMC has none
    w = t >= t[-1] - c["steady_window"]
    duration = n_ms / 1000.0
    return dict(seed=seed, controller=controller, duration=duration, converged=bool(inside[-1]), t_conv=t_conv,
                tc=tc, t_conv_over_tc=t_conv / tc,
                tc_min=getattr(ctrl, "tc_min", math.nan),
                rms_pos=float(np.sqrt(np.mean(ep[w] ** 2))),
                rms_att=float(np.sqrt(np.mean(ea[w] ** 2))),
                max_pos_final=float(ep[w].max()), tv_per_s=tv / duration,
                e0_pos=float(np.linalg.norm(d["dpos"])), e0_att=float(np.linalg.norm(d["datt"])),
                bounded_share=ctrl.n_bounded / max(1, ctrl.n_steps), peak_tau_ratio=peak)


def summarize(rows):
    conv = [r for r in rows if r["converged"]]
    ratio = np.array([r["t_conv_over_tc"] for r in conv]) if conv else np.array([math.nan])
    tconv = np.array([r["t_conv"] for r in conv]) if conv else np.array([math.nan])
    f = lambda k: np.array([r[k] for r in rows])  # noqa: E731
    return dict(n=len(rows), success=len(conv) / len(rows), t_conv_med=float(np.median(tconv)),
                ratio_med=float(np.median(ratio)), ratio_min=float(np.min(ratio)),
                ratio_max=float(np.max(ratio)),
                rms_pos_med=float(np.median(f("rms_pos"))), rms_pos_max=float(np.max(f("rms_pos"))),
                rms_att_med=float(np.median(f("rms_att"))), rms_att_max=float(np.max(f("rms_att"))),
                tv_med=float(np.median(f("tv_per_s"))),
                tc_med=float(np.nanmedian(f("tc"))) if np.isfinite(f("tc")).any() else math.nan, bounded=float(np.median(f("bounded_share"))),
                peak_med=float(np.median(f("peak_tau_ratio"))))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--seed0", type=int, default=0)
    ap.add_argument("--controllers", default="robust_ptnftsmc,ptnftsmc")
    ap.add_argument("--rate", type=float, default=DEFAULTS["rate_hz"])
    ap.add_argument("--latency", type=float, default=DEFAULTS["latency"])
    ap.add_argument("--duration", type=float, default=DEFAULTS["duration"])
    ap.add_argument("--tc-scale", type=float, default=1.0,
                    help="multiply the controller's Tc (robust: its smallest feasible Tc is "
                         "used if longer)")
    ap.add_argument("--tc-mode", choices=("fixed", "min", "twice"), default="fixed",
                    help="robust_ptnftsmc: Tc as configured (fixed; stretched to the smallest "
                         "feasible if shorter), the smallest feasible Tc from the initial "
                         "error (min), or twice it (twice)")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="a robust_ptnftsmc gain (float), repeatable")
    a = ap.parse_args(argv)
    extra = {}
    for kv in a.param:
        k, _, v = kv.partition("=")
        extra[k] = float(v)
    cond = dict(rate_hz=a.rate, latency=a.latency, duration=a.duration, tc_scale=a.tc_scale,
                tc_mode=a.tc_mode)
    print(f"conditions: {a.runs} seeds from {a.seed0}, {a.rate:g} Hz, latency {a.latency:g} s, "
          f"{a.duration:g} s runs (longer if Tc + 20 s is), Tc mode {a.tc_mode}, +-20 % model error, current <= 0.2 m/s, noise and wave "
          f"disturbance as in the module docstring, wrench clipped to Vehicle.tau_max"
          + (f"; robust_ptnftsmc gains {extra}" if extra else ""))
    results = {}
    for name in a.controllers.split(","):
        t0 = time.perf_counter()
        c_name = {**cond, "gains": extra} if name == "robust_ptnftsmc" and extra else cond
        rows = [run(a.seed0 + i, c_name, name) for i in range(a.runs)]
        results[name] = rows
        s = summarize(rows)
        print(f"{name:16s} success {s['success']:.2f} ({s['n']} runs)  T_conv median "
              f"{s['t_conv_med']:.1f} s, T_conv/Tc median "
              f"{s['ratio_med']:.2f} [{s['ratio_min']:.2f}, {s['ratio_max']:.2f}] (Tc median "
              f"{s['tc_med']:.1f} s)  steady RMS pos median {100 * s['rms_pos_med']:.2f} cm "
              f"(max {100 * s['rms_pos_max']:.2f})  att median {s['rms_att_med']:.4f} rad "
              f"(max {s['rms_att_max']:.4f})  TV {s['tv_med']:.1f} N/s  clipped share "
              f"{s['bounded']:.2f}  peak |tau_raw|/limit median {s['peak_med']:.2f}  "
              f"[{time.perf_counter() - t0:.1f} s wall]")
    names = list(results)
    for other in names[1:]:
        a_, b_ = results[names[0]], results[other]
        r = np.array([x["tv_per_s"] / y["tv_per_s"] for x, y in zip(a_, b_) if y["tv_per_s"] > 0])
        print(f"TV ratio {names[0]} / {other} on the same seeds: median {np.median(r):.4f}, "
              f"max {np.max(r):.4f}")
    return results


if __name__ == "__main__":
    main()
