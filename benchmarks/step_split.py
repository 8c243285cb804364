"""Where a compiled control step's time goes: the split of one run of the batch
engine's compiled loop (rov_bringup.step.compiled) into its parts, measured.

    python benchmarks/step_split.py [--experiment realistic] [--controller robust_ptnftsmc]
        [--repeat 3]

The loop is run twice in this process, A B A B: as it ships (``_run_steps``),
and as an instrumented copy that calls the same compiled kernels in the same
order and reads the processor's cycle counter (LLVM's ``readcyclecounter``,
``rdtsc``) around each part. The copy's rows must have the digest of the
shipped loop's (the same numbers to the last bit, checked and printed): it is
the same computation. Its parts:

    reference     reference_into (Trajectory.sample's kernel)
    controller    pre_law (odometry check, measurement, eq. 17-18), the law,
                  post_law (eq. 4 where the law does not form its wrench, the
                  state row)
    recording     _put_row, the truth row, the actuation rows
    actuators     the allocation and dead band (thrusters_command), the lag over
                  the period's RK4 steps (thrusters_advance_steps), the box clip
    plant         the period's RK4 steps (_rk4_steps: eq. 1-2, the current,
                  the waves' disturbance), one call per sub-step
    sensing       sense at every sub-step (sampling, noise, the delay line)

For robust_ptnftsmc the law is split too: its ``robust_step`` is compiled
again from its own source with each call of a named part timed (the
predictor ``_predict``, the filter ``kf_*`` and ``osc_advance``, the lag mean
``_applied_mean``, the errors on SO(3), the plan ``plan_tc`` and ``profile``,
the wrench's parts, the allocation onto the envelope ``alloc_kernel``); what is
left is the law's own code between them (its temporaries, the guards, the
history of commands). The RK4 step's disturbance and current are split from
the dynamics by replaying a period's sub-steps from a state of the run with
each switched off (the cost of the same call with and without).

Cycle counts are turned into CPU time by the instrumented loop's own CPU time
(time.process_time around its calls) over its cycles, so the parts add up to
that loop; the counter's own cost (a pair of reads, measured) is taken off each
of the law's parts (the wrappers' own reads stay in "the law's own code"). The
machine is shared: the figures move with the load (printed), so compare the
shares, and the two loops of one run (A B A B).

bench_robust_loop.py's speed part prints this split beside its ratio to the
lockstep graph.
"""
from __future__ import annotations

import argparse
import inspect
import math
import os
import sys
import textwrap
import time

import numpy as np

#: the buckets of the split, in print order
TOP = ("reference", "pre_law", "law", "post_law", "recording", "actuators: allocation",
       "actuators: lag", "plant: RK4 sub-steps", "sensing", "loop")
LAW = ("predictor (_predict)", "filter (kf_*, osc_advance)", "lag mean (_applied_mean)",
       "errors on SO(3)", "plan (plan_tc, profile)", "wrench parts (G^-1, n, nu_dot_cmd)",
       "allocation onto the envelope", "the law's own code")
#: the robust law's named calls, by bucket (index in LAW)
LAW_CALLS = {"_predict": 0, "kf_predict_n": 1, "kf_update_n": 1, "kf_init_n": 1,
             "osc_advance": 1, "_applied_mean": 2, "errors": 3, "plan_tc": 4, "profile": 4,
             "_G_inv": 5, "_n_of": 5, "nu_dot_current": 5, "_damping_at_plan": 5,
             "nu_dot_cmd": 5, "alloc_kernel": 6, "_onto_envelope": 6,
             "_onto_envelope_heap": 6}
NB = 32
ACC = np.zeros(NB, np.int64)   # cycles per bucket (TOP, then LAW at 16..)
CNT = np.zeros(NB, np.int64)   # calls per bucket
_LAW0 = 16


def _intrinsics():
    from llvmlite import ir
    from numba import types
    from numba.core import cgutils
    from numba.extending import intrinsic

    @intrinsic
    def tick(typingctx):
        def codegen(context, builder, signature, args):
            fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.IntType(64), []),
                                                "llvm.readcyclecounter")
            return builder.call(fn, [])
        return types.int64(), codegen

    def ptr_of(arr):
        @intrinsic
        def ptr(typingctx):
            def codegen(context, builder, signature, args):
                return builder.inttoptr(ir.Constant(ir.IntType(64), arr.ctypes.data),
                                        ir.PointerType(ir.IntType(64)))
            return types.CPointer(types.int64)(), codegen
        return ptr

    def add_of(arr):
        # arr[i] += v in compiled code by the array's address: no array object, so
        # callable from a function compiled without reference counts
        @intrinsic
        def add(typingctx, i, v):
            def codegen(context, builder, signature, args):
                base = builder.inttoptr(ir.Constant(ir.IntType(64), arr.ctypes.data),
                                        ir.PointerType(ir.IntType(64)))
                p = builder.gep(base, [args[0]])
                builder.store(builder.add(builder.load(p), args[1]), p)
                return context.get_dummy_value()
            return types.none(types.int64, types.int64), codegen
        return add
    return tick, ptr_of(ACC), ptr_of(CNT), add_of(ACC), add_of(CNT)


def _build():
    """The instrumented loop (and the robust law's instrumented copy)."""
    import numba
    from numba import carray

    from rov_control import step as cstep
    from rov_control.controllers import robust_loop
    from rov_control.reference import reference_into
    from rov_sim import step as sstep
    from rov_sim.actuators import forces_command, thrusters_advance_steps, thrusters_command
    from rov_sim.plant import _rk4_steps
    from rov_sim.sensing import S_COUNT, S_HEAD, S_NEXT, S_OVER, sense
    from rov_bringup.step import compiled as C
    from rov_bringup.step.rows import _put_row
    from rov_description.kernels import clip_box

    tick, acc_ptr, cnt_ptr, acc_add, cnt_add = _intrinsics()
    jit = numba.njit(cache=False, nogil=True)
    jit_nrt0 = numba.njit(cache=False, nogil=True, _nrt=False)   # as refcounts=False

    # ---- the robust law, again from its source, each named call timed ----------------
    # (compiled as the shipped ones are: without reference counts)
    ns = dict(vars(robust_loop))
    for name, k in LAW_CALLS.items():
        f = ns[name]
        params = list(inspect.signature(f.py_func).parameters)
        a = ", ".join(params)
        assert not any(p_.startswith("_w_") for p_ in params)
        src = (f"def _w({a}):\n    _w_t = tick()\n    _w_r = _f({a})\n"
               f"    acc_add({_LAW0 + 1 + k}, tick() - _w_t)\n"
               f"    cnt_add({_LAW0 + 1 + k}, 1)\n    return _w_r\n")
        g = {"tick": tick, "acc_add": acc_add, "cnt_add": cnt_add, "_f": f}
        exec(src, g)
        ns[name] = jit_nrt0(g["_w"])
    for fn in (robust_loop.robust_step, robust_loop.law_rows):
        src = textwrap.dedent(inspect.getsource(fn.py_func))
        src = "\n".join(line for line in src.splitlines() if not line.startswith("@"))
        exec(src, ns)
        ns[fn.py_func.__name__] = jit_nrt0(ns[fn.py_func.__name__])
    law_rows_t = ns["law_rows"]
    robust_answer = cstep._ROBUST_ANSWER
    pre_law, post_law, hold, law = cstep.pre_law, cstep.post_law, cstep.hold, cstep.law
    OK, FORMED, N_STATE = cstep.OK, cstep.FORMED, cstep.N_STATE
    K, KEND, CPNS, LAW_, TRAJ, SENSOR, ACT, SAT_OUT, ROW, APP_N = (
        C.K, C.KEND, C.CPNS, C.LAW, C.TRAJ, C.SENSOR, C.ACT, C.SAT_OUT, C.ROW, C.APP_N)
    BOUND = C.BOUND
    RUNNING, FINISHED, DIVERGED, REJECTED, OVERFLOW = (C.RUNNING, C.FINISHED, C.DIVERGED,
                                                       C.REJECTED, C.OVERFLOW)
    ACT_NONE, ACT_THRUSTERS, ACT_BOX = sstep.ACT_NONE, sstep.ACT_THRUSTERS, sstep.ACT_BOX
    (SI_T0NS, SI_FORCES, SI_NSUB, SI_STEPNS, SI_ACT, SI_SENSOR, SI_SUBSTEP, SI_SAT, SI_DIST_ON,
     SI_HAS_CUR, SI_MAXIT, SI_PK, SI_ITER) = (
        sstep.SI_T0NS, sstep.SI_FORCES, sstep.SI_NSUB, sstep.SI_STEPNS, sstep.SI_ACT,
        sstep.SI_SENSOR, sstep.SI_SUBSTEP, sstep.SI_SAT, sstep.SI_DIST_ON, sstep.SI_HAS_CUR,
        sstep.SI_MAXIT, sstep.SI_PK, sstep.SI_ITER)
    SF_DT, SF_T0, SF_DECAY, SF_GAIN, SF_DB_FWD, SF_DB_REV, SF_TOL = (
        sstep.SF_DT, sstep.SF_T0, sstep.SF_DECAY, sstep.SF_GAIN, sstep.SF_DB_FWD,
        sstep.SF_DB_REV, sstep.SF_TOL)
    DV_STATE, DV_COMMAND, DV_APPLIED, DV_SIZE = (sstep.DV_STATE, sstep.DV_COMMAND,
                                                 sstep.DV_APPLIED, sstep.DV_SIZE)
    _finite = sstep._finite
    ROBUST = len(cstep.LAWS) - 1

    @numba.njit(cache=False, nogil=True, _nrt=False)   # as sim_step: refcounts=False
    def sim_step_t(u, si, sf, P, x, tmax, dist, cur, wk, A, B, wts, lo, hi, fcmd, f, fbar,
                   fmean, astate, ab, taus, Z, sb, ss, qavail, qstamp, qmeas, meas, dv, acc):
        """sim_step (rov_sim.step), the same calls, each part timed into acc (its
        copy: a change there is made here too, or the digests differ)."""
        t0 = tick()
        if not _finite(u):
            return 1
        nsub = si[SI_NSUB]
        act = si[SI_ACT]
        if act == ACT_THRUSTERS:
            if si[SI_FORCES] != 0:
                forces_command(u, lo, hi, sf[SF_DB_FWD], sf[SF_DB_REV], fcmd, astate)
                si[SI_ITER] = 0
            else:
                si[SI_ITER] = thrusters_command(A, B, wts, u, lo, hi, sf[SF_DB_FWD],
                                                sf[SF_DB_REV], fcmd, astate, ab, sf[SF_TOL],
                                                si[SI_MAXIT])
            t1 = tick()
            acc[5] += t1 - t0
            thrusters_advance_steps(B, fcmd, f, sf[SF_DECAY], sf[SF_GAIN], lo, hi, nsub, taus,
                                    fbar, fmean)
            t0 = tick()
            acc[6] += t0 - t1
        elif act == ACT_BOX or act != ACT_NONE:
            w = taus[0]
            if act == ACT_BOX:
                clip_box(u, tmax, w)
            else:
                for j in range(6):
                    w[j] = u[j]
            for i in range(1, nsub):
                for j in range(6):
                    taus[i, j] = w[j]
            t1 = tick()
            acc[5] += t1 - t0
            t0 = t1
        wa = dv[DV_APPLIED:DV_SIZE]
        per_sub = si[SI_SUBSTEP] != 0
        n_calls = nsub if per_sub else 1
        n_each = 1 if per_sub else nsub
        for i in range(n_calls):
            wr = taus[i] if act != ACT_NONE else u
            if si[SI_SAT] != 0:
                clip_box(wr, tmax, wa)
            else:
                for j in range(6):
                    wa[j] = wr[j]
            done = _rk4_steps(P, x, wa, n_each, sf[SF_DT], sf[SF_T0], si[SI_PK], dist,
                              si[SI_DIST_ON] != 0, cur, si[SI_HAS_CUR] != 0,
                              dv[DV_STATE:DV_COMMAND], wk)
            t1 = tick()
            acc[7] += t1 - t0
            si[SI_PK] += done
            if done < n_each:
                for j in range(6):
                    dv[DV_COMMAND + j] = wr[j]
                return 2
            if si[SI_SENSOR] != 0:
                ts = si[SI_T0NS] + (i + 1) * si[SI_STEPNS]
                if ts >= ss[S_NEXT] or (ss[S_COUNT] > 0 and qavail[ss[S_HEAD]] <= ts):
                    sense(ts, x, ss, Z, sb[0], sb[1], qavail, qstamp, qmeas, meas)
                    if ss[S_OVER] != 0:
                        return 3
            t0 = tick()
            acc[8] += t0 - t1
        return 0

    @jit
    def run_steps_t(k_stop, I, F, Pc, kv, tmax_c, traj_p, ci, cf, ls, last_tau, T, V, has_tau,
                    has_state, X, app_w, thr_a, thr_r, si, sf, P, x, tmax, dist, cur, wk, A, B,
                    wts, lo, hi, fcmd, f, fbar, fmean, astate, ab, taus, Z, sb, ss, qavail,
                    qstamp, qmeas, meas, dv):
        """rov_bringup.step.compiled._run_steps, the same calls, each part timed: its
        temporaries, then the loop (``steps_t``, as ``_steps``)."""
        st = np.empty(V.shape[1] - 37)
        return steps_t(k_stop, I, F, Pc, kv, tmax_c, traj_p, ci, cf, ls, last_tau, T, V,
                       has_tau, has_state, X, app_w, thr_a, thr_r, si, sf, P, x, tmax, dist,
                       cur, wk, A, B, wts, lo, hi, fcmd, f, fbar, fmean, astate, ab, taus, Z,
                       sb, ss, qavail, qstamp, qmeas, meas, dv, np.empty((3, 6)), np.empty(13),
                       np.empty(18), np.empty(4), np.empty(6), np.empty(6), np.empty((5, 6)),
                       np.empty(6), np.empty(6), st, np.empty(st.shape[0] - N_STATE),
                       np.full(V.shape[1] - 37, np.nan), carray(acc_ptr(), NB),
                       carray(cnt_ptr(), NB))

    @jit_nrt0
    def steps_t(k_stop, I, F, Pc, kv, tmax_c, traj_p, ci, cf, ls, last_tau, T, V, has_tau,
                has_state, X, app_w, thr_a, thr_r, si, sf, P, x, tmax, dist, cur, wk, A, B,
                wts, lo, hi, fcmd, f, fbar, fmean, astate, ab, taus, Z, sb, ss, qavail,
                qstamp, qmeas, meas, dv, rd, o, mo, q_unit, e, ed, lout, tau_raw, tau, st, xo,
                nan_st, acc, cnt):
        """rov_bringup.step.compiled._steps, the same calls, each part timed (into
        acc, cnt: the counters' arrays)."""
        sensor = I[SENSOR] != 0
        act = I[ACT]
        while True:
            ta = tick()
            k = I[K]
            if k >= k_stop:
                return RUNNING
            t_ns = k * I[CPNS]
            src = meas if sensor else x
            for j in range(13):
                o[j] = src[j]
            t0 = tick()
            acc[9] += t0 - ta
            reference_into(I[TRAJ], traj_p, t_ns * 1e-9, rd)
            t1 = tick()
            acc[0] += t1 - t0
            t = t_ns * 1e-9
            code = pre_law(o[0:3], o[3:7], o[7:13], rd[0], rd[1], rd[2], ci, cf, False, mo,
                           q_unit, e, ed)
            t0 = tick()
            acc[1] += t0 - t1
            if code == OK:
                if I[LAW_] == ROBUST:
                    code = robust_answer[law_rows_t(t, mo, q_unit, rd[0], rd[1], rd[2], Pc, kv,
                                                    ls, F[BOUND], I[SAT_OUT] != 0, tmax_c, e,
                                                    ed, lout, xo, tau_raw, tau)]
                else:
                    code = law(I[LAW_], t, e, ed, rd[0], rd[1], rd[2], mo, q_unit, Pc, kv,
                               F[BOUND], I[SAT_OUT] != 0, tmax_c, ls, lout, xo, tau_raw, tau)
                t1 = tick()
                acc[2] += t1 - t0
                if code == OK or code >= FORMED:
                    code = post_law(code, lout, xo, Pc, mo, e, ed, F[BOUND], I[SAT_OUT] != 0,
                                    tmax_c, ci, tau_raw, tau, st, last_tau)
            else:
                t1 = t0
            if code != OK:
                hold(ci, code)
            held = code != OK
            t0 = tick()
            acc[3] += t0 - t1
            row = I[ROW]
            T[row] = t_ns
            _put_row(V[row], o[0:3], o[3:7], o[7:13], rd[0], rd[1], rd[2], last_tau,
                     nan_st if held else st)
            has_tau[row] = True
            has_state[row] = not held
            if sensor:
                for j in range(13):
                    X[row, j] = x[j]
            I[ROW] = row + 1
            t1 = tick()
            acc[4] += t1 - t0
            cnt[0] += 1
            if I[KEND] != 0 and k >= I[KEND]:
                return FINISHED
            si[SI_T0NS] = t_ns
            code = sim_step_t(last_tau, si, sf, P, x, tmax, dist, cur, wk, A, B, wts, lo, hi,
                              fcmd, f, fbar, fmean, astate, ab, taus, Z, sb, ss, qavail, qstamp,
                              qmeas, meas, dv, acc)
            t0 = tick()
            if code == 1:
                return REJECTED
            if code == 2:
                return DIVERGED
            if code != 0:
                return OVERFLOW
            app = I[APP_N]
            if act == ACT_THRUSTERS:
                for j in range(fcmd.shape[0]):
                    thr_a[app, j] = fcmd[j]
                    thr_r[app, j] = fmean[j]
            elif act != ACT_NONE:
                for j in range(6):
                    app_w[app, j] = taus[0, j]
            I[K] = k + 1
            if act != ACT_NONE:
                I[APP_N] = app + 1
            acc[4] += tick() - t0

    @jit
    def tick_cost(n):
        """Cycles of one pair of counter reads (their own cost), the least of n."""
        best = 1 << 62
        for _ in range(n):
            a = tick()
            b = tick()
            best = min(best, b - a)
        return best

    @jit
    def rk4_replay(P, x0, tau, n, h, t0, k0, dist, dist_on, cur, has_cur, bad, wk, reps):
        """reps periods of n RK4 steps from x0 (a copy each time) -> cycles per period."""
        x = np.empty(13)
        c = 0
        for _ in range(reps):
            for j in range(13):
                x[j] = x0[j]
            wk[8, 0] = np.nan
            a = tick()
            for i in range(n):
                _rk4_steps(P, x, tau, 1, h, t0, k0 + i, dist, dist_on, cur, has_cur, bad, wk)
            c += tick() - a
        return c / reps

    return run_steps_t, tick_cost, rk4_replay


def loop_cpu(fn, box):
    """``fn`` (a ``_run_steps``) with the CPU time of each call added to box[0]."""
    def timed(*args):
        t0 = time.process_time()
        try:
            return fn(*args)
        finally:
            box[0] += time.process_time() - t0
    return timed


def split(exp_name="realistic", controller="robust_ptnftsmc", repeat=3, quiet=False):
    """The split of one run (module docstring) -> dict of figures; printed unless quiet.
    CPU figures: the whole run (``simulate``: make_cores, the loop, the rows kept)
    and the loop alone (the calls of ``_run_steps``), per control step."""
    from rov_bringup.experiment.record import resolved_gains
    from rov_bringup.experiment.spec import load_experiment, with_overrides
    from rov_bringup.step import compiled, loop
    from rov_bringup.step.memory import MemoryRows

    exp = with_overrides(load_experiment(exp_name), {"controller": controller})
    g = resolved_gains(exp)
    steps = int(round(exp["duration"] / exp["control_period"]))
    loop.simulate(with_overrides(exp, {"duration": 1.0}), g, step="compiled")   # warm
    c0 = time.process_time()
    run_t, tick_cost, rk4_replay = _build()
    build_s = time.process_time() - c0
    shipped = compiled._run_steps
    pair = tick_cost(100000)

    def one(fn):
        ACC[:] = 0
        CNT[:] = 0
        box = [0.0]
        compiled._run_steps = loop_cpu(fn, box)
        try:
            mem = MemoryRows(steps + 2)
            t0 = time.process_time()
            loop.simulate(exp, g, memory=mem, step="compiled")
            return time.process_time() - t0, box[0], mem.digest()
        finally:
            compiled._run_steps = shipped

    one(run_t)   # warm the instrumented copy
    runs = {"shipped": [], "instrumented": []}
    accs = []
    for _ in range(repeat):
        for name, fn in (("shipped", shipped), ("instrumented", run_t)):
            cpu, lcpu, dg = one(fn)
            runs[name].append((cpu, lcpu, dg))
            if name == "instrumented":
                accs.append((lcpu, ACC.copy(), CNT.copy()))
    da, db = runs["shipped"][0][2], runs["instrumented"][0][2]
    if da != db:
        raise RuntimeError(f"the instrumented loop's rows differ from the shipped loop's "
                           f"({db} against {da}): the split would not be of this computation")
    lcpu, acc, cnt = min(accs, key=lambda r: r[0])   # the least loaded instrumented run
    n = cnt[0]
    tot = acc[:10].sum()
    us_per_cycle = lcpu / tot * 1e6   # the loop's CPU over its cycles
    per_step = acc[:10] / n * us_per_cycle
    lawc = np.zeros(len(LAW))
    for k in range(len(LAW) - 1):
        lawc[k] = (acc[_LAW0 + 1 + k] - cnt[_LAW0 + 1 + k] * pair) / n * us_per_cycle
    lawc[-1] = per_step[2] - lawc[:-1].sum()
    # the RK4 step's disturbance and current: a period's sub-steps replayed from a state
    # of the run, as run and with each switched off (CPU time of 2,000 periods, best of 3)
    from rov_bringup.step.loop import make_cores
    sim, core, traj = make_cores(with_overrides(exp, {"duration": 5.0}), g)
    compiled.run(sim, core, traj, MemoryRows(300))
    a = sim.arrays()
    P, x, dist, cur, wk = a[2], a[3].copy(), a[5], a[6], a[7]
    tau = np.array(core.last_tau)
    h = float(a[1][0])
    reps = 2000
    variants = {}
    for name, don, hc in (("as run", True, True), ("no waves", False, True),
                          ("no current", True, False), ("neither", False, False)):
        best = math.inf
        for _ in range(3):
            t0 = time.process_time()
            rk4_replay(P, x, tau, 20, h, 0.0, 5000, dist, don, cur, hc, np.empty(13),
                       wk.copy(), reps)
            best = min(best, (time.process_time() - t0) / reps * 1e6)
        variants[name] = best
    best = {k: (min(r[0] for r in v) / steps * 1e6, min(r[1] for r in v) / steps * 1e6)
            for k, v in runs.items()}
    res = {"shipped_us": best["shipped"][0], "shipped_loop_us": best["shipped"][1],
           "instrumented_us": best["instrumented"][0],
           "instrumented_loop_us": best["instrumented"][1],
           "top": dict(zip(TOP, per_step)), "law": dict(zip(LAW, lawc)),
           "rk4": variants, "digest": da, "pair_cycles": int(pair), "build_s": build_s,
           "load": os.getloadavg()[0], "repeat": repeat, "steps": steps}
    if not quiet:
        report(res, exp_name, controller)
    return res


def report(r, exp_name, controller):
    tot = sum(r["top"].values())
    print(f"the split of one compiled step: {exp_name}, {controller}, {r['steps']} control "
          f"steps, CPU per step, best of {r['repeat']} each, A B A B in one process: the "
          f"shipped loop {r['shipped_loop_us']:.1f} us ({r['shipped_us']:.1f} us with "
          f"make_cores and the rows' keeping, the whole simulate), the instrumented copy "
          f"{r['instrumented_loop_us']:.1f} us (its rows identical: digest {r['digest']}); "
          f"the parts below are the copy's loop, {r['pair_cycles']} cycles a counter pair "
          f"taken off each law part; load average {r['load']:.1f} (2 cores, shared)")
    print(f"  {'part':44s} {'us/step':>8s} {'share':>6s}")
    for k, v in r["top"].items():
        print(f"  {k:44s} {v:8.2f} {v / tot:6.1%}")
        if k == "law" and v > 1.0:
            for k2, v2 in r["law"].items():
                print(f"    {k2:42s} {v2:8.2f} {v2 / tot:6.1%}")
    v = r["rk4"]
    print(f"  a period's 20 RK4 sub-steps replayed alone (2,000 periods from a state at 5 s, "
          f"best of 3): {v['as run']:.2f} us as run, {v['no waves']:.2f} without the waves' "
          f"disturbance, {v['no current']:.2f} without the current, {v['neither']:.2f} with "
          f"neither: the waves {(v['as run'] - v['no waves']) / v['as run']:.0%} of the "
          f"RK4 steps' time (their sines), the current "
          f"{(v['as run'] - v['no current']) / v['as run']:.0%}")
    law = r["top"]["law"]
    print(f"  with the law at zero cost the loop would take {tot - law:.1f} us of the copy's "
          f"{tot:.1f} us per step ({law / tot:.0%} is the law)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--experiment", default="realistic")
    ap.add_argument("--controller", default="robust_ptnftsmc")
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)
    split(a.experiment, a.controller, a.repeat)
    return 0


if __name__ == "__main__":
    sys.exit(main())
