"""A bag's rows written block by block (``StepBlocks``): the batch engine's
Python loop records its five topics many steps at a time, in ``_put_row``'s
layout (step/rows.py), byte for byte what the nodes' messages are
(tests/test_batch.py compares the two bags)."""
from __future__ import annotations

import numpy as np
from rov_description import contract

from rov_bringup.step.rows import _ROW_HEAD, _put_row


class StepBlocks:
    """The MCAP records of the run's five topics, built for many steps at once.

    Every control step records the same five messages (``/clock``,
    odometry, reference, wrench, controller state), each of a fixed CDR
    layout once the frame ids are fixed. So one step is one fixed-size row of
    bytes: the records with their headers, taken from a template made by the
    ``Encoder`` (the nodes' encoder), where only the stamps, times and
    doubles change. ``add`` keeps a step's numbers; every ``steps`` steps
    they are written into a (steps x row) uint8 array through strided numpy
    views and handed to ``BagWriter.write_block`` as one chunk. The bytes are
    those of ``writer.write(topic, encoder.<type>(...), t, t)`` message by
    message (tests/test_batch.py compares the two bags), at ~1/4 of the cost,
    in this thread (docs/bags.md gives both measurements).
    """

    #: per topic, in row order: the walker's fields filled from a step's numbers
    FIELDS = {
        contract.CLOCK: (),
        contract.ODOM: (("position", 3), ("orientation", 4), ("linear", 3), ("angular", 3)),
        contract.REFERENCE: (("positions", 6), ("velocities", 6), ("accelerations", 6)),
        contract.CMD_WRENCH: (("force", 3), ("torque", 3)),
        contract.CONTROLLER_STATE: (("position", None),),
    }

    def __init__(self, writer, encoder, n_state: int, steps: int = 512):
        from rov_control.controllers.base import Reference
        from rov_description import cdr

        from rov_bringup.bag.records import (MESSAGE_DATA_AT, MESSAGE_LOG_TIME_AT,
                                             MESSAGE_PUBLISH_TIME_AT, message_record)

        self.writer, self.steps = writer, int(steps)
        z6 = [0.0] * 6
        payloads = {
            contract.CLOCK: encoder.clock(0),
            contract.ODOM: encoder.odometry(0, z6[:3], [1.0, 0.0, 0.0, 0.0], z6),
            contract.REFERENCE: encoder.reference(0, Reference(z6, z6, z6)),
            contract.CMD_WRENCH: encoder.wrench(0, z6),
            contract.CONTROLLER_STATE: encoder.state(0, [0.0] * n_state),
        }
        row = b""
        self._stamps, self._times, self._doubles, self._index = [], [], [], []
        col = 0
        for topic in self.FIELDS:
            data = payloads[topic]
            lay, _, fmt, _ = cdr.walk(writer.topics[topic].type, data)
            assert fmt == "<"
            ch = writer.topics[topic].channel_id
            o = len(row)
            self._index.append((ch, o))
            self._times.append((o + MESSAGE_LOG_TIME_AT, o + MESSAGE_PUBLISH_TIME_AT))
            self._stamps.append(o + MESSAGE_DATA_AT + lay["stamp"])
            for name, n in self.FIELDS[topic]:
                off, cnt = lay[name]
                n = cnt if n is None else n
                self._doubles.append((o + MESSAGE_DATA_AT + off, n, col))
                col += n
            row += message_record(ch, data, 0, 0)
        self.row = np.frombuffer(row, dtype=np.uint8)
        self.width = col
        if col != _ROW_HEAD + n_state:  # the layout _put_row writes (a plugin's STATE_EXTRA too)
            raise ValueError(f"StepBlocks: {col} doubles per step, _put_row writes "
                             f"{_ROW_HEAD + n_state}")
        self._T = np.empty(self.steps, dtype=np.uint64)
        self._V = np.empty((self.steps, col))
        self._n = 0

    def grow(self, extra: int) -> None:
        """Room for ``extra`` more rows."""
        self.T = np.concatenate([self.T, np.empty(extra, np.int64)])
        self.V = np.concatenate([self.V, np.empty((extra, self.V.shape[1]))])
        self.has_tau = np.concatenate([self.has_tau, np.zeros(extra, bool)])
        self.has_state = np.concatenate([self.has_state, np.zeros(extra, bool)])
        if self.X is not None:
            self.X = np.concatenate([self.X, np.empty((extra, 13))])

    def add(self, t_ns: int, odom, ref, tau, state) -> None:
        """One step: its stamp, the odometry (position, quaternion [w x y z], twist)
        as published, the Reference, the wrench sent and the controller-state row."""
        i = self._n
        self._T[i] = t_ns
        _put_row(self._V[i], odom[0], odom[1], odom[2], ref.eta_d, ref.eta_d_dot,
                 ref.eta_d_ddot, tau, state)
        self._n = i + 1
        if self._n >= self.steps:
            self.flush()

    def flush(self) -> None:
        """Write the steps kept so far as one chunk."""
        if not self._n:
            return
        T, V = self._T[:self._n], self._V[:self._n]
        data, indexes, start, end = self._build(T, V)
        self._n = 0
        self.writer.write_block(data, indexes, start, end)

    def _build(self, T, V):
        """The block's bytes, message indexes and time range."""
        B, S = T.size, self.row.size
        buf = np.empty((B, S), dtype=np.uint8)
        buf[:] = self.row
        sec = (T // 1_000_000_000).astype("<i4")
        nsec = (T % 1_000_000_000).astype("<u4")
        for o_log, o_pub in self._times:
            buf[:, o_log:o_log + 8].view("<u8")[:, 0] = T
            buf[:, o_pub:o_pub + 8].view("<u8")[:, 0] = T
        for o in self._stamps:
            buf[:, o:o + 4].view("<i4")[:, 0] = sec
            buf[:, o + 4:o + 8].view("<u4")[:, 0] = nsec
        for o, n, c in self._doubles:
            buf[:, o:o + 8 * n].view("<f8")[:] = V[:, c:c + n]
        base = np.arange(B, dtype=np.uint64) * np.uint64(S)
        indexes = {ch: np.stack([T, base + np.uint64(o)], axis=1) for ch, o in self._index}
        return buf.tobytes(), indexes, int(T[0]), int(T[-1])
