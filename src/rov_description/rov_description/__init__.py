"""Vehicle model data (vehicles/*.yaml) and model math (the paper's eqs. 1-7).

``VehicleModel`` is loaded on first use (PEP 562): importing the package, its
vehicle files, frames, CDR or the run contract needs no numba.
"""
from .vehicle import Vehicle, VehicleError, load_vehicle, shipped_vehicles  # noqa: F401


def __getattr__(name):
    if name == "VehicleModel":
        from .model import VehicleModel

        return VehicleModel
    raise AttributeError(f"module 'rov_description' has no attribute {name!r}")
