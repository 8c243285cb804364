"""The receiving side of a ``udpin`` link (ROS-free): each datagram parsed on its
own, by one MAVLink parser per sender, so the bytes of two senders never
interleave into one frame (link.py's module doc says why pymavlink's own UDP
server is not used). tests/test_ardusub_hostile.py drives it through the link.
"""
from __future__ import annotations

import collections
import select

#: the senders a parser is kept for; a sprayer of new addresses drops the oldest
MAX_SENDERS = 16
#: the messages one call returns at most (the receive loop handles them, then calls again)
MAX_BATCH = 64


class Datagrams:
    """``read(port)`` -> [(message, sender address)] of the datagrams waiting on the
    socket ``port`` (up to ``wait`` s for the first); ``BAD_DATA`` counted in
    ``counts['bad_data']``, not returned. ``make_parser()`` gives a new MAVLink
    parser (the connection's dialect)."""

    def __init__(self, make_parser, counts):
        self.make_parser, self.counts = make_parser, counts
        self.parsers: collections.OrderedDict = collections.OrderedDict()

    def read(self, port, wait: float = 0.05):
        ready, _, _ = select.select([port], [], [], wait)
        out = []
        while ready:
            try:
                data, addr = port.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionRefusedError:   # an ICMP answer to a send: not a datagram
                continue
            parser = self.parsers.pop(addr, None)
            if parser is None:
                parser = self.make_parser()
                parser.robust_parsing = True
                while len(self.parsers) >= MAX_SENDERS:
                    self.parsers.popitem(last=False)
            self.parsers[addr] = parser
            for msg in parser.parse_buffer(data) or ():
                if msg.get_type() == "BAD_DATA":
                    self.counts["bad_data"] += 1
                    continue
                out.append((msg, addr))
            if len(out) >= MAX_BATCH:
                break
            ready, _, _ = select.select([port], [], [], 0.0)
        return out
