"""One schema, one line per bad input.

Each bad experiment/suite/sweep file or flag gives exactly one line
``rov-bringup: error: FILE: FIELD: what is allowed`` on stderr, exit status 2,
and creates nothing; sim_node's bad start-up parameters give one line
``sim_node: error: ...`` and exit 2. The plant, sim_node and experiment files
share every rule (rov_sim/schema.py).
"""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from rov_bringup.commands import main as launcher
from rov_bringup.analysis import cli as analyze_cli
from rov_bringup.experiment.spec import MAX_RUNS, load_experiment, parse_yaml
from rov_sim import schema
from rov_sim.plant import Disturbance, Uncertainty


def bringup(capsys, *argv):
    """rov-bringup in this process -> (exit code, stderr lines)."""
    with pytest.raises(SystemExit) as ei:
        raise SystemExit(launcher.main(list(argv)))
    err = capsys.readouterr().err
    return ei.value.code, err.splitlines()


def one_line(capsys, argv, *words, out=None):
    code, lines = bringup(capsys, *argv)
    assert code == 2, lines
    assert len(lines) == 1, lines
    assert lines[0].startswith("rov-bringup: error: "), lines
    for w in words:
        assert w in lines[0], lines[0]
    if out is not None:
        assert not out.exists(), "nothing may be created for a refused input"
    return lines[0]


def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    return p


@pytest.mark.parametrize("name, body, words", [
    ("unc_null", "uncertainty: null\n",
     ["uncertainty: must be a mapping of dM, dC, dD, dg", "<= 10", "got null"]),
    ("unc_list", "uncertainty: [0.1]\n", ["uncertainty: must be a mapping", "got [0.1]"]),
    ("dist_null", "disturbance: null\n", ["disturbance: must be a mapping of constant", "got null"]),
    ("dist_list", "disturbance: [1, 2]\n", ["disturbance: must be a mapping", "got [1, 2]"]),
    ("dist_neg", "disturbance:\n  amplitude: [1.0, -0.5, 0.0, 0.0, 0.0, 0.0]\n",
     ["disturbance.amplitude[1]: must be a finite number >= 0 and <= 10000, got -0.5"]),
    ("dur", "duration: 1.0e7\n",  # read as the float 1e7 (YAML 1.2), then the range applies
     ["duration: must be a finite number > 0 and <= 1e+06 (s), got 10000000.0"]),
    ("dup", "tc: 1.0\nduration: 2.0\ntc: 5.0\n",
     ["tc: duplicate key at line 3 (first at line 1)"]),
    ("empty", "", ["the file is empty (or only comments)"]),
    ("comment", "# only a comment\n\n", ["the file is empty (or only comments)"]),
    ("yes", "saturate: yes\n", ["saturate: must be true or false, got 'yes'"]),
    # finite but absurd: reached the plant (a NaN state at the first step) or the
    # sensor model (a math domain error) before these bounds
    ("att_std", "sensing:\n  enabled: true\n  attitude_std: [1.0e308, 0, 0]\n",
     ["sensing.attitude_std[0]: must be a finite number >= 0 and <= 3.14159", "got 1e+308"]),
    ("pos_std", "sensing:\n  enabled: true\n  position_std: [1.0e308, 0, 0]\n",
     ["sensing.position_std[0]: must be a finite number >= 0 and <= 100"]),
    ("dist_big", "disturbance:\n  amplitude: [1.0e308, 0, 0, 0, 0, 0]\n",
     ["disturbance.amplitude[0]: must be a finite number >= 0 and <= 10000, got 1e+308"]),
    ("freq_big", "disturbance:\n  frequency_hz: [1.0e308, 0, 0, 0, 0, 0]\n",
     ["disturbance.frequency_hz[0]: must be a finite number >= 0 and <= 10"]),
    ("current_big", "disturbance:\n  current_ned: [1.0e308, 0, 0]\n",
     ["disturbance.current_ned[0]: must be a finite number >= -10 and <= 10"]),
    ("eta_big", "initial_state: [1.0e308, 0, 0, 0, 0, 0]\n",
     ["initial_state[0]: must be a finite number >= -10000 and <= 10000, got 1e+308"]),
    ("nu_big", "initial_velocity: [0, 0, 0, 0, 0, 1.0e308]\n",
     ["initial_velocity[5]: must be a finite number >= -100 and <= 100"]),
])
def test_bad_experiment_file_one_line(capsys, tmp_path, name, body, words):
    f = write(tmp_path, f"{name}.yaml", body)
    out = tmp_path / "out"
    line = one_line(capsys, ["run", str(f), "--out", str(out)], f"error: {f}: ", *words, out=out)
    assert "Traceback" not in line


def test_not_utf8_file(capsys, tmp_path):
    f = write(tmp_path, "latin1.yaml", b"name: caf\xe9\n")
    one_line(capsys, ["run", str(f), "--out", str(tmp_path / "o")],
             f"{f}: not UTF-8 text (byte 0xe9 at line 1)", out=tmp_path / "o")


@pytest.mark.parametrize("param, words", [
    ("k1=[unclosed", ["--param: k1: '[unclosed'", "not valid YAML"]),
    ("k1=!!python/name:os.system", ["--param: k1:", "tag", "is not allowed"]),
    ("=1", ["must be NAME=VALUE"]),
])
def test_bad_param_flag_one_line(capsys, tmp_path, param, words):
    one_line(capsys, ["run", "smoke", "--param", param, "--out", str(tmp_path / "o")], *words,
             out=tmp_path / "o")


def test_bad_param_flag_in_a_real_process_no_traceback(tmp_path):
    r = subprocess.run([sys.executable, "-m", "rov_bringup.commands.main", "run", "smoke", "--param",
                        "k1=!!python/name:os.system", "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and len(r.stderr.splitlines()) == 1, r.stderr
    assert r.stderr.startswith("rov-bringup: error: ") and "Traceback" not in r.stderr


def test_out_below_a_file_and_unwritable(capsys, tmp_path):
    f = write(tmp_path, "afile", "x")
    one_line(capsys, ["run", "smoke", "--out", str(f / "sub")], f"{f / 'sub'}: --out: ",
             "is a file, not a folder")
    assert f.read_text() == "x"
    one_line(capsys, ["run", "smoke", "--out", "/proc/x"], "/proc/x: --out: cannot create a folder")
    one_line(capsys, ["run", "smoke", "--out", str(f)], "already exists")
    assert f.read_text() == "x", "an existing file is never overwritten"


def test_suite_that_includes_itself(capsys, tmp_path):
    f = tmp_path / "self.yaml"
    f.write_text(f"suite: self\ninclude: [{f}]\n")
    one_line(capsys, ["suite", str(f), "--out", str(tmp_path / "o")],
             f"{f}: include: the suite includes itself (self.yaml -> self.yaml)",
             out=tmp_path / "o")
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    a.write_text(f"include: [{b}]\n")
    b.write_text(f"include: [{a}]\n")
    one_line(capsys, ["suite", str(a), "--out", str(tmp_path / "o")],
             "a.yaml -> b.yaml -> a.yaml", out=tmp_path / "o")


@pytest.mark.parametrize("label", [".", ".."])
def test_dot_labels(capsys, tmp_path, label):
    f = write(tmp_path, "s.yaml", f'suite: s\nbase: smoke\nruns:\n  - {{label: "{label}", tc: 1.0}}\n')
    one_line(capsys, ["suite", str(f), "--out", str(tmp_path / "o")],
             f"{f}: runs[0].label: '{label}' cannot name a run folder", out=tmp_path / "o")


def test_two_labels_one_folder_refused_before_any_run(capsys, tmp_path):
    f = write(tmp_path, "s.yaml", 'suite: s\nbase: smoke\nruns:\n  - {label: "a b", tc: 1.0}\n'
                                  '  - {label: "a_b", tc: 2.0}\n')
    out = tmp_path / "o"
    one_line(capsys, ["suite", str(f), "--out", str(out), "--engine", "batch"],
             "'s/a b' and 's/a_b' both name the run folder 'a_b'", out=out)


def test_sweep_with_bad_trajectory_params_refused_before_any_run(capsys, tmp_path):
    f = write(tmp_path, "sw.yaml", "base: {trajectory: helix, duration: 0.2}\nsweep:\n"
                                   "  trajectory_params.radius: [1.0, -1.0]\n")
    out = tmp_path / "o"
    one_line(capsys, ["sweep", str(f), "--out", str(out)],
             f"{f}: run sw/radius=-1: trajectory_params:", "'radius' = -1.0", out=out)


def test_sweep_run_maximum_and_override(capsys, tmp_path):
    f = write(tmp_path, "big.yaml", "base: smoke\nsweep:\n  tc: {linspace: [1, 2, 1000]}\n"
                                    "  seed: {range: [0, 1000]}\n")
    out = tmp_path / "o"
    one_line(capsys, ["sweep", str(f), "--out", str(out)],
             f"sweep: 1,000,000 runs (1000 x 1000) exceed the maximum of {MAX_RUNS:,}",
             "--max-runs", out=out)
    g = write(tmp_path, "three.yaml", "base: smoke\nsweep:\n  tc: [1.0, 2.0, 3.0]\n")
    one_line(capsys, ["sweep", str(g), "--out", str(out), "--max-runs", "2"],
             "3 runs (3) exceed the maximum of 2", out=out)
    one_line(capsys, ["sweep", str(g), "--out", str(out), "--max-runs", "0"],
             "argument --max-runs: '0': must be an integer >= 1", out=out)


def test_yaml_12_core_schema():
    """The file reader: YAML 1.2 floats and booleans, not YAML 1.1's."""
    assert parse_yaml("a: 1.0e7\nb: 1e3\nc: -2.5E-3\nd: .inf\n") == \
        {"a": 1e7, "b": 1000.0, "c": -2.5e-3, "d": float("inf")}
    assert parse_yaml("a: yes\nb: on\nc: true\nd: False\n") == \
        {"a": "yes", "b": "on", "c": True, "d": False}
    assert parse_yaml("a: 010\nb: 0o10\nc: 0x1f\nd: 1:30\ne: 1_000\nf: ~\n") == \
        {"a": 10, "b": 8, "c": 31, "d": "1:30", "e": "1_000", "f": None}


def test_float_forms_accepted_in_files(tmp_path):
    f = write(tmp_path, "d.yaml", "duration: 1.0e5\ntc: 5e0\n")
    e = load_experiment(f)
    assert e["duration"] == 100000.0 and isinstance(e["duration"], float) and e["tc"] == 5.0


def test_rov_analyze_out_one_line(capsys, tmp_path):
    f = write(tmp_path, "afile", "x")
    for out, words in ((str(f), "is a file, not a folder"), (str(f / "x"), "is a file"),
                       ("/proc/x", "cannot write in /proc")):
        assert analyze_cli.main([str(tmp_path), "--out", out]) == 2
        lines = capsys.readouterr().err.splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"rov-analyze: error: {out}: --out: "), lines
        assert words in lines[0], lines
    assert f.read_text() == "x"


# ---- one schema: the plant, sim_node and experiment files share every rule ------------
def test_plant_node_and_experiment_share_the_rules():
    from rov_sim.sim_node import PARAMS

    # the plant's classes hold exactly the schema's fields
    assert list(Uncertainty.__dataclass_fields__) == list(schema.UncertaintySpec.model_fields)
    assert list(Disturbance.__dataclass_fields__) == list(schema.DisturbanceSpec.model_fields)
    # one uncertainty bound (the node had 100, experiment files 10)
    for k in ("dM", "dC", "dD", "dg"):
        r = PARAMS[f"uncertainty.{k}"][1].floating_point_range[0]
        assert (r.from_value, r.to_value) == (-1.0, schema.UNCERTAINTY_MAX) == (-1.0, 10.0)
        with pytest.raises(ValueError, match=f"Uncertainty.{k}: must be a finite number > -1 and <= 10"):
            Uncertainty(**{k: 10.5})
    # a negative amplitude: the same words from the plant and from an experiment file
    with pytest.raises(ValueError) as ei:
        Disturbance(amplitude=np.array([1.0, -0.5, 0, 0, 0, 0]))
    assert str(ei.value) == ("Disturbance.amplitude[1]: must be a finite number >= 0 and "
                             "<= 10000, got -0.5")
    # the node's ranges are the schema's
    r = PARAMS["dt"][1].floating_point_range[0]
    assert (r.from_value, r.to_value) == schema.bounds(schema.SimFields, "dt")
    # strict: a bool is not a number, a string is not a bool
    with pytest.raises(ValueError, match="Uncertainty.dM: must be a finite number"):
        Uncertainty(dM=True)


def test_plant_accepts_numpy_as_before():
    d = Disturbance(constant=np.arange(6.0), amplitude=[1, 2, 3, 4, 5, 6])
    assert d.constant.dtype == float and d.amplitude.tolist() == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    assert not d.constant.flags.writeable
    assert Uncertainty(np.float64(0.5), 1, 0.0, -0.5).dC == 1.0


# ---- sim_node start-up ------------------------------------------------
@pytest.mark.parametrize("args, words", [
    (["-p", "initial_eta:=[]"], ["parameter 'initial_eta': must be a list of 6 numbers",
                                 "got an empty value"]),
    (["-p", "initial_nu:=[]"], ["parameter 'initial_nu': must be a list of 6 numbers"]),
    (["--params-file", "/nonexistent.yaml"], ["--params-file /nonexistent.yaml: cannot be read"]),
    (["-p", "vehicle:="], ["parameter 'vehicle': empty value in '-p vehicle:='",
                           "a shipped vehicle name (bluerov2_heavy"]),
    (["-p", "dt:=5.0"], ["parameter 'dt': must be a finite number >= 1e-06 and <= 0.1 (s), got 5.0"]),
    (["-p", "uncertainty.dM:=50.0"], ["parameter 'uncertainty.dM': must be a finite number > -1 "
                                      "and <= 10, got 50.0"]),
    (["-p", "lockstep:=maybe"], ["parameter 'lockstep': must be true or false, got 'maybe'"]),
    # what rcl refuses at rclpy.init (with a log line of its own) is caught first
    (["-p", "dt:=[1.0"], ["parameter 'dt': '[1.0' is not a YAML value"]),
    (["-p", "initial_eta:=[1.0, 2]"], ["parameter 'initial_eta': a list must hold values of one "
                                       "type", "1.0, not 1"]),
    (["-p", "dt:=1"], ["parameter 'dt': must be a finite number", "got 1", "1.0, not 1"]),
    # an exponent without its sign is a float to rcl (YAML 1.2): the range applies, not
    # "a list must hold values of one type" (PyYAML, YAML 1.1, read it as a string)
    (["-p", "initial_eta:=[1.0e308, 0.0, 0.0, 0.0, 0.0, 0.0]"],
     ["parameter 'initial_eta': initial_eta[0]: must be a finite number >= -10000 and <= 10000",
      "got 1e+308"]),
])
def test_sim_node_startup_errors_one_line(procs, args, words, tmp_path):
    p = procs.python("rov_sim.sim_node", "--ros-args", *args)
    p.wait(timeout=30)
    rc, out = procs.stop(p)
    lines = [ln for ln in out.splitlines() if ln.strip()]
    assert rc == 2, out
    assert len(lines) == 1 and lines[0].startswith("sim_node: error: "), out
    for w in words:
        assert w in lines[0], lines[0]


def test_an_exponent_without_its_sign_starts_the_node(procs, tmp_path):
    """[1.5e3, ...] is a double array to rcl; the start-up check refused it as a
    list of mixed types."""
    p = procs.python("rov_sim.sim_node", "--ros-args", "-p", "lockstep:=false",
                     "-p", "initial_eta:=[1.5e3, 0.0, 0.0, 0.0, 0.0, 0.0]",
                     log=tmp_path / "out.log")
    assert procs.wait_output(p, "[sim_node]: "), procs.output(p)
    rc, out = procs.stop(p)
    assert rc == 0 and "error" not in out, out


def test_shipped_sim_params_file_matches_the_schema():
    """rov_sim/config/sim.yaml lists every sim_node parameter with the schema's default."""
    from importlib import resources

    import yaml
    from rov_sim.sim_node import PARAMS

    data = yaml.safe_load((resources.files("rov_sim") / "config" / "sim.yaml").read_text())
    flat = {}
    for k, v in data["/**"]["ros__parameters"].items():
        if isinstance(v, dict):
            flat.update({f"{k}.{s}": x for s, x in v.items()})
        else:
            flat[k] = v
    assert flat == {k: d for k, (d, _) in PARAMS.items()}


def test_sim_node_params_file_not_yaml_one_line(procs, tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("/**:\n  ros__parameters:\n    dt: [1\n")
    p = procs.python("rov_sim.sim_node", "--ros-args", "--params-file", str(f))
    p.wait(timeout=30)
    rc, out = procs.stop(p)
    lines = [ln for ln in out.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1, out
    assert lines[0].startswith(f"sim_node: error: --params-file {f}: not valid YAML (line 4"), out
