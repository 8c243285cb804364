"""Errors of the bag package."""
from __future__ import annotations


class BagError(Exception):
    """A bag cannot be written or read as asked; the message says why."""


class MessageDefinitionError(BagError):
    """A message definition (.msg) or type hash cannot be found or parsed."""


class BagDamaged(BagError):
    """Bytes of a bag being read are damaged (a chunk whose CRC, compressed frame or
    records do not check out): bad input, one line and exit 2 in the commands."""
