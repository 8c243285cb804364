"""Vectorised decoding of the five fixed-layout messages a run's bag holds.

Why: ``rclpy.serialization.deserialize_message`` costs 15-40 us per message
(docs/analysis.md), so the four topics of a 60 s run at 1 kHz (240 000
messages) take ~20 s per run before any analysis; and this needs no rclpy. These types have a
layout that only varies with the lengths of their strings and sequences, and
in a recorded run those lengths are the same message after message. So:

1. walk the CDR of *one* message with a cursor (``_Cursor``), which gives the
   byte offset of every numeric field and the spans that fix the layout
   (every string and sequence length prefix, and the string bytes themselves);
2. stack all messages of the same byte length into a 2-D ``uint8`` array and
   keep the rows whose layout spans equal the first row's (vectorised compare);
   those rows share every offset, so each field is one strided numpy view;
3. rows that differ are walked one by one (same cursor, still no rclpy).

CDR rules, the type layouts and the one-message ``walk`` are in
``rov_description.cdr`` (shared with the nodes). The decoders are tested field
by field against ``deserialize_message`` (tests/test_analysis_cdr.py).
"""
from __future__ import annotations

import numpy as np

# the per-message part (types, cursor, walkers) is shared with the nodes
from rov_description.cdr import (CLOCK, JOINT_STATE, JOINT_TRAJECTORY, ODOMETRY,  # noqa: F401
                                 SUPPORTED_TYPES, WRENCH_STAMPED, CdrError, walk)

# ---- vectorised extraction --------------------------------------------------

def _rows_f64(A: np.ndarray, off: int, n: int, fmt: str) -> np.ndarray:
    if n == 0:
        return np.empty((A.shape[0], 0))
    return np.ascontiguousarray(A[:, off:off + 8 * n]).view(fmt + "f8").astype(float)


def _rows_stamp(A: np.ndarray, off: int, fmt: str) -> np.ndarray:
    raw = np.ascontiguousarray(A[:, off:off + 8])
    sec = raw[:, :4].copy().view(fmt + "i4")[:, 0].astype(np.int64)
    nsec = raw[:, 4:].copy().view(fmt + "u4")[:, 0].astype(np.int64)
    return sec * 1_000_000_000 + nsec


class Decoded:
    """Decoded columns of one topic; groups of rows share one layout.

    ``groups``: list of (row_indices, layout, info, fmt, A) where A holds the
    rows' bytes. Use the accessors below; they return arrays in message order.
    """

    def __init__(self, type_str: str, n: int):
        self.type = type_str
        self.n = n
        self.groups: list = []
        #: rows that could not be decoded: (index, reason); False in ``valid``
        self.bad: list[tuple[int, str]] = []
        self.valid = np.ones(n, dtype=bool)

    def stamp_ns(self) -> np.ndarray:
        out = np.zeros(self.n, dtype=np.int64)
        for idx, lay, info, fmt, A in self.groups:
            out[idx] = _rows_stamp(A, lay["stamp"], fmt)
        return out

    def info(self, key: str) -> np.ndarray:
        """A string field per row (e.g. frame_id), as an object array."""
        out = np.full(self.n, None, dtype=object)
        for idx, lay, info, fmt, A in self.groups:
            out[idx] = info.get(key)
        return out

    def infos(self, key: str) -> list:
        """The distinct values of a string field, in first-seen order."""
        seen = []
        for _, _, info, _, _ in self.groups:
            v = info.get(key)
            if v not in seen:
                seen.append(v)
        return seen

    def f64(self, field: str, width: int) -> np.ndarray:
        """(n, width) doubles of a field; NaN where a row's field is shorter or absent."""
        out = np.full((self.n, width), np.nan)
        for idx, lay, info, fmt, A in self.groups:
            if field not in lay:
                continue
            off, cnt = lay[field]
            k = min(cnt, width)
            if k:
                out[idx, :k] = _rows_f64(A, off, cnt, fmt)[:, :k]
        return out

    def named(self, field: str, names_key: str, names: tuple) -> np.ndarray:
        """(n, len(names)) values of a sequence field addressed by a name list
        (JointState position by name, JointTrajectory positions by joint_names);
        NaN where a row lacks that name."""
        out = np.full((self.n, len(names)), np.nan)
        for idx, lay, info, fmt, A in self.groups:
            if field not in lay:
                continue
            off, cnt = lay[field]
            row_names = info.get(names_key, ())
            vals = _rows_f64(A, off, cnt, fmt)
            for j, nm in enumerate(names):
                try:
                    k = row_names.index(nm)
                except ValueError:
                    continue
                if k < cnt:
                    out[idx, j] = vals[:, k]
        return out


def decode_many(type_str: str, datas: list) -> Decoded:
    """Decode a list of CDR messages of one type (see the module docstring)."""
    n = len(datas)
    dec = Decoded(type_str, n)
    if n == 0:
        return dec
    datas = [d if isinstance(d, bytes) else bytes(d) for d in datas]
    lengths = np.fromiter(map(len, datas), dtype=np.int64, count=n)
    uniq = np.unique(lengths)
    for L in uniq:
        if uniq.size == 1:
            idx_all = np.arange(n)
            blob = b"".join(datas)
        else:
            idx_all = np.flatnonzero(lengths == L)
            blob = b"".join([datas[i] for i in idx_all])
        A_all = np.frombuffer(blob, dtype=np.uint8).reshape(idx_all.size, int(L))
        pending = np.ones(idx_all.size, dtype=bool)
        while pending.any():
            rows = np.flatnonzero(pending)
            A = A_all if rows.size == idx_all.size else A_all[rows]
            try:
                lay, info, fmt, spans = walk(type_str, datas[idx_all[rows[0]]])
            except CdrError as exc:
                dec.bad.append((int(idx_all[rows[0]]), str(exc)))
                dec.valid[idx_all[rows[0]]] = False
                pending[rows[0]] = False
                continue
            # every byte that fixes the layout, compared in one go
            cols = np.concatenate([np.arange(a, b) for a, b in spans])
            ref = A[0, cols]
            same = (A[:, cols] == ref).all(axis=1)
            dec.groups.append((idx_all[rows[same]], lay, info, fmt,
                               A if same.all() else A[same]))
            pending[rows[same]] = False
    return dec
