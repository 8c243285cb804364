#!/usr/bin/env python3
"""Bag write/read/decode speed for Odometry-size messages.

Prints messages/s for
  * writing with BagWriter (zstd, lz4, none), against the mcap package's own
    Writer with the same compression (baseline, same process);
  * reading raw messages with BagReader, against mcap's reader and rosbags;
  * reading + deserialising (rclpy) with read_topic.

    scripts/test.sh is not needed: source scripts/env.sh && rov_setup && \
        python benchmarks/bench_bag.py [--n 100000]
"""
from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path


def odometry_payloads(n_distinct=64):
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    out = []
    for i in range(n_distinct):
        m = Odometry()
        m.header.frame_id, m.child_frame_id = "odom_ned", "base_link_frd"
        m.header.stamp.sec, m.header.stamp.nanosec = i, i * 1000
        m.pose.pose.position.x, m.pose.pose.position.y = 20.0 + 1e-3 * i, 10.0 - 1e-3 * i
        m.pose.pose.orientation.w = 1.0
        m.pose.covariance = [1e-4 * (k + i) for k in range(36)]
        m.twist.twist.linear.x = 0.01 * i
        m.twist.covariance = [1e-5 * (k - i) for k in range(36)]
        out.append(serialize_message(m))
    return out


def timed(fn):
    t = time.perf_counter()
    r = fn()
    return time.perf_counter() - t, r


def bench_write_ours(path, payloads, n, compression):
    from rov_bringup.bag import BagWriter
    k = len(payloads)

    def run():
        with BagWriter(path, compression=compression) as w:
            w.add_topic("/rov/odom", "nav_msgs/msg/Odometry")
            write = w.write
            for i in range(n):
                write("/rov/odom", payloads[i % k], 10**9 + i * 10**6, 10**9 + i * 10**6)
    dt, _ = timed(run)
    return dt


def bench_write_mcap(path, payloads, n, compression):
    from mcap.writer import CompressionType, Writer
    from rov_bringup.bag import ros2msg_schema
    ct = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
    k = len(payloads)

    def run():
        os.makedirs(path)
        with open(path / "x.mcap", "wb") as f:
            w = Writer(f, compression=ct[compression])
            w.start(profile="ros2")
            sid = w.register_schema("nav_msgs/msg/Odometry", "ros2msg",
                                    ros2msg_schema("nav_msgs/msg/Odometry").encode())
            cid = w.register_channel("/rov/odom", "cdr", sid, {})
            add = w.add_message
            for i in range(n):
                add(cid, 10**9 + i * 10**6, payloads[i % k], 10**9 + i * 10**6)
            w.finish()
    dt, _ = timed(run)
    return dt


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=100_000, help="messages per run")
    args = ap.parse_args()
    n = args.n
    payloads = odometry_payloads()
    size = len(payloads[0])
    tmp = Path(tempfile.mkdtemp(prefix="bench_bag_"))
    print(f"{n} nav_msgs/Odometry messages of {size} bytes (CDR) per run\n")
    try:
        print("write                  ours msg/s   mcap.Writer msg/s   ours/mcap   file MB")
        for comp in ("zstd", "lz4", "none"):
            d1 = bench_write_ours(tmp / f"ours_{comp}", payloads, n, comp)
            d2 = bench_write_mcap(tmp / f"mcap_{comp}", payloads, n, comp)
            mb = (tmp / f"ours_{comp}" / f"ours_{comp}_0.mcap").stat().st_size / 1e6
            print(f"  {comp:5s}            {n / d1:12,.0f}   {n / d2:17,.0f}   {d2 / d1:9.2f}"
                  f"   {mb:7.2f}")

        from mcap.reader import make_reader
        from rosbags.rosbag2 import Reader

        from rov_bringup.bag import BagReader, read_topic
        print("\nread (raw bytes)       ours msg/s   mcap reader msg/s   rosbags msg/s   ours/mcap"
              "   ours/rosbags")
        for comp in ("zstd", "lz4", "none"):
            bag = tmp / f"ours_{comp}"

            def ours():
                with BagReader(bag) as r:
                    return sum(1 for _ in r.messages())

            def mc():
                with open(bag / f"ours_{comp}_0.mcap", "rb") as f:
                    return sum(1 for _ in make_reader(f).iter_messages(log_time_order=False))

            def rb():
                with Reader(bag) as r:
                    return sum(1 for _ in r.messages())
            d1, c1 = timed(ours)
            d2, c2 = timed(mc)
            d3, c3 = timed(rb)
            assert c1 == c2 == c3 == n, (c1, c2, c3)
            print(f"  {comp:5s}            {n / d1:12,.0f}   {n / d2:17,.0f}   {n / d3:13,.0f}"
                  f"   {d2 / d1:9.2f}   {d3 / d1:12.2f}")

        print("\nread + deserialise (rclpy), zstd bag")
        d, (t, msgs) = timed(lambda: read_topic(tmp / "ours_zstd", "/rov/odom"))
        assert len(msgs) == n
        from nav_msgs.msg import Odometry
        from rclpy.serialization import deserialize_message
        k = len(payloads)
        d0, _ = timed(lambda: [deserialize_message(payloads[i % k], Odometry) for i in range(n)])
        print(f"  read_topic                   {n / d:12,.0f} msg/s")
        print(f"  deserialize_message alone    {n / d0:12,.0f} msg/s  (speed ratio "
              f"read_topic/this: {d0 / d:.2f}; deserialisation dominates)")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
