"""``/diagnostics`` of ``ardusub_driver`` and ``mavros_bridge``: one
diagnostic_msgs/DiagnosticArray with one status, ``<node>: vehicle``, at 1 Hz and
at every change of the rules' state (rov_ardusub.rules), recorded by
``rov-bringup vehicle``.

Level: ERROR when the link is down or the rules failed safe, WARN without a
position source, else OK; message: the state and its reason. The values are the
node's status (each a key; floats to 6 digits, lists and mappings as JSON).
tests/test_ardusub_driver.py and tests/test_mavros_bridge.py read them.
"""
from __future__ import annotations

import json

DIAGNOSTICS = "/diagnostics"


def fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (list, dict)):
        return json.dumps(v)
    return str(v)


def diagnostic_array(node, name: str, hardware_id: str, st: dict, no_position: str):
    """The array for status ``st`` (keys ``link``, ``state``, ``reason``,
    ``position`` and any others), stamped on ``node``'s clock; ``no_position``:
    what the message adds when there is no position source."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    arr = DiagnosticArray()
    arr.header.stamp = node.get_clock().now().to_msg()
    d = DiagnosticStatus()
    d.name, d.hardware_id = name, hardware_id
    ok = st["link"] == "up" and st["state"] != "failsafe"
    if not ok:
        d.level = DiagnosticStatus.ERROR
    elif not st["position"]:
        d.level = DiagnosticStatus.WARN
    else:
        d.level = DiagnosticStatus.OK
    d.message = f"{st['state']}: {st['reason']}" if st["reason"] else st["state"]
    if ok and not st["position"]:
        d.message += "; " + no_position
    d.values = [KeyValue(key=k, value=fmt(v)) for k, v in st.items()]
    arr.status = [d]
    return arr
