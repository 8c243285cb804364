"""The argument types more than one sub-command takes (argparse ``type=``
functions): a bad value is one line naming the option and the allowed range,
and argparse exits 2 (tests/test_commands.py gives each sub-command a bad
``--domain``)."""
from __future__ import annotations

import argparse


def domain_arg(text: str) -> int:
    """``--domain N``: a ROS_DOMAIN_ID a user may name (0..101,
    ``graph.domains.check_user_domain``)."""
    from rov_bringup.graph.domains import check_user_domain
    try:
        return check_user_domain(text, "")
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
