"""Controller plugins, found by name through the entry-point group
``rov_control.controllers`` (declared in setup.py; another package adds a
controller by declaring an entry point in the same group).

    cls = load_controller("ptnftsmc")
    ctrl = cls(VehicleModel(load_vehicle()), default_params("ptnftsmc"))
"""
from __future__ import annotations

from functools import lru_cache
from importlib import metadata, resources

import yaml

from .base import (ControlOutput, Controller, ControllerConfigError, Measurement,  # noqa: F401
                   Param, Reference)

GROUP = "rov_control.controllers"
DEFAULTS_FILE = "controllers.yaml"


class UnknownControllerError(LookupError):
    """No controller plugin of that name is installed (message lists the available ones)."""


def _entry_points():
    return {ep.name: ep for ep in metadata.entry_points(group=GROUP)}


def available_controllers() -> list[str]:
    """Names of the installed controller plugins."""
    return sorted(_entry_points())


def load_controller(name: str) -> type[Controller]:
    """The controller class registered under ``name``; unknown name ->
    UnknownControllerError (a LookupError) listing the available ones."""
    eps = _entry_points()
    if name not in eps:
        raise UnknownControllerError(f"controller {name!r} is not installed "
                       f"(available: {', '.join(sorted(eps)) or 'none'})")
    cls = eps[name].load()
    if not (isinstance(cls, type) and issubclass(cls, Controller)):
        raise TypeError(f"entry point {name!r} ({eps[name].value}) is not a Controller subclass")
    return cls


@lru_cache(maxsize=1)
def _defaults_file() -> dict:
    text = (resources.files("rov_control") / "config" / DEFAULTS_FILE).read_text()
    data = yaml.safe_load(text) or {}
    if not isinstance(data, dict):
        raise ValueError(f"{DEFAULTS_FILE}: top level must be a mapping")
    return data


def default_params(name: str) -> dict:
    """The shipped default gains of controller ``name`` (config/controllers.yaml,
    a ROS params file: ``<name>: {ros__parameters: {...}}``); {} if the file
    has no block for it (e.g. a plugin from another package)."""
    block = _defaults_file().get(name) or {}
    return dict(block.get("ros__parameters") or {})
