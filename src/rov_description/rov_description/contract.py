"""The run contract, in one place: topics, their types and QoS, frame ids, the
DOF and controller-state names (docs/architecture.md, docs/interfaces.md).

Everything that publishes, subscribes, records, replays or analyses a run
takes these names from here: the three nodes, the recorder and the graph
launcher, the batch engine and the analysis. Pure data, no rclpy (the nodes
turn ``QOS`` into an rclpy profile with ``ros_params.topic_qos``), so the
batch engine and ``rov-analyze`` import it without a ROS runtime. Here because
rov_description is the one package every other one depends on.
"""
from __future__ import annotations

# ---- degrees of freedom -------------------------------------------------------------
#: eta = [x y z phi theta psi] (NED, ZYX Euler), nu and tau in the same order
DOFS = ("x", "y", "z", "roll", "pitch", "yaw")
POS_DOFS = DOFS[:3]
ATT_DOFS = DOFS[3:]

# ---- topics ---------------------------------------------------------------------------
CLOCK = "/clock"
ODOM = "/rov/odom"
REFERENCE = "/rov/reference"
CMD_WRENCH = "/rov/cmd_wrench"
CONTROLLER_STATE = "/rov/controller/state"
#: real time only: the controller's arming state (std_msgs/Header: stamp = the
#: moment it was armed, the reference's t = 0; frame_id = "armed" | "disarmed"),
#: reliable, transient local, depth 1 (docs/interfaces.md, "Arming")
ARMED = "/rov/armed"

#: the topics of a run, in the order a step publishes them (the lockstep protocol),
#: with their ROS 2 types
TOPICS = {
    CLOCK: "rosgraph_msgs/msg/Clock",
    ODOM: "nav_msgs/msg/Odometry",
    REFERENCE: "trajectory_msgs/msg/JointTrajectory",
    CMD_WRENCH: "geometry_msgs/msg/WrenchStamped",
    CONTROLLER_STATE: "sensor_msgs/msg/JointState",
}

#: the topics of a real-time run (a vehicle driver publishes the odometry):
#: the run's topics without /clock, with the arming state
REALTIME_TOPICS = {**{t: ty for t, ty in TOPICS.items() if t != CLOCK},
                   ARMED: "std_msgs/msg/Header"}
#: what the simulator publishes besides odometry when it models the actuators
#: (actuators.kind box or thrusters): the wrench it integrated over each control
#: period, and per thruster the allocated force (position[]) and the realised
#: mean force (effort[], N; B effort = the applied wrench); stamped t_k for the
#: period [t_k, t_k+1)
APPLIED_WRENCH = "/rov/applied_wrench"
#: what the simulator publishes besides odometry when it models the sensing: the
#: plant's exact state at t_k (nav_msgs/Odometry, odom_ned / base_link_frd), so an
#: analysis measures the vehicle's error, not the sensor's noise
GROUND_TRUTH = "/rov/ground_truth"
THRUSTERS = "/rov/thrusters"
ACTUATOR_TOPICS = {
    APPLIED_WRENCH: "geometry_msgs/msg/WrenchStamped",
    THRUSTERS: "sensor_msgs/msg/JointState",
}


def run_topics(actuators_kind: str = "ideal", sensing: bool = False) -> dict:
    """The topics a run records: TOPICS, plus ACTUATOR_TOPICS with an actuator
    model (only what is published: thrusters only for kind 'thrusters'), plus
    GROUND_TRUTH with a sensing model."""
    out = dict(TOPICS)
    if sensing:
        out[GROUND_TRUTH] = TOPICS[ODOM]
    if actuators_kind != "ideal":
        out[APPLIED_WRENCH] = ACTUATOR_TOPICS[APPLIED_WRENCH]
    if actuators_kind == "thrusters":
        out[THRUSTERS] = ACTUATOR_TOPICS[THRUSTERS]
    return out


#: which node publishes which topics (the graph waits for them at start-up)
PUBLISHERS = {
    "sim_node": (CLOCK, ODOM),
    "trajectory_node": (REFERENCE,),
    "controller_node": (CMD_WRENCH, CONTROLLER_STATE),
}

# ---- QoS --------------------------------------------------------------------------------
#: history depth of every topic of the contract: ~5 s at 1 kHz, the window in
#: which a reliable subscriber that lost a sample still gets it resent
#: (docs/architecture.md says what was measured with smaller depths)
TOPIC_DEPTH = 5000

#: the QoS of every topic of the contract, as policy names (rclpy's and rosbag2's)
QOS = {"history": "keep_last", "depth": TOPIC_DEPTH, "reliability": "reliable",
       "durability": "volatile"}

# ---- frames -----------------------------------------------------------------------------
#: what the simulator publishes and the controller answers by default (Fossen)
WORLD_FRAME = "odom_ned"
BODY_FRAME = "base_link_frd"

# ---- /rov/controller/state ------------------------------------------------------------
#: per-DOF quantities of /rov/controller/state, in this order
STATE_QUANTITIES = ("e", "e_dot", "s", "reaching", "cv", "phase", "tau_raw")
#: name[i] of /rov/controller/state: '<quantity>.<dof>', then the scalars
STATE_SCALARS = ("saturated", "rejected")
STATE_NAMES = tuple(f"{q}.{d}" for q in STATE_QUANTITIES for d in DOFS) + STATE_SCALARS

#: opt-in per plugin: names a plugin appends to the row (its ``STATE_EXTRA``)
#: when the controller core is built with ``extra_state=True``; the paper's four
#: plugins append none, so their rows stay STATE_NAMES. robust_ptnftsmc's:
#: the T its error profile was planned with, the smallest feasible Tc at that
#: step, the time since planning (s), and the disturbance observer's estimate
#: d_hat (body wrench, N and N m, DOFS order)
PLAN_STATE_SCALARS = ("plan.tc", "plan.tc_min", "plan.t")
#: plan.tc_min where the plan found no Tc (tc_min inf; a state row is finite):
#: TC_MIN_ENVELOPE the reference alone, held, asks more than the thrust envelope
#: against the run's current and external wrench; TC_MIN_NO_START the reference is
#: holdable but no profile from the start fits within the plan's reserve at any T
TC_MIN_ENVELOPE, TC_MIN_NO_START = -1.0, -2.0
ROBUST_STATE_EXTRA = PLAN_STATE_SCALARS + tuple(f"d_hat.{d}" for d in DOFS)


def state_names(extra=()) -> tuple:
    """The names of a controller-state row: STATE_NAMES, then a plugin's extras."""
    extra = tuple(extra)
    clash = set(extra) & set(STATE_NAMES)
    if clash or len(set(extra)) != len(extra):
        raise ValueError(f"state extra names {list(extra)}: must be unique and not in "
                         f"STATE_NAMES")
    return STATE_NAMES + extra
