"""A stand-in node for tests/test_graph_forkserver.py: reports what the fork server gave it."""
import os
import sys


def main():
    with open("/proc/self/cmdline", "rb") as fh:
        cmdline = fh.read().replace(b"\0", b" ").decode().strip()
    print(f"argv={sys.argv[1:]} env={os.environ.get('ROV_TEST_VALUE')} "
          f"parent={os.environ.get('ROV_PARENT_PID')} sid={os.getsid(0) == os.getpid()} "
          f"cmdline={cmdline}")
    return int(sys.argv[-1])
