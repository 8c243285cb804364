"""The package layout's one-way imports (docs/architecture.md), read from the
sources: a module that imports against the arrow fails here, naming the line."""
from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"


def _imports(path: Path, top_level_only: bool = False):
    """(line, absolute module name) of every import in a file (or only of those
    at module level, run at import); relative imports resolved against the
    file's package."""
    pkg = ".".join(path.relative_to(SRC).with_suffix("").parts[1:-1])
    tree = ast.parse(path.read_text(), str(path))
    for node in (tree.body if top_level_only else ast.walk(tree)):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            yield node.lineno, mod


def _files(package_dir: str):
    return sorted((SRC / package_dir).rglob("*.py"))


#: package dir -> top-level modules it must never import
FORBIDDEN = {
    "rov_description/rov_description": ("rov_sim", "rov_control", "rov_bringup", "rov_ardusub"),
    "rov_sim/rov_sim": ("rov_control", "rov_bringup", "rov_ardusub"),
    "rov_control/rov_control": ("rov_sim", "rov_bringup", "rov_ardusub"),
    # the real vehicle's driver takes the simulator's place: it belongs to neither the
    # simulator nor the controllers, and depends on the vehicle description alone
    "rov_ardusub/rov_ardusub": ("rov_sim", "rov_control", "rov_bringup"),
}


@pytest.mark.parametrize("package_dir", sorted(FORBIDDEN))
def test_packages_import_only_downwards(package_dir):
    if not (SRC / package_dir).is_dir():
        pytest.skip(f"{package_dir} is not in this tree")
    bad = [f"{f.relative_to(SRC)}:{line} imports {mod}"
           for f in _files(package_dir) for line, mod in _imports(f)
           if mod and mod.split(".")[0] in FORBIDDEN[package_dir]]
    assert not bad, "\n".join(bad)


def _runtime_imports(path: Path):
    """Module-level imports of rclpy or numba (a function may import rclpy for an
    optional feature, e.g. decoding into message objects; importing the module
    must not need it)."""
    return [(line, mod) for line, mod in _imports(path, top_level_only=True)
            if (mod or "").split(".")[0] in ("rclpy", "numba")]


def test_bag_io_imports_no_sibling():
    """bag/ is the rosbag2 MCAP format alone: nothing else of the project, and
    no ROS runtime at import."""
    bad = [f"{f.relative_to(SRC)}:{line} imports {mod}"
           for f in _files("rov_bringup/rov_bringup/bag") for line, mod in _imports(f)
           if mod and mod.split(".")[0] in ("rov_description", "rov_sim", "rov_control",
                                             "rov_bringup")
           and not mod.startswith("rov_bringup.bag")]
    bad += [f"{f.relative_to(SRC)}:{line} imports {mod} at module level"
            for f in _files("rov_bringup/rov_bringup/bag") for line, mod in _runtime_imports(f)]
    assert not bad, "\n".join(bad)


def test_analysis_needs_only_the_bag_and_the_contract():
    """analysis/ reads bags: it may import bag/ and rov_description's contract,
    frames and CDR, nothing that runs a vehicle (no rov_sim or rov_control; no
    rclpy or numba at import: synth.py, which makes test bags, serialises with
    rclpy inside its function). The actuator metrics (analysis/actuators.py)
    use the model (rov_description's vehicle, model and thrusters) inside
    their functions only, for bags that have thrusters: thrusters.py compiles
    with numba, so it is never imported at module level."""
    allowed = ("rov_bringup.bag", "rov_bringup.analysis", "rov_description.contract",
               "rov_description.frames", "rov_description.cdr")
    lazy_only = ("rov_description.vehicle", "rov_description.model",
                 "rov_description.thrusters")
    bad = []
    for f in _files("rov_bringup/rov_bringup/analysis"):
        bad += [f"{f.relative_to(SRC)}:{line} imports {mod} at module level"
                for line, mod in _imports(f, top_level_only=True)
                if (mod or "").startswith(lazy_only)]
    allowed += lazy_only
    for f in _files("rov_bringup/rov_bringup/analysis"):
        for line, mod in _imports(f):
            top = (mod or "").split(".")[0]
            if top in ("rov_sim", "rov_control") or (
                    top in ("rov_bringup", "rov_description") and not mod.startswith(allowed)
                    and mod not in ("rov_description",)):
                bad.append(f"{f.relative_to(SRC)}:{line} imports {mod}")
        bad += [f"{f.relative_to(SRC)}:{line} imports {mod} at module level"
                for line, mod in _runtime_imports(f)]
    assert not bad, "\n".join(bad)


def test_batch_engine_imports_no_ros():
    code = ("import sys\n"
            "import rov_bringup.batch.driver, rov_bringup.batch.run, rov_bringup.step.loop\n"
            "import rov_bringup.experiment.spec\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] == 'rclpy')\n"
            "print(bad[:5]); sys.exit(1 if bad else 0)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


# ------------------------------------------------------- modules inside each package
#: every package's import directory under src/
PACKAGES = tuple(p for p in ("rov_description/rov_description", "rov_sim/rov_sim",
                              "rov_control/rov_control", "rov_ardusub/rov_ardusub",
                              "rov_bringup/rov_bringup") if (SRC / p).is_dir())

#: rov_bringup's sub-packages by rank: a module imports only modules of a lower
#: rank or of its own sub-package (docs/architecture.md, "rov_bringup's layout").
#: Same-rank sub-packages do not import each other.
BRINGUP_RANKS = {
    "bag": 0,          # the rosbag2 MCAP format
    "analysis": 1,     # bags -> metrics, figures, reports
    "experiment": 2,   # spec files, sweeps, draws, run record, run outcome
    "step": 3,         # the cores' step, recorded rows, the compiled loop
    "batch": 4,        # one run, local and Dask engines, sweep results
    "live": 4,         # the Foxglove bridge and view
    "offline": 5,      # play and replay of recorded bags
    "graph": 5,        # domains, fork server, node processes, recorder, run_graph, vehicle
    "commands": 6,     # argparse, main and the console script
}
#: the longest chain of rov_bringup modules, each importing the next (imports
#: inside functions included): at most this many (the layout's target)
MAX_CHAIN = 7


def _modules(package_dir: str) -> dict:
    """dotted module name -> file, for one package's import directory."""
    root = SRC / package_dir
    out = {}
    for f in sorted(root.rglob("*.py")):
        parts = f.relative_to(root.parent).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = f
    return out


def _edges(package_dir: str) -> dict:
    """module -> {module of the same package it imports: (line, ...)}; ``from
    pkg import name`` counts as importing pkg.name when that is a module, else
    pkg itself."""
    mods = _modules(package_dir)
    edges = {m: {} for m in mods}
    for m, f in mods.items():
        pkg = m if f.name == "__init__.py" else m.rpartition(".")[0]
        tree = ast.parse(f.read_text(), str(f))
        for node in ast.walk(tree):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                subs = [f"{mod}.{a.name}" for a in node.names if f"{mod}.{a.name}" in mods]
                targets = subs + ([mod] if len(subs) < len(node.names) else [])
            for t in targets:
                while t and t not in mods:
                    t = t.rpartition(".")[0]
                if t and t != m:
                    edges[m].setdefault(t, node.lineno)
    return edges


def _cycles(edges: dict) -> list:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


@pytest.mark.parametrize("package_dir", PACKAGES)
def test_no_import_cycles_inside_a_package(package_dir):
    """No two modules of a package import each other, directly or through
    others, counting imports inside functions."""
    edges = _edges(package_dir)
    cycles = _cycles(edges)
    msg = [" <-> ".join(c) + ": " + "; ".join(
        f"{a} imports {b} (line {edges[a][b]})" for a in c for b in c if b in edges[a])
        for c in cycles]
    assert not cycles, "\n".join(msg)


def _sub_package(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def test_bringup_sub_packages_rank():
    """Each rov_bringup module is in a ranked sub-package and imports only
    modules of a lower rank or of its own sub-package."""
    edges = _edges("rov_bringup/rov_bringup")
    bad = []
    for m, targets in sorted(edges.items()):
        sub = _sub_package(m)
        if sub is None:
            continue    # rov_bringup/__init__.py
        if sub not in BRINGUP_RANKS:
            bad.append(f"{m}: not in a ranked sub-package ({', '.join(BRINGUP_RANKS)})")
            continue
        for t, line in sorted(targets.items()):
            ts = _sub_package(t)
            if ts is None:
                bad.append(f"{m}:{line} imports the package {t}")
            elif ts != sub and BRINGUP_RANKS[ts] >= BRINGUP_RANKS[sub]:
                bad.append(f"{m}:{line} imports {t} ({ts}, rank {BRINGUP_RANKS[ts]}; "
                           f"{sub} is rank {BRINGUP_RANKS[sub]})")
    assert not bad, "\n".join(bad)


def _longest_chain(edges: dict) -> list:
    memo = {}

    def chain(v, seen=()):
        if v in memo:
            return memo[v]
        best = []
        for w in edges[v]:
            if w not in seen:
                c = chain(w, seen + (v,))
                if len(c) > len(best):
                    best = c
        memo[v] = [v] + best
        return memo[v]

    return max((chain(v) for v in sorted(edges)), key=len)


def test_bringup_import_chain_is_short(capsys):
    """The longest chain of rov_bringup modules each importing the next (the
    depth a command can reach), printed."""
    c = _longest_chain(_edges("rov_bringup/rov_bringup"))
    with capsys.disabled():
        print(f"\nrov_bringup's longest import chain: {len(c)} modules: {' -> '.join(c)}")
    assert len(c) <= MAX_CHAIN, " -> ".join(c)


MAX_LINES = 600


def test_no_source_file_over_600_lines():
    """No source file of a package is over 600 lines: a file that long mixes
    concerns; no file is exempt."""
    big = []
    for p in PACKAGES:
        for f in _files(p):
            n = len(f.read_text().splitlines())
            if n > MAX_LINES:
                big.append(f"{f.relative_to(SRC)}: {n} lines")
    assert not big, "\n".join(big)


#: a tracker reference (the word issue or issues, either case, and a number, or a hash sign
#: and a number) or a path of one machine (under /work, /root, /home, /tmp);
#: another project's issue or pull request ("owner/repo issue" and its number,
#: "PR" and its number) is a citation, not history
_HISTORY = re.compile(r"\b[Ii]ssues? \d+|\b[Ii]ssue\d+|(?<![\w&/])#\d+\b|(?<![\w.~])/(?:work|root|home)/\w"
                      r"|(?<![\w.~])/tmp/\w")
_CITATION = re.compile(r"[\w-]+/[\w-]+ issue #\d+|\bPR #\d+")
#: the text a user or a reader gets: the README, docs, every package's sources
#: and data (not src/interfaces: published definitions, copied as they are),
#: the tests, benchmarks and scripts
_TEXT_SUFFIXES = {".py", ".md", ".yaml", ".yml", ".xml", ".cfg", ".txt", ".sh", ".urdf",
                  ".msg", ".srv", ".action", ".json", ".toml"}
_SKIP_PARTS = {"__pycache__", "node_modules", ".pytest_cache"}


def _text_files():
    root = SRC.parent
    yield root / "README.md"
    yield from sorted((root / "docs").rglob("*.md"))
    for top in [SRC / p.split("/")[0] for p in PACKAGES] + [root / "tests", root / "benchmarks",
                                                              root / "scripts"]:
        for f in sorted(top.rglob("*")):
            if (f.is_file() and not _SKIP_PARTS.intersection(f.parts)
                    and not any(part.endswith(".egg-info") for part in f.parts)
                    and (f.suffix in _TEXT_SUFFIXES or top.name == "scripts")):
                yield f


def test_docs_and_sources_cite_no_tracker_issue_or_machine_path():
    """Docs, docstrings and comments state intent: no tracker issue numbers, no
    paths of one machine (history is git's), in any text file of the project."""
    bad = [f"{f.relative_to(SRC.parent)}:{i}: {line.strip()[:100]}"
           for f in _text_files() for i, line in enumerate(f.read_text().splitlines(), 1)
           if _HISTORY.search(_CITATION.sub("", line))]
    assert not bad, f"{len(bad)} line(s):\n" + "\n".join(bad)


def test_ardusub_logic_imports_no_ros():
    """The mixer inverse, the failure rules, the boot clock and the MAVLink side are
    ROS-free (tested alone, shared by the driver node and the MAVROS bridge)."""
    code = ("import sys\n"
            "import rov_ardusub.mixer, rov_ardusub.rules, rov_ardusub.clock, rov_ardusub.link\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] == 'rclpy')\n"
            "print(bad[:5]); sys.exit(1 if bad else 0)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


def test_one_class_name_per_concept():
    """No two modules of the project's packages define a class of the same name
    (a name says one thing: one StartupError, one SchemaError)."""
    where: dict = {}
    for p in PACKAGES:
        for f in _files(p):
            for node in ast.parse(f.read_text(), str(f)).body:
                if isinstance(node, ast.ClassDef):
                    where.setdefault(node.name, []).append(f"{f.relative_to(SRC)}:{node.lineno}")
    twice = {name: places for name, places in where.items() if len(places) > 1}
    assert not twice, "\n".join(f"{n}: {', '.join(p)}" for n, p in sorted(twice.items()))
