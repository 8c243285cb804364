"""The compiled kernels compute what their Python source says.

The model, plant, measurement, PTNFTSMC law, wrench bound and bag-row code
runs compiled by numba (rov_description.kernels). With NUMBA_DISABLE_JIT=1
numba runs the same functions as plain Python; a run of each controller,
with disturbance, water current and uncertainty, must give the same numbers
bit for bit both ways (no fast-math, operations in the written order).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np

from rov_bringup.step.rows import Trace
from rov_bringup.step.loop import simulate
from rov_bringup.experiment.spec import load_experiment, with_overrides

CONTROLLERS = ("ptnftsmc", "nftsmc", "ftsmc", "ptsmc")
OVERRIDES = {
    "duration": 0.2,
    "initial_state": [1.0, -0.5, 0.3, 0.2, 1.4, -0.3],
    "uncertainty": {"dM": 0.1, "dC": -0.05, "dD": 0.2, "dg": 0.02},
    "disturbance": {"constant": [1.0, -2.0, 0.5, 0.1, 0.0, -0.1],
                    "amplitude": [3.0, 1.0, 2.0, 0.2, 0.3, 0.1],
                    "frequency_hz": [0.5, 0.2, 1.0, 0.1, 0.3, 0.7],
                    "phase": [0.0, 1.0, 2.0, 0.5, 0.1, 0.3],
                    "current_ned": [0.2, -0.1, 0.05]},
}

_SCRIPT = """
import json, sys
from rov_bringup.step.rows import Trace
from rov_bringup.step.loop import simulate
from rov_bringup.experiment.spec import load_experiment, with_overrides
from rov_description import kernels
assert not hasattr(kernels.nu_dot, "signatures"), "NUMBA_DISABLE_JIT=1 did not take"
out = {}
for name in sys.argv[2:]:
    tr = Trace()
    simulate(with_overrides(load_experiment("paper_base"), dict(json.loads(sys.argv[1]),
             controller=name)), trace=tr)
    out[name] = {"x": [list(map(float, x)) for x in tr.x],
                 "tau": [list(map(float, t)) for t in tr.tau]}
print(json.dumps(out))
"""


def _trace(name):
    tr = Trace()
    simulate(with_overrides(load_experiment("paper_base"), dict(OVERRIDES, controller=name)),
             trace=tr)
    return np.array(tr.x), np.array(tr.tau)


def test_kernels_are_compiled():
    from rov_description import kernels
    from rov_sim import plant

    assert os.environ.get("NUMBA_DISABLE_JIT", "0") == "0"
    assert hasattr(kernels.nu_dot, "signatures") and hasattr(plant._rk4_steps, "signatures")


def test_compiled_run_equals_the_interpreted_source_bit_for_bit():
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    proc = subprocess.run([sys.executable, "-c", _SCRIPT, json.dumps(OVERRIDES), *CONTROLLERS],
                          env=env, capture_output=True, text=True, timeout=280)
    assert proc.returncode == 0, proc.stderr[-2000:]
    interpreted = json.loads(proc.stdout)
    for name in CONTROLLERS:
        x, tau = _trace(name)
        assert x.shape == (201, 13)
        assert np.abs(tau).max() > 1.0  # the controllers act (not a trivial comparison)
        np.testing.assert_array_equal(x, np.array(interpreted[name]["x"]), err_msg=name)
        np.testing.assert_array_equal(tau, np.array(interpreted[name]["tau"]), err_msg=name)


def test_the_cache_digest_follows_every_file_with_compiled_functions(tmp_path):
    """numba checks a cached function against its own file only; the cache
    directory is named by a digest over all files with compiled functions, so
    editing a callee in another file (base.switch_value, kernels.nu_dot) starts
    a fresh cache instead of running stale code."""
    from rov_description import jit as kernels

    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "law.py").write_text("from k import njit\n@njit\ndef f(x):\n    return g(x)\n")
    (pkg / "callee.py").write_text("@njit\ndef g(x):\n    return x + 1.0\n")
    (pkg / "plain.py").write_text("def h():\n    return 1\n")
    d0 = kernels.sources_digest([str(pkg)])
    assert kernels.sources_digest([str(pkg)]) == d0
    (pkg / "plain.py").write_text("def h():\n    return 2\n")   # no compiled function
    assert kernels.sources_digest([str(pkg)]) == d0
    (pkg / "callee.py").write_text("@njit\ndef g(x):\n    return x + 2.0\n")
    d1 = kernels.sources_digest([str(pkg)])
    assert d1 != d0 and len(d1) == 16


def test_the_kernels_are_cached_under_the_digest_of_the_installed_sources():
    import numba

    from rov_description import jit

    from rov_sim import plant  # a compiled module: decorating sets the cache up
    roots = jit._package_roots()
    assert len(roots) == len(jit.PACKAGES) == 5   # the four and rov_ardusub (its mixer)
    assert jit.active_cache_dir() == numba.config.CACHE_DIR
    assert os.path.basename(jit.active_cache_dir()) == jit.sources_digest(roots)
    assert plant._rk4_steps._cache._cache_path.startswith(jit.active_cache_dir())


def test_old_cache_digests_are_pruned_and_the_active_one_kept(tmp_path, monkeypatch):
    from rov_description import jit

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    old, recent = tmp_path / ("a" * 16), tmp_path / ("b" * 16)
    other = tmp_path / "not_a_digest"
    for d in (old, recent, other):
        d.mkdir()
    t = 1_000_000_000.0
    os.utime(old, (t - jit.PRUNE_AFTER_S - 10, t - jit.PRUNE_AFTER_S - 10))
    os.utime(recent, (t - 10, t - 10))
    os.utime(other, (t - jit.PRUNE_AFTER_S - 10, t - jit.PRUNE_AFTER_S - 10))
    assert jit.prune_caches(now=t) == [str(old)]
    assert not old.exists() and recent.exists() and other.exists()


def test_importing_the_description_needs_no_numba():
    """rov-analyze's imports (the contract, frames, CDR, vehicle files) load no
    numba and set up no cache: the compiled modules are imported only by what runs them."""
    code = ("import sys\n"
            "import rov_description, rov_description.contract, rov_description.frames\n"
            "import rov_description.cdr, rov_description.vehicle\n"
            "rov_description.load_vehicle('bluerov2_heavy')\n"
            "import rov_bringup.analysis.report, rov_bringup.analysis.cli, rov_bringup.bag\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('numba', 'rclpy'))\n"
            "print(bad[:5]); sys.exit(1 if bad else 0)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


def test_the_compiled_modules_import_without_numba_until_a_kernel_is_used():
    """rov-bringup's own imports (the launcher, the controllers, the plant, the
    thrusters) load no numba (jit.CompiledFunction); the first call of a
    kernel loads it, makes every pending function a dispatcher and gives the
    modules' globals the dispatchers; a proxy held elsewhere still computes
    the same, and pickles to the very object it was."""
    code = (
        "import pickle, sys\n"
        "import numpy as np\n"
        "import rov_bringup.commands.main, rov_control, rov_sim.plant, rov_description.thrusters\n"
        "from rov_control.controllers import ptnftsmc\n"
        "from rov_description import jit, kernels\n"
        "proxy = ptnftsmc._law_kernel\n"
        "assert 'numba' not in sys.modules, 'numba imported by the imports'\n"
        "assert isinstance(proxy, jit.CompiledFunction) and isinstance(kernels.nu_dot, jit.CompiledFunction)\n"
        "assert pickle.loads(pickle.dumps(proxy)) is proxy\n"
        "from rov_description import VehicleModel, load_vehicle\n"
        "c = rov_control.load_controller('ptnftsmc')(VehicleModel(load_vehicle('bluerov2_heavy')))\n"
        "assert 'numba' not in sys.modules, 'numba imported by configuring a controller'\n"
        "e = np.full(6, 0.1); z = np.zeros(6); out = np.zeros((5, 6))\n"
        "proxy(e, z, z, c._kv, out)\n"
        "assert 'numba' in sys.modules\n"
        "from numba.core.registry import CPUDispatcher\n"
        "assert isinstance(ptnftsmc._law_kernel, CPUDispatcher), type(ptnftsmc._law_kernel)\n"
        "assert isinstance(kernels.nu_dot, CPUDispatcher), 'every pending function made at once'\n"
        "assert jit.py_func(ptnftsmc._law_kernel) is jit.py_func(proxy)\n"
        "out2 = np.zeros((5, 6)); ptnftsmc._law_kernel(e, z, z, c._kv, out2)\n"
        "assert (out == out2).all() and np.isfinite(out).all()\n"
        "assert pickle.loads(pickle.dumps(proxy)) is ptnftsmc._law_kernel\n"
        "print('ok')\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "ok" in r.stdout, r.stdout + r.stderr


def test_an_argument_error_of_rov_bringup_loads_no_numba(tmp_path):
    """The launcher refuses a bad gain, found by validating the experiment with
    the controllers' own code, without numba (python -X importtime lists every
    module a process imports)."""
    r = subprocess.run([sys.executable, "-X", "importtime", "-m", "rov_bringup.commands.main", "run",
                        "smoke", "--param", "Tc=-1", "--out", str(tmp_path / "x")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stdout + r.stderr[-2000:]
    assert "gain 'Tc' = -1.0 is invalid" in r.stderr
    imported = [ln.rsplit("|", 1)[-1].strip() for ln in r.stderr.splitlines() if "import time:" in ln]
    assert "rov_control.controllers.base" in imported and "rov_description.kernels" in imported
    assert "numba" not in imported
    assert not (tmp_path / "x").exists()


def test_fma_rounds_once_compiled_and_interpreted():
    """kernels.fma is a fused multiply-add: a b + c rounded once, compiled (LLVM's
    llvm.fma.f64) and in Python (exact rationals, what NUMBA_DISABLE_JIT=1 runs);
    a b + c written out rounds twice and differs here."""
    from numba import njit

    from rov_description import jit, kernels

    jit._make_all()
    fma = kernels.fma   # the intrinsic, once numba is in
    f = njit(lambda a, b, c: fma(a, b, c))
    a, b, c = 1.0 + 2.0 ** -30, 1.0 - 2.0 ** -30, -1.0
    assert a * b + c == 0.0
    assert f(a, b, c) == -2.0 ** -60 == kernels._fma_exact(a, b, c)
    rng = np.random.default_rng(7)
    x = rng.standard_normal((2000, 3)) * 10.0 ** rng.integers(-8, 8, (2000, 3))
    got = np.array([f(*r) for r in x])
    want = np.array([kernels._fma_exact(*r) for r in x])
    np.testing.assert_array_equal(got, want)
    assert (got != x[:, 0] * x[:, 1] + x[:, 2]).any()   # not the twice-rounded sum


def test_the_robust_laws_allocation_keeps_its_factorisations_in_kv():
    """robust_ptnftsmc's output bound allocates with the scratch at the end of its
    kv (robust_kernel._alloc_slot): after a run its cache is filled, and it is
    the cache a fresh allocation scratch gets from the same A and B (one call of
    alloc_kernel), so every later step reuses factorisations of its own matrices."""
    from rov_control.controllers import robust_kernel as rk
    from rov_description.allocation import alloc_kernel, alloc_scratch

    from rov_bringup.step.loop import make_cores
    from rov_bringup.step.memory import MemoryRows

    exp = with_overrides(load_experiment("realistic"), {"duration": 1.0})
    m = MemoryRows(60)
    simulate(exp, memory=m, step="compiled")
    sim, core, traj = make_cores(exp)
    kv = core.ctrl._kv
    n = int(kv[rk.K_NTHR])
    o, size = rk._alloc_slot(n)
    assert n == 8 and o + size == kv.size and size == alloc_scratch(n).size
    assert not kv[o:].any()   # zeros when built: no cache yet
    # run the law through its steps (the compiled loop on these very objects)
    from rov_bringup.step import compiled
    compiled.run(sim, core, traj, MemoryRows(60), None)
    kept = kv[o:o + size].copy()
    assert kept[6 + n] == 1.0   # the QR's flag: kept
    a, b, w, lo, hi, _bp = rk._arr_slots(n)
    A, B = kv[a:b].reshape(6 + n, n), kv[b:w].reshape(6, n)
    fresh = alloc_scratch(n)
    alloc_kernel(A, B, kv[w:lo], np.array([5.0, -3.0, 2.0, 0.1, 0.0, -0.2]), kv[lo:hi],
                 kv[hi:hi + n], np.empty(n), np.empty(n, np.int64), fresh, kv[rk.K_TOL],
                 int(kv[rk.K_MAXIT]))
    np.testing.assert_array_equal(kept[6 + n:], fresh[6 + n:])
