"""6-DOF ROV simulator: the true plant (plant.py) and the simulator node (sim_node.py)."""
