"""What the three nodes (simulator, controller, trajectory) share about ROS:
the QoS of the topic contract, and the parameters given to a node that it
never declared. Here because rov_sim and rov_control both use it and this is
the package they all depend on (as ``cdr.py``); rclpy is imported only by
``topic_qos``, which only the nodes call.

ROS ignores a parameter override whose name the node does not declare, so a
typo (``-p timout:=1.0``) or a missing prefix (``-p Tc:=5.0`` for
``ptnftsmc.Tc``) leaves the default in place without a word: every node warns
about them at start (``undeclared_overrides``).
"""
from __future__ import annotations

import difflib

from .contract import QOS, TOPIC_DEPTH  # noqa: F401


def topic_qos():
    """The QoS of every topic of the contract (``contract.QOS``) as an rclpy profile."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy[QOS["history"].upper()],
                      depth=QOS["depth"],
                      reliability=ReliabilityPolicy[QOS["reliability"].upper()],
                      durability=DurabilityPolicy[QOS["durability"].upper()])

#: set by rclpy or the middleware, not by this project's nodes
_FOREIGN = ("use_sim_time", "start_type_description_service", "qos_overrides.")


def undeclared_overrides(node) -> list[str]:
    """Warnings for parameters given to ``node`` (command line, params file) that
    it never declared, with the nearest declared names. Call after every
    declaration. Reads rclpy's ``Node._parameter_overrides``
    (rclpy 7, Jazzy: no public accessor); [] if that is not there."""
    given = getattr(node, "_parameter_overrides", None) or {}
    declared = set(node.list_parameters([], 0).names)
    out = []
    for name in sorted(given):
        if name in declared or name.startswith(_FOREIGN):
            continue
        near = difflib.get_close_matches(name, sorted(declared), n=3, cutoff=0.5)
        near += [d for d in sorted(declared) if d.endswith("." + name) and d not in near]
        out.append(f"parameter '{name}' was given but this node has no such parameter: ignored"
                   + (f" (did you mean {', '.join(near)}?)" if near else ""))
    return out
