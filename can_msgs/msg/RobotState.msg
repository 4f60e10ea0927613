# State of the robot at one control step of the CAN simulator, published by sim_node.
#
# sim_node publishes one RobotState per control step k, after the physics reached step k and
# before the action for step k is applied. Every message of step k (attribute states, actions,
# step rewards) carries the same (episode, step) pair, so a subscriber pairs them exactly.
#
# Units: metres, radians, seconds; velocities per second.
#
# Invariants:
# - len(joint_names) == len(joint_positions) == len(joint_velocities)
# - point_mass: joint_names == ['root_x', 'root_y'] (two slide joints), base_* are 0
# - articulated: joint_names == ['joint_1', ..., 'joint_4'] (hinges, rad), base_position and
#   base_velocity are the base's slide along x
# - every float is finite
# - final == true only on the state after an episode's last step (step == last step + 1); it
#   is published (with its attribute states) so that logs hold s' of the last transition, the
#   state a time-limit truncation bootstraps from; modules do not answer it
#
# Stamps: header.stamp is the time of step k and equal in every message of step k (states,
# actions, reward), so exact-time pairing by header.stamp and pairing by (episode, step)
# agree: the simulated clock that sim_node publishes on /clock when the graph runs with
# use_sim_time:=true, else the wall time at which sim_node published the step's state.
# stamp_ns stays the wall-clock time of publication (latency in either mode).
#
# Frame 'world': MuJoCo's world frame, x and y span the plane the robot moves in, z up, m.

string ROBOT_POINT_MASS=point_mass      # 2-D force action [f_x, f_y]
string ROBOT_ARTICULATED=articulated    # 5-D action [tau_1, tau_2, tau_3, tau_4, f_base]

std_msgs/Header header      # stamp: the step's time (see above); frame_id 'world'
uint32 episode              # episode index since the simulator started, from 0
uint64 step                 # control step within the episode, from 0
int64 stamp_ns              # wall-clock time of publication, ns since the Unix epoch
float64 sim_time            # simulated time since the episode's reset, s

string robot                # one of the ROBOT_* constants
string[] joint_names          # one name per joint, in action order (see invariants)
float64[] joint_positions   # m for slide joints, rad for hinge joints
float64[] joint_velocities  # m/s or rad/s
float64 base_position       # articulated: base x along its rail, m; point_mass: 0
float64 base_velocity       # articulated: base speed along x, m/s; point_mass: 0
float64[2] end_effector     # world (x, y) of the tip (point_mass: the mass), m
float64[2] target           # world (x, y) of the target zone's centre, m
float64 target_radius       # radius of the target zone, m
bool final                  # the episode ended in this state: no action is expected for it
