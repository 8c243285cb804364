"""A run's rows in memory instead of a bag (``MemoryRows``), in ``_put_row``'s
layout (step/rows.py): what the batch engine's metrics read, through the same
``run_from_series`` ``rov-analyze`` builds a run with from a bag."""
from __future__ import annotations

import math

import numpy as np
from rov_description import contract

from rov_bringup.step.rows import _ROW_HEAD, _ROW_WIDTH, _put_row


class _Series:
    """A recorded series appended a row at a time (the Python step loop) or a
    block of rows at a time (the compiled loop), kept in order: ``array()`` is
    the rows stacked, the array ``np.array`` of the rows as a list would give
    (the same dtype, shape and bytes); ``len`` the rows."""

    __slots__ = ("blocks", "rows", "n")

    def __init__(self):
        self.blocks, self.rows, self.n = [], [], 0

    def append(self, row) -> None:
        self.rows.append(row)
        self.n += 1

    def add_block(self, block: np.ndarray) -> None:
        if self.rows:
            self.blocks.append(np.array(self.rows))
            self.rows = []
        self.blocks.append(block)
        self.n += len(block)

    def __len__(self) -> int:
        return self.n

    def array(self, dtype=None) -> np.ndarray:
        parts = self.blocks + ([np.array(self.rows)] if self.rows else [])
        if not parts:
            return np.array([], dtype=dtype)
        a = parts[0] if len(parts) == 1 else np.concatenate(parts)
        return a if dtype is None else a.astype(dtype, copy=False)


class MemoryRows:
    """A run's recorded numbers kept in memory instead of a bag: per control
    step its stamp and the doubles a bag row holds (``_put_row``'s layout:
    odometry, reference, wrench, controller state), whether the wrench and the
    state were sent (a held command has no state; the step an exception cut
    short has neither). ``to_run`` gives the analysis' Run through the same
    function ``rov-analyze`` builds it with from a bag
    (``analysis.load.run_from_series``), so the metrics are the same
    (tests/test_montecarlo.py compares them with the metrics of the run's bag).
    60 s at 1 kHz: 60,001 rows x 81 doubles, 39 MB. The state columns follow
    the core's ``state_names`` (``use_state_names``, called by ``simulate``
    before the first row: STATE_NAMES and a plugin's STATE_EXTRA)."""

    def __init__(self, rows: int):
        rows = max(1, int(rows))
        self.T = np.empty(rows, dtype=np.int64)
        self.state_names: tuple = contract.STATE_NAMES
        self.V = np.empty((rows, _ROW_WIDTH))
        self.has_tau = np.zeros(rows, dtype=bool)
        self.has_state = np.zeros(rows, dtype=bool)
        self.n = 0
        self._nan_state = np.full(len(contract.STATE_NAMES), np.nan)
        self._nan_tau = np.full(6, np.nan)
        # runs with an actuator model: what sim_node publishes after each period
        # (/rov/applied_wrench; /rov/thrusters with thrusters), as the bag has them
        self.X = None   # (rows, 13) the exact state (/rov/ground_truth), runs with a sensing model
        self.actuated = False
        self.thruster_names: tuple = ()
        #: which step loop filled these rows ('compiled', 'python'; batch.simulate) and,
        #: for a run the compiled loop does not support, why (rov_bringup.step.compiled.unsupported)
        self.step: str | None = None
        self.step_fallback: str | None = None
        self._app_t, self._app_w, self._thr_t, self._thr_a, self._thr_r = (
            _Series(), _Series(), _Series(), _Series(), _Series())

    @staticmethod
    def planned_bytes(exp: dict) -> int:
        """What the rows of run ``exp`` take: per step the row's doubles, stamp and
        flags (658 B), the exact state of a sensing run (104 B) and, with an
        actuator model, the per-period wrench and thruster forces kept as Python
        objects (~0.7 kB). Measured on 10 s runs: 658 B a step for paper_base,
        1,450 B for realistic (this gives 658 and 1,462)."""
        rows = int(math.ceil(exp["duration"] / exp["control_period"] - 1e-9)) + 1
        actuated = (exp.get("actuators") or {}).get("kind", "ideal") != "ideal"
        sensing = bool((exp.get("sensing") or {}).get("enabled"))
        per_row = 8 * _ROW_WIDTH + 10 + (8 * 13 if sensing else 0) + (700 if actuated else 0)
        return rows * per_row

    def use_state_names(self, names) -> None:
        """The controller-state columns of these rows (before the first row)."""
        names = tuple(names)
        if names == self.state_names:
            return
        if self.n:
            raise ValueError("state_names: must be set before the first row")
        self.state_names = names
        self.V = np.empty((self.T.size, _ROW_HEAD + len(names)))
        self._nan_state = np.full(len(names), np.nan)

    def add_actuation(self, t_ns: int, applied, f_alloc=None, f_real=None) -> None:
        self._app_t.append(t_ns)
        self._app_w.append(np.array(applied, dtype=float))
        if f_alloc is not None:
            self._thr_t.append(t_ns)
            self._thr_a.append(np.array(f_alloc, dtype=float))
            self._thr_r.append(np.array(f_real, dtype=float))

    def add_actuation_block(self, t_ns: np.ndarray, applied: np.ndarray, f_alloc=None,
                            f_real=None) -> None:
        """``add_actuation`` for m periods at once (the compiled loop's): stamps (m,),
        the applied wrenches (m, 6) and, with thrusters, the forces (m, n) each;
        the arrays are kept, not copied."""
        self._app_t.add_block(np.asarray(t_ns, dtype=np.int64))
        self._app_w.add_block(applied)
        if f_alloc is not None:
            self._thr_t.add_block(np.asarray(t_ns, dtype=np.int64))
            self._thr_a.add_block(f_alloc)
            self._thr_r.add_block(f_real)

    def add(self, t_ns: int, odom, ref, tau=None, state=None, truth=None) -> None:
        i = self.n
        if i >= self.T.size:  # a run past its planned end (never in a batch run): grow
            self.grow(max(1024, self.T.size))
        self.T[i] = t_ns
        _put_row(self.V[i], odom[0], odom[1], odom[2], ref.eta_d, ref.eta_d_dot, ref.eta_d_ddot,
                 self._nan_tau if tau is None else tau,
                 self._nan_state if state is None else state)
        self.has_tau[i] = tau is not None
        self.has_state[i] = state is not None
        if truth is not None:
            if self.X is None:
                self.X = np.full((self.T.size, 13), np.nan)
            self.X[i, 0:3], self.X[i, 3:7], self.X[i, 7:13] = truth
        self.n = i + 1

    def digest(self) -> str:
        """BLAKE2b of every recorded stamp, double and flag: equal digests = the
        same run to the last bit."""
        import hashlib
        h = hashlib.blake2b(digest_size=16)
        n = self.n
        for a in (self.T[:n], self.V[:n], self.has_tau[:n], self.has_state[:n]):
            h.update(np.ascontiguousarray(a).tobytes())
        if self.X is not None:
            h.update(np.ascontiguousarray(self.X[:n]).tobytes())
        for a in (self._app_t, self._app_w, self._thr_t, self._thr_a, self._thr_r):
            if a:
                h.update(np.ascontiguousarray(a.array()).tobytes())
        return h.hexdigest()

    def to_run(self, record: dict, label: str, path: str = ""):
        """The analysis' Run of these rows (frames NED/FRD, as the batch engine
        publishes them)."""
        from rov_bringup.analysis.run_data import run_from_series

        n = self.n
        T, V = self.T[:n], self.V[:n]
        q = V[:, [6, 3, 4, 5]]       # the message's x y z w -> [w x y z], as load.py
        pos, lin, ang = V[:, 0:3], V[:, 7:10], V[:, 10:13]
        truth = self.X is not None
        if truth:   # what rov-analyze measures when the bag has /rov/ground_truth
            X = self.X[:n]
            pos, q, lin, ang = X[:, 0:3], X[:, 3:7], X[:, 7:10], X[:, 10:13]
        st, wt = self.has_state[:n], self.has_tau[:n]
        # views where every step has its state / wrench (the usual case): no copy of
        # the 44 state columns (21 MB for 60 s at 1 kHz)
        s_sel = slice(None) if st.all() else st
        w_sel = slice(None) if wt.all() else wt
        act = None
        if self.actuated:
            k = len(self.thruster_names)
            thr = ((self._thr_a.array().reshape(-1, k), self._thr_r.array().reshape(-1, k))
                   if self._thr_t else (np.zeros((0, 0)), np.zeros((0, 0))))
            act = (self._app_t.array(np.int64), self._app_w.array().reshape(-1, 6),
                   self._thr_t.array(np.int64), self.thruster_names, *thr)
        return run_from_series(
            path, label, record, T, pos, q, lin, ang,
            T, V[:, 13:19], T[s_sel], self.state_names, V[s_sel, 37:], T[w_sel],
            V[w_sel, 31:37], ref_dot=V[:, 19:25], ref_ddot=V[:, 25:31], actuation=act,
            truth=truth,
            counts={contract.ODOM: n, contract.REFERENCE: n, contract.CMD_WRENCH: int(wt.sum()),
                    contract.CONTROLLER_STATE: int(st.sum()),
                    **({contract.APPLIED_WRENCH: len(self._app_t)} if self.actuated else {}),
                    **({contract.THRUSTERS: len(self._thr_t)} if self._thr_t else {})})
