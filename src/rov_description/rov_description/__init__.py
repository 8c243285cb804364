"""Vehicle model data (vehicles/*.yaml) and model math (the paper's eqs. 1-7)."""
from .vehicle import Vehicle, VehicleError, load_vehicle, shipped_vehicles  # noqa: F401
from .model import VehicleModel  # noqa: F401
