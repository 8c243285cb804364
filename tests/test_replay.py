"""rov-bringup replay (issue 18): a bag's recorded odometry and reference fed
through the controller core the node runs; with the recorded controller and
gains it gives the recorded commands and controller state bit for bit."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from rov_bringup import launcher
from rov_bringup.bag import BagReader, BagWriter
from rov_bringup.replay import REPLAY_CMD, REPLAY_STATE, replay
from rov_control.messages import (odometry_from_cdr, run_encoder, wrench_from_cdr)
from rov_description import contract, frames

CMD, STATE = contract.CMD_WRENCH, contract.CONTROLLER_STATE


def _run(tmp, engine):
    out = tmp / "run"
    args = [sys.executable, "-m", "rov_bringup.launcher", "run", "smoke", "--duration", "0.3",
            "--out", str(out)] + (["--engine", "batch"] if engine == "batch" else [])
    r = subprocess.run(args, capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stdout + r.stderr
    return out / "bag"


@pytest.fixture(scope="module")
def batch_bag(tmp_path_factory):
    """0.3 s of smoke through the batch engine (301 steps)."""
    return _run(tmp_path_factory.mktemp("replay_batch"), "batch")


@pytest.fixture(scope="module")
def graph_bag(tmp_path_factory):
    """0.3 s of smoke through the ROS graph in lockstep."""
    return _run(tmp_path_factory.mktemp("replay_graph"), "graph")


def _by_stamp(bag, topic):
    """stamp -> payload bytes, first per stamp (the node answers a stamp once)."""
    out = {}
    with BagReader(bag) as b:
        for _t, _log, _pub, data in b.messages([topic]):
            st = int.from_bytes(bytes(data[4:8]), "little", signed=True) * 10**9 + \
                int.from_bytes(bytes(data[8:12]), "little")
            out.setdefault(st, bytes(data))
    return out


@pytest.mark.parametrize("which", ["batch", "graph"])
def test_recorded_controller_reproduces_the_recorded_commands_bit_for_bit(
        tmp_path, request, which):
    src = request.getfixturevalue(f"{which}_bag")
    s = replay(src, tmp_path / "r", stream=None)
    out = tmp_path / "r" / "bag"
    rec_cmd, rep_cmd = _by_stamp(src, CMD), _by_stamp(out, REPLAY_CMD)
    rec_st, rep_st = _by_stamp(src, STATE), _by_stamp(out, REPLAY_STATE)
    assert len(rec_cmd) >= 300 and set(rep_cmd) == set(rec_cmd)
    assert all(rep_cmd[k] == rec_cmd[k] for k in rec_cmd)   # bytes: stamp, frame, six doubles
    assert set(rep_st) == set(rec_st) and all(rep_st[k] == rec_st[k] for k in rec_st)
    c = s["comparison"]
    assert c["matched_steps"] == len(rec_cmd) and c["identical_commands"] == len(rec_cmd)
    assert c["identical_fraction"] == 1.0 and set(c["max_abs"].values()) == {0.0}
    assert c["identical_states"] == c["state_compared"] == len(rec_st)
    assert s["pairing"] == "stamp" and s["held"] == {} and s["rejected"] == {}
    # every recorded topic copied as recorded: bytes, log and publish times, in log order
    with BagReader(src) as a, BagReader(out) as b:
        assert set(b.topics) == set(a.topics) | {REPLAY_CMD, REPLAY_STATE}
        for t, info in a.topics.items():
            assert b.topics[t].type == info.type and b.topics[t].qos == info.qos
            got = sorted((lg, pb, bytes(d)) for _t, lg, pb, d in b.messages([t]))
            assert got == sorted((lg, pb, bytes(d)) for _t, lg, pb, d in a.messages([t])), t
        assert b.metadata["rov_run"] == a.metadata["rov_run"]
        meta = b.metadata["rov_replay"]
        assert meta["controller"] == "ptnftsmc" and meta["source_bag"] == str(src)
        assert json.loads(meta["gains_json"]) == json.loads(a.metadata["rov_run"]["gains_json"])
        logs = [lg for _t, lg, _p, _d in b.messages()]
        assert all(x <= y + 2_000_000_000 for x, y in zip(logs, logs[1:]))
    report = (tmp_path / "r" / "report.md").read_text()
    assert f"Identical commands (all six doubles bit for bit): {len(rec_cmd)} of {len(rec_cmd)}" \
        in report and "the recorded controller and gains" in report


def test_other_gains_give_other_commands_and_the_report_says_so(tmp_path, batch_bag):
    s = replay(batch_bag, tmp_path / "r", params={"k1": 0.8, "alpha": 40.0}, stream=None)
    c = s["comparison"]
    assert c["matched_steps"] == 301 and c["identical_commands"] < 301
    assert max(c["rms"].values()) > 1e-6 and max(c["max_abs"].values()) > 1e-6
    assert s["gains"]["k1"] == 0.8 and s["recorded_gains"]["k1"] != 0.8
    rec, rep = _by_stamp(batch_bag, CMD), _by_stamp(tmp_path / "r" / "bag", REPLAY_CMD)
    diff = [np.max(np.abs(np.subtract(wrench_from_cdr(rep[k])[2], wrench_from_cdr(rec[k])[2])))
            for k in rec]
    assert max(diff) == pytest.approx(max(c["max_abs"].values()), rel=1e-12)
    report = (tmp_path / "r" / "report.md").read_text()
    assert "gains changed: alpha 76.0 -> 40.0, k1 0.4 -> 0.8" in report
    assert f"Identical commands (all six doubles bit for bit): {c['identical_commands']} of 301" \
        in report
    with BagReader(tmp_path / "r" / "bag") as b:
        assert json.loads(b.metadata["rov_replay"]["gains_json"])["alpha"] == 40.0
    # another controller: its shipped defaults with the experiment's tc
    s2 = replay(batch_bag, tmp_path / "r2", controller="ftsmc", stream=None)
    assert s2["controller"] == "ftsmc" and s2["comparison"]["identical_commands"] == 0
    assert "controller ftsmc (recorded: ptnftsmc)" in (tmp_path / "r2" / "report.md").read_text()


def _bag_with(tmp, src, topics, name="b"):
    """A copy of ``topics`` of ``src`` (and its rov_run record) in a new bag."""
    with BagReader(src) as a:
        w = BagWriter(tmp / name)
        for t in topics:
            w.add_topic(t, a.topics[t].type)
        for t, lg, pb, d in a.messages(topics):
            w.write(t, d, lg, pb)
        w.add_metadata("rov_run", a.metadata["rov_run"])
        w.close()
    return tmp / name


def _cli(capsys, *args):
    try:
        rc = launcher.main(["replay", *map(str, args)])
    except SystemExit as exc:   # argparse's own refusals
        rc = exc.code
    err = capsys.readouterr().err
    return rc, err


def test_bad_input_one_line_exit_2(tmp_path, batch_bag, capsys):
    out = tmp_path / "out"
    no_odom = _bag_with(tmp_path, batch_bag, [contract.REFERENCE], "no_odom")
    no_ref = _bag_with(tmp_path, batch_bag, [contract.ODOM], "no_ref")
    cases = [
        ((tmp_path / "missing", "--out", out), "does not exist"),
        ((no_odom, "--out", out), "no odometry topic /rov/odom"),
        ((no_ref, "--out", out), "no reference topic /rov/reference"),
        ((batch_bag, "--controller", "nosuch", "--out", out), "--controller: "),
        ((batch_bag, "--param", "nosuch=1", "--out", out), "--param: controller 'ptnftsmc' has no gain 'nosuch'"),
        ((batch_bag, "--param", "k1=-1", "--out", out), "--param: "),
        ((batch_bag, "--param", "k1", "--out", out), "must be NAME=VALUE"),
        ((batch_bag, "--timeout", "0", "--out", out), "--timeout"),
    ]
    for args, words in cases:
        rc, err = _cli(capsys, *args)
        assert rc == 2 and err.startswith("rov-bringup: error: ") and err.count("\n") == 1, (args, err)
        assert words in err, (args, err)
        assert not out.exists(), args
    out.mkdir()
    rc, err = _cli(capsys, batch_bag, "--out", out)
    assert rc == 2 and "already exists" in err and err.count("\n") == 1
    assert list(out.iterdir()) == []
    # a replay's own output is not replayed again
    rc, _ = _cli(capsys, batch_bag, "--out", tmp_path / "once")
    assert rc == 0
    rc, err = _cli(capsys, tmp_path / "once" / "bag", "--out", tmp_path / "twice")
    assert rc == 2 and "already holds /rov/replay/cmd_wrench" in err


def test_enu_flu_odometry_is_answered_in_flu(tmp_path, batch_bag):
    """The recorded NED/FRD odometry rewritten as ENU/FLU (odom, base_link): the
    replayed commands are in base_link, and in FRD they are the recorded ones."""
    enc = run_encoder(world_frame="odom", body_frame="base_link")
    with BagReader(batch_bag) as a:
        w = BagWriter(tmp_path / "flu")
        for t in (contract.ODOM, contract.REFERENCE):
            w.add_topic(t, a.topics[t].type)
        for t, lg, pb, d in a.messages([contract.ODOM, contract.REFERENCE]):
            if t == contract.ODOM:
                st, p, q, nu, *_ = odometry_from_cdr(d)
                p2, q2 = frames.pose_from_ned_frd(p, q, "enu", "flu")
                d = enc.odometry(st, p2, q2, frames.twist_from_frd(nu, "flu"))
            w.write(t, d, lg, pb)
        w.add_metadata("rov_run", a.metadata["rov_run"])
        w.close()
    s = replay(tmp_path / "flu", tmp_path / "r", stream=None)
    assert s["counts"]["commands"] == 301 and s["rejected"] == {}
    rec = {k: wrench_from_cdr(v) for k, v in _by_stamp(batch_bag, CMD).items()}
    rep = {k: wrench_from_cdr(v) for k, v in _by_stamp(tmp_path / "r" / "bag", REPLAY_CMD).items()}
    assert set(rep) == set(rec)
    assert {f for _s, f, _t in rep.values()} == {"base_link"}
    worst = max(np.max(np.abs(frames.wrench_to_frd(rep[k][2], "flu") - np.array(rec[k][2])))
                for k in rec)
    assert worst < 1e-9
    # not trivially: the FLU numbers differ from the FRD ones (y, z, K? no: Y, Z, M, N flip)
    assert max(np.max(np.abs(np.subtract(rep[k][2], rec[k][2]))) for k in rec) > 1.0
