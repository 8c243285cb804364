"""The ``rov-bringup`` command layer (rov_bringup/commands/): the argument types
its sub-commands share refuse a bad value in one line naming the option, exit 2;
and the console script's module imports nothing of the project when loaded, so
a graph run's fork server starts before the experiment, bag and model modules
load (commands/main.py, ``script``)."""
from __future__ import annotations

import subprocess
import sys

import pytest

from rov_bringup.commands.main import main as launcher_main


@pytest.mark.parametrize("command", [["run", "smoke"], ["play", "no_such_bag"],
                                     ["vehicle"], ["suite", "C"]])
@pytest.mark.parametrize("value", ["102", "x", "-1"])
def test_every_domain_option_refuses_a_bad_id_in_one_line(command, value, tmp_path, capsys):
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exc:
        launcher_main([*command, "--domain", value, "--out", str(out)])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("rov-bringup: error:") and "--domain" in err[0], err
    assert "0..101" in err[0] and repr(value) in err[0], err
    assert not out.exists()


def test_the_console_script_module_loads_nothing_of_the_project():
    code = ("import sys\n"
            "import rov_bringup.commands.main\n"
            "bad = sorted(m for m in sys.modules if m.startswith(('rov_bringup.', 'rov_sim', "
            "'rov_control', 'rclpy', 'numba')) and m != 'rov_bringup.commands.main' "
            "and m != 'rov_bringup.commands')\n"
            "print(bad[:8]); sys.exit(1 if bad else 0)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
