"""Sliding-mode controller plugins (PTNFTSMC, NFTSMC, FTSMC, PTSMC), reference
trajectories and the measurement pre-processing, as pure Python; the ROS 2
nodes (controller_node, trajectory_node) only wire them."""
from .controllers import available_controllers, default_params, load_controller  # noqa: F401
from .controllers.base import (ControlOutput, Controller, ControllerConfigError,  # noqa: F401
                               Measurement, Param, Reference)
from .measurement import AttitudeUnwrapper, measurement_from_state  # noqa: F401
from .reference import Trajectory, make_trajectory  # noqa: F401
