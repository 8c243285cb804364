"""rov-bringup replay: a bag's recorded odometry and reference fed
through the controller core the node runs; with the recorded controller and
gains it gives the recorded commands and controller state bit for bit."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from rov_bringup.commands import main as launcher
from rov_bringup.bag import BagReader, BagWriter, deserialize
from rov_bringup.offline.replay import REPLAY_CMD, REPLAY_STATE, replay
from rov_control.messages import (odometry_from_cdr, run_encoder, wrench_from_cdr)
from rov_description import contract, frames

CMD, STATE = contract.CMD_WRENCH, contract.CONTROLLER_STATE


def _run(tmp, engine, experiment="smoke", duration="0.3"):
    out = tmp / "run"
    args = [sys.executable, "-m", "rov_bringup.commands.main", "run", experiment, "--duration",
            duration, "--out", str(out)] + (["--engine", "batch"] if engine == "batch" else [])
    r = subprocess.run(args, capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stdout + r.stderr
    return out / "bag"


@pytest.fixture(scope="module")
def batch_bag(tmp_path_factory):
    """0.3 s of smoke through the batch engine (301 steps)."""
    return _run(tmp_path_factory.mktemp("replay_batch"), "batch")


@pytest.fixture(scope="module")
def realistic_bag(tmp_path_factory):
    """1 s of realistic through the batch engine: robust_ptnftsmc (a law with
    memory) at 50 Hz, noisy delayed odometry, thrusters (51 steps, eight topics)."""
    return _run(tmp_path_factory.mktemp("replay_realistic"), "batch", "realistic", "1.0")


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


@pytest.mark.parametrize("which", ["batch", "graph", "realistic"])
def test_recorded_controller_reproduces_the_recorded_commands_bit_for_bit(
        tmp_path, request, which):
    src = request.getfixturevalue(f"{which}_bag")
    s = replay(src, tmp_path / "r", stream=None)
    out = tmp_path / "r" / "bag"
    rec_cmd, rep_cmd = _by_stamp(src, CMD), _by_stamp(out, REPLAY_CMD)
    rec_st, rep_st = _by_stamp(src, STATE), _by_stamp(out, REPLAY_STATE)
    assert len(rec_cmd) >= (51 if which == "realistic" else 300)
    assert set(rep_cmd) == set(rec_cmd)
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
        assert meta["controller"] == a.metadata["rov_run"]["controller"]
        assert meta["source_bag"] == str(src)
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


def _bag_with(tmp, src, topics, name="b", record=True):
    """A copy of ``topics`` of ``src`` (and its rov_run record) in a new bag."""
    with BagReader(src) as a:
        w = BagWriter(tmp / name)
        for t in topics:
            w.add_topic(t, a.topics[t].type)
        for t, lg, pb, d in a.messages(topics):
            w.write(t, d, lg, pb)
        if record:
            w.add_metadata("rov_run", a.metadata["rov_run"])
        w.close()
    return tmp / name


def _cli(capsys, *args):
    try:
        rc = launcher.main(["replay", *map(str, args)])
    except SystemExit as exc:   # argparse's own refusals
        rc = exc.code
    cap = capsys.readouterr()
    _cli.out = cap.out
    return rc, cap.err


def test_bad_input_one_line_exit_2(tmp_path, batch_bag, capsys):
    out = tmp_path / "out"
    no_odom = _bag_with(tmp_path, batch_bag, [contract.REFERENCE], "no_odom")
    no_ref = _bag_with(tmp_path, batch_bag, [contract.ODOM], "no_ref")
    no_record = _bag_with(tmp_path, batch_bag, [contract.ODOM, contract.REFERENCE], "no_record",
                          record=False)
    cases = [
        ((tmp_path / "missing", "--out", out), "does not exist"),
        ((no_odom, "--out", out), "no odometry topic /rov/odom"),
        ((no_ref, "--out", out), "no reference topic /rov/reference"),
        ((batch_bag, "--controller", "nosuch", "--out", out), "--controller: "),
        ((no_record, "--out", out), "--controller: the bag has no rov_run record"),
        ((no_record, "--controller", "ptnftsmc", "--vehicle", "nosuch", "--out", out),
         "--vehicle: "),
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
    assert rc == 0 and "identical commands 301/301 (100 %)" in _cli.out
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
    # not trivially: the FLU numbers differ from the FRD ones (Y, Z, M, N change sign)
    assert max(np.max(np.abs(np.subtract(rep[k][2], rec[k][2]))) for k in rec) > 1.0
    # what controller_node does with these bytes (decode -> core -> encode in the
    # odometry's child frame), bit for bit
    from rov_bringup.offline.replay import make_core, resolve_setup
    from rov_control.controllers.base import Reference
    from rov_control.messages import reference_from_cdr
    with BagReader(tmp_path / "flu") as b:
        core = make_core(resolve_setup(b, None, {}, None))
        msgs = list(b.messages([contract.ODOM, contract.REFERENCE]))
    odom = [d for t, *_x, d in msgs if t == contract.ODOM]
    refs = [d for t, *_x, d in msgs if t == contract.REFERENCE]
    raw = _by_stamp(tmp_path / "r" / "bag", REPLAY_CMD)
    for o, r in zip(odom, refs):
        st, p, q, nu, world, body, _fid, child = odometry_from_cdr(o)
        _s, e, ed, edd = reference_from_cdr(r)
        step = core.step(st, p, q, nu, world, body, Reference(e, ed, edd))
        assert raw[st] == run_encoder(body_frame=child).wrench(st, step.tau_out)


def test_latest_pairing_is_the_nodes_real_time_path(tmp_path, batch_bag):
    """--pairing latest: each odometry with the latest reference logged before it
    (here the previous tick's: the batch bag logs odometry first), zero before the
    first reference and once the reference is older than --timeout."""
    from rov_bringup.offline.replay import Setup, make_core, resolve_setup
    from rov_control.controllers.base import Reference
    from rov_control.messages import reference_from_cdr

    t_end = None
    with BagReader(batch_bag) as a:
        t_end = a.start_ns + 150_000_000   # references only for the first 0.15 s
        w = BagWriter(tmp_path / "cut")
        for t in (contract.ODOM, contract.REFERENCE):
            w.add_topic(t, a.topics[t].type)
        odom, refs = [], []
        for t, lg, pb, d in a.messages([contract.ODOM, contract.REFERENCE]):
            if t == contract.REFERENCE and lg > t_end:
                continue
            w.write(t, d, lg, pb)
            (odom if t == contract.ODOM else refs).append(bytes(d))
        w.add_metadata("rov_run", a.metadata["rov_run"])
        w.close()
        setup = resolve_setup(a, None, {}, None)
    s = replay(tmp_path / "cut", tmp_path / "r", pairing="latest", timeout=0.05, stream=None)
    assert s["pairing"] == "latest" and s["counts"]["commands"] == 301
    # 1 before the first reference, then every odometry logged > 0.05 s after the last one
    assert s["unanswered"] == {"no_reference_yet": 1, "stale_reference": 301 - 151 - 50}
    rep = [wrench_from_cdr(v)[2] for v in _by_stamp(tmp_path / "r" / "bag", REPLAY_CMD).values()]
    core = make_core(Setup(**{**setup.__dict__}))
    expect = [(0.0,) * 6]
    for k in range(1, 201):  # odometry k with reference k-1, while it is fresh
        st, p, q, nu, world, body, *_ = odometry_from_cdr(odom[k])
        _s, e, ed, edd = reference_from_cdr(refs[min(k - 1, 150)])
        expect.append(tuple(core.step(st, p, q, nu, world, body, Reference(e, ed, edd)).tau_out))
    assert [tuple(r) for r in rep[:201]] == expect
    assert all(tuple(r) == (0.0,) * 6 for r in rep[201:])


def test_non_finite_odometry_is_held_and_counted(tmp_path, batch_bag):
    """One NaN odometry sample: the last safe command is held (no state), counted
    'odometry'; the state rows after it carry rejected = 1, as the node's would."""
    enc = run_encoder()
    with BagReader(batch_bag) as a:
        w = BagWriter(tmp_path / "nan")
        for t in (contract.ODOM, contract.REFERENCE):
            w.add_topic(t, a.topics[t].type)
        k = 0
        for t, lg, pb, d in a.messages([contract.ODOM, contract.REFERENCE]):
            if t == contract.ODOM:
                k += 1
                if k == 100:
                    st, p, q, nu, *_ = odometry_from_cdr(d)
                    d = enc.odometry(st, [float("nan"), 0.0, 0.0], q, nu)
                    nan_stamp = st
            w.write(t, d, lg, pb)
        w.add_metadata("rov_run", a.metadata["rov_run"])
        w.close()
    s = replay(tmp_path / "nan", tmp_path / "r", stream=None)
    assert s["held"] == {"odometry": 1} and s["rejected"] == {"odometry": 1}
    assert s["counts"]["commands"] == 301 and s["counts"]["states"] == 300
    rep = _by_stamp(tmp_path / "r" / "bag", REPLAY_CMD)
    stamps = sorted(rep)
    i = stamps.index(nan_stamp)
    assert wrench_from_cdr(rep[nan_stamp])[2] == wrench_from_cdr(rep[stamps[i - 1]])[2]
    states = _by_stamp(tmp_path / "r" / "bag", REPLAY_STATE)
    assert nan_stamp not in states
    rejected = {st: deserialize(contract.TOPICS[STATE], v).position[-1]
                for st, v in states.items()}
    assert {rejected[st] for st in stamps[:i]} == {0.0}
    assert {rejected[st] for st in stamps[i + 1:]} == {1.0}
    assert "held (the last safe command sent), per reason: odometry 1" in \
        (tmp_path / "r" / "report.md").read_text()


def test_a_bag_without_a_run_record(tmp_path, batch_bag):
    """A recording of another origin (no rov_run): --controller is needed, the
    pairing is found from the stamps, the shipped vehicle and no Euler seed."""
    bag = _bag_with(tmp_path, batch_bag, [contract.ODOM, contract.REFERENCE, CMD], record=False)
    s = replay(bag, tmp_path / "r", controller="ptnftsmc", params={"Tc": 1.0}, stream=None)
    assert s["pairing"] == "stamp" and "each of the first 100 odometry stamps" in s["pairing_why"]
    assert s["vehicle"] == "bluerov2_heavy" and s["euler_seed"] is None
    assert s["comparison"]["matched_steps"] == 301 and s["recorded_controller"] == ""
    with BagReader(tmp_path / "r" / "bag") as b:
        assert set(b.metadata) - {"rosbag2"} == {"rov_replay"}
