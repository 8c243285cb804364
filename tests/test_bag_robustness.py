"""A BagWriter in a process that gets SIGINT, SIGTERM or SIGKILL while it
writes: the bag is finalised by the owner's close() (or, after SIGKILL, left
truncated and still readable), and holds exactly the messages written."""
from __future__ import annotations

import signal
import struct
import subprocess
import sys
import time

import pytest

from rov_bringup.bag import BagReader, deserialize, needs_recovery, recover

WRITER = r'''
import signal, struct, sys
from rov_bringup.bag import BagError, BagWriter
mode, path = sys.argv[1], sys.argv[2]
w = BagWriter(path, chunk_size=4096)
w.add_topic("/n", "std_msgs/msg/UInt64")
if mode == "term_exit":      # the documented way: turn SIGTERM into an exception
    signal.signal(signal.SIGTERM, lambda *a: sys.exit(143))
elif mode == "term_close":   # a handler that closes the bag itself, mid-write
    signal.signal(signal.SIGTERM, lambda *a: w.close())
returned = 0
print("READY", flush=True)
try:
    i = 0
    while True:
        # std_msgs/UInt64 in CDR: little-endian header, then the uint64
        w.write("/n", b"\x00\x01\x00\x00" + struct.pack("<Q", i), 10**9 + i, 2 * 10**9 + i, i)
        i += 1
        returned = i
        if mode == "kill" and i % 500 == 0:
            w.flush()
            print("FLUSHED", i, flush=True)
except BagError:
    pass  # the handler closed the bag: write() refuses from then on
finally:
    if mode != "kill":
        w.close()
        print("RETURNED", returned, flush=True)
'''


def _start(path, mode):
    p = subprocess.Popen([sys.executable, "-c", WRITER, mode, str(path)], stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True, start_new_session=True)
    assert p.stdout.readline().strip() == "READY"
    return p


def _payloads(reader):
    out = []
    for topic, log, pub, data in reader.messages():
        (i,) = struct.unpack_from("<Q", data, 4)
        assert (log, pub) == (10**9 + i, 2 * 10**9 + i)
        out.append(i)
    return out


@pytest.mark.parametrize("mode,sig,delay", [
    ("int", signal.SIGINT, 0.12), ("int", signal.SIGINT, 0.21),
    ("term_exit", signal.SIGTERM, 0.15), ("term_close", signal.SIGTERM, 0.18)])
def test_signal_during_writes_leaves_a_finalised_complete_bag(tmp_path, mode, sig, delay):
    from rosbags.rosbag2 import Reader
    bag = tmp_path / "sig"
    p = _start(bag, mode)
    try:
        time.sleep(delay)
        p.send_signal(sig)
        out, _ = p.communicate(timeout=20)
    finally:
        if p.poll() is None:
            p.kill()
    returned = int(next(line for line in out.splitlines() if line.startswith("RETURNED")).split()[1])
    assert (bag / "metadata.yaml").is_file(), out
    r = BagReader(bag)
    assert not r.truncated and r.notes == [], r.notes
    got = _payloads(r)
    # every write() that returned is there, in order, plus possibly the one the
    # signal interrupted after it was committed
    assert got == list(range(len(got)))
    assert len(got) - returned in (0, 1), (len(got), returned)
    assert returned > 1000  # the signal really came in the middle of writing
    assert r.topics["/n"].count == len(got)
    assert deserialize("std_msgs/msg/UInt64", r.messages().__next__()[3]).data == 0
    with Reader(bag) as rb:  # the independent reader agrees
        assert rb.message_count == len(got)
        assert sum(1 for _ in rb.messages()) == len(got)


def test_sigkill_leaves_a_truncated_bag_with_every_flushed_message_and_recover_finalises_it(
        tmp_path):
    from rosbags.rosbag2 import Reader
    bag = tmp_path / "killed"
    p = _start(bag, "kill")
    flushed = 0
    try:
        while flushed < 5000:
            line = p.stdout.readline()
            assert line.startswith("FLUSHED"), line
            flushed = int(line.split()[1])
        p.send_signal(signal.SIGKILL)
        p.communicate(timeout=10)
    finally:
        if p.poll() is None:
            p.kill()
    assert not (bag / "metadata.yaml").exists()
    r = BagReader(bag)
    assert r.truncated
    got = _payloads(r)
    assert got == list(range(len(got))) and len(got) >= flushed
    assert r.topics["/n"].type == "std_msgs/msg/UInt64" and r.topics["/n"].count == len(got)
    r.close()

    # recover(): a finalised copy of exactly those messages, the cut file kept
    assert needs_recovery(bag)
    assert recover(bag) == {"/n": len(got)}
    assert not needs_recovery(bag)
    assert (bag / "killed_0.mcap.truncated").is_file() and (bag / "metadata.yaml").is_file()
    with BagReader(bag) as r2:
        assert not r2.truncated and r2.notes == []
        assert _payloads(r2) == got
        assert [seq for _, _, _, seq, _ in r2.records()] == got  # sequence numbers kept
        assert r2.schemas == r.schemas and r2.topics == r.topics
    with Reader(bag) as rb:
        assert rb.message_count == len(got)
    assert recover(bag) == {"/n": len(got)}  # a complete bag is left alone
