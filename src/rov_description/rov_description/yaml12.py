"""YAML 1.2 (core schema), not PyYAML's YAML 1.1, with duplicate keys refused.

The difference that matters here: an exponent without its sign (``1.5e3``,
``1e3``, ``1.0e7``) is a float in YAML 1.2, a string to PyYAML; rcl reads
``-p a:=[1.5e3, 0.0]`` as a double array (checked with rclpy). Used by the
experiment files (rov_bringup.experiment.spec) and sim_node's start-up check of
``-p NAME:=VALUE`` (rov_sim.sim_node). ``resolve_file``: a YAML file named
by a path or by a shipped name (vehicles, experiments, suites)."""
from __future__ import annotations

import re
from pathlib import Path

import yaml

class DuplicateKeyError(yaml.YAMLError):
    def __init__(self, key, line, first):
        super().__init__(f"duplicate key {key!r}")
        self.key, self.line, self.first = key, line, first


class Loader(yaml.SafeLoader):
    """``yaml.SafeLoader`` (no Python tags) with the YAML 1.2 core schema's
    implicit types instead of YAML 1.1's, and duplicate keys refused."""

    def construct_mapping(self, node, deep=False):
        seen = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                first = seen.get(key)
            except TypeError:  # an unhashable key: yaml's own error follows
                continue
            if first is not None:
                raise DuplicateKeyError(key, key_node.start_mark.line + 1, first)
            seen[key] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep)


def _construct_int(loader, node):
    v = loader.construct_scalar(node)
    if v.startswith("0o"):
        return int(v[2:], 8)
    if v.startswith("0x"):
        return int(v[2:], 16)
    return int(v)


# YAML 1.2 core schema (yaml.org/spec/1.2.2, 10.3.2): null, bool, int, float only
# (1.1's yes/no/on/off booleans, sexagesimal 1:30, 0-prefixed octal, 1_000 and
# timestamps are plain strings); `<<` merge keys kept.
Loader.yaml_implicit_resolvers = {
    k: [(tag, rx) for tag, rx in v if tag == "tag:yaml.org,2002:merge"]
    for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()}
Loader.add_implicit_resolver("tag:yaml.org,2002:null", re.compile(r"^(?:~|null|Null|NULL|)$"),
                             ["~", "n", "N", ""])
Loader.add_implicit_resolver("tag:yaml.org,2002:bool",
                             re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$"), list("tTfF"))
Loader.add_implicit_resolver("tag:yaml.org,2002:int",
                             re.compile(r"^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$"),
                             list("-+0123456789"))
Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
               r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$"), list("-+.0123456789"))
Loader.add_constructor("tag:yaml.org,2002:int", _construct_int)


#: the deepest nesting of lists and mappings a document may have (an experiment
#: needs 4; 10,000 made PyYAML's recursive composer raise RecursionError)
MAX_DEPTH = 64


class TooDeepError(yaml.YAMLError):
    """A document nested deeper than MAX_DEPTH."""


def parse_yaml(text: str):
    """YAML text -> value (the 1.2 core schema; yaml.YAMLError if it is not YAML,
    TooDeepError if it nests lists or mappings deeper than MAX_DEPTH)."""
    try:
        value = yaml.load(text, Loader=Loader)  # noqa: S506 - a SafeLoader subclass
    except RecursionError:
        raise TooDeepError(f"nested deeper than {MAX_DEPTH} levels of lists or mappings") \
            from None
    stack = [(value, 1)]
    while stack:   # iterative: the check itself must not recurse
        v, depth = stack.pop()
        if isinstance(v, (list, dict)):
            if depth > MAX_DEPTH:
                raise TooDeepError(f"nested deeper than {MAX_DEPTH} levels of lists or "
                                   f"mappings")
            stack.extend((x, depth + 1) for x in (v.values() if isinstance(v, dict) else v))
    return value


def resolve_file(name_or_path, shipped_dir, kind: str, shipped: list, error=ValueError,
                 prefix: str = "") -> Path:
    """A YAML file given as a path (``*.yaml``, ``*.yml`` or any existing path)
    or as the name of a shipped ``kind`` (``shipped_dir/<prefix><name>.yaml``);
    ``error`` with one line otherwise: the path is a folder, is not found, or
    the name is not shipped (the shipped names listed). The one rule for
    vehicle, experiment and suite files (tests/test_vehicle.py,
    tests/test_experiment.py). ``shipped``: the names, or a function giving
    them, called only for that message (listing the folder costs a directory
    read each time a name is resolved)."""
    p = Path(str(name_or_path))
    if p.suffix in (".yaml", ".yml") or p.exists():
        if p.is_dir():
            raise error(f"{p}: is a folder, not a YAML file")
        if not p.is_file():
            raise error(f"{p}: file not found")
        return p
    cand = shipped_dir / f"{prefix}{name_or_path}.yaml"
    if not cand.is_file():
        names = shipped() if callable(shipped) else shipped
        raise error(f"{kind} {name_or_path!r}: not a file and not a shipped {kind} "
                    f"(shipped: {', '.join(names)})")
    return Path(str(cand))
