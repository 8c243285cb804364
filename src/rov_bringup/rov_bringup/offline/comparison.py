"""A replay's commands against the recorded ones: per axis the RMS and max of
|tau_replay - tau_recorded| over the stamps both hold, the identical fraction,
held and rejected counts (``Comparison``)."""
from __future__ import annotations

import math

import numpy as np
from rov_description import frames

from rov_bringup.analysis.series import AXES


class Comparison:
    """Replayed vs recorded commands (and states), matched by stamp, streaming;
    an unmatched command is given up ``window_ns`` of log time after it (the
    reading's re-ordering window, ``play.REORDER_NS``)."""

    def __init__(self, window_ns: int):
        self.window_ns = window_ns
        self.rec_cmd: dict = {}     # stamp -> (tau, frame, log)
        self.rep_cmd: dict = {}
        self.rec_state: dict = {}   # stamp -> (bytes, log)
        self.rep_state: dict = {}
        self.sq = np.zeros(6)
        self.max = np.zeros(6)
        self.n = 0
        self.identical = 0
        self.state_n = 0
        self.state_identical = 0
        self.recorded_only = 0
        self.replayed_only = 0
        self.recorded_duplicates = 0
        self.frame_mismatch = 0

    def _match_cmd(self, rep, rec):
        tau_rep, frame_rep, _ = rep
        tau_rec, frame_rec, _ = rec
        tau_rep = np.asarray(tau_rep, dtype=float)
        tau_rec = np.asarray(tau_rec, dtype=float)
        if frame_rep != frame_rec:  # compare in the recorded message's convention
            self.frame_mismatch += 1
            try:
                tau_rep = frames.wrench_from_frd(frames.wrench_to_frd(
                    tau_rep, frames.body_convention(frame_rep)), frames.body_convention(frame_rec))
            except ValueError:
                pass
        d = np.abs(tau_rep - tau_rec)
        self.sq += d * d
        np.maximum(self.max, d, out=self.max)
        self.n += 1
        self.identical += tau_rep.tobytes() == tau_rec.tobytes()

    def recorded_cmd(self, stamp, tau, frame, log):
        if stamp in self.rec_cmd:
            self.recorded_duplicates += 1
            return
        rep = self.rep_cmd.pop(stamp, None)
        if rep is None:
            self.rec_cmd[stamp] = (tau, frame, log)
            self._prune(log)
        else:
            self._match_cmd(rep, (tau, frame, log))

    def replayed_cmd(self, stamp, tau, frame, log):
        rec = self.rec_cmd.pop(stamp, None)
        if rec is None:
            self.rep_cmd[stamp] = (tau, frame, log)
            self._prune(log)
        else:
            self._match_cmd((tau, frame, log), rec)

    def recorded_state(self, stamp, data, log):
        rep = self.rep_state.pop(stamp, None)
        if rep is None:
            self.rec_state.setdefault(stamp, (bytes(data), log))
        else:
            self.state_n += 1
            self.state_identical += rep[0] == bytes(data)

    def replayed_state(self, stamp, data, log):
        rec = self.rec_state.pop(stamp, None)
        if rec is None:
            self.rep_state[stamp] = (bytes(data), log)
        else:
            self.state_n += 1
            self.state_identical += rec[0] == bytes(data)

    def _prune(self, log, final=False):
        old = log - self.window_ns
        for d, attr in ((self.rec_cmd, "recorded_only"), (self.rep_cmd, "replayed_only")):
            if final or len(d) > 256:
                gone = [k for k, v in d.items() if final or v[2] < old]
                for k in gone:
                    del d[k]
                setattr(self, attr, getattr(self, attr) + len(gone))
        for d in (self.rec_state, self.rep_state):
            if final:
                d.clear()
            elif len(d) > 256:
                for k in [k for k, v in d.items() if v[1] < old]:
                    del d[k]

    def finish(self):
        self._prune(0, final=True)

    def summary(self) -> dict:
        n = self.n
        rms = np.sqrt(self.sq / n) if n else np.full(6, math.nan)
        return {
            "matched_steps": n,
            "rms": dict(zip(AXES, map(float, rms))),
            "max_abs": dict(zip(AXES, map(float, self.max if n else np.full(6, math.nan)))),
            "identical_commands": self.identical,
            "identical_fraction": self.identical / n if n else math.nan,
            "state_compared": self.state_n,
            "identical_states": self.state_identical,
            "recorded_only": self.recorded_only,
            "replayed_only": self.replayed_only,
            "recorded_duplicate_stamps": self.recorded_duplicates,
            "frame_mismatch": self.frame_mismatch,
        }
