"""A run's recorded numbers, step by step, in the one row layout: ``Trace``
(lists, for tests) and ``_put_row``, the doubles of one control step
(odometry, reference, wrench, controller state) as a bag's row holds them.
The bag's blocks (step/blocks.py), the rows in memory (step/memory.py) and the
compiled loop (step/compiled.py) all write rows through ``_put_row``, so their
numbers cannot differ (tests/test_batch.py, tests/test_compiled_loop.py)."""
from __future__ import annotations

from dataclasses import dataclass, field

from rov_description import contract
from rov_description.kernels import njit


@dataclass
class Trace:
    """What one run produced, step by step (for tests and in-memory use)."""
    t_ns: list = field(default_factory=list)
    x: list = field(default_factory=list)
    tau: list = field(default_factory=list)
    eta_d: list = field(default_factory=list)


#: doubles per step in StepBlocks.FIELDS order (step/blocks.py) before the controller state: odometry 13,
#: reference 18, wrench 6; then the state row (contract.STATE_NAMES, 44, and a plugin's
#: STATE_EXTRA: ControllerCore.state_names)
_ROW_HEAD = 13 + 18 + 6
_ROW_WIDTH = _ROW_HEAD + len(contract.STATE_NAMES)


@njit(refcounts=False)
def _put_row(row, pos, quat, twist, eta_d, eta_d_dot, eta_d_ddot, tau, state):
    """A step's doubles into ``row`` in StepBlocks.FIELDS order: position, the
    quaternion as the message has it (x y z w), linear, angular; the reference's
    positions, velocities, accelerations; force, torque; the controller-state row."""
    for j in range(3):
        row[j] = pos[j]
    row[3], row[4], row[5], row[6] = quat[1], quat[2], quat[3], quat[0]
    for j in range(6):
        row[7 + j] = twist[j]
        row[13 + j] = eta_d[j]
        row[19 + j] = eta_d_dot[j]
        row[25 + j] = eta_d_ddot[j]
        row[31 + j] = tau[j]
    for j in range(state.size):
        row[37 + j] = state[j]
