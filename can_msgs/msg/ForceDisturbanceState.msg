# State of the constant force disturbance attribute at one control step.
#
# A constant generalized force acts on one joint for the whole episode. It has no reward term:
# it only changes the dynamics.
#
# Units: N on slide joints, N*m on hinges. Invariants: joint_index < number of joints; finite.
#
# Stamps: header.stamp is the time of step k and equal in every message of step k (states,
# actions, reward), so exact-time pairing by header.stamp and pairing by (episode, step)
# agree: the simulated clock that sim_node publishes on /clock when the graph runs with
# use_sim_time:=true, else the wall time at which sim_node published the step's state.
# stamp_ns stays the wall-clock time of publication (latency in either mode).

std_msgs/Header header      # stamp: the step's time (see above); frame_id '' (not spatial)
string instance             # attribute instance name, e.g. 'force_0'
uint32 episode              # as RobotState.episode
uint64 step                 # as RobotState.step: pairs this message with that step
int64 stamp_ns              # wall-clock time of publication, ns since the Unix epoch

string joint                # name of the joint the force acts on (see RobotState.joint_names)
uint32 joint_index          # index of that joint in the robot's action vector
float64 force               # generalized force, N or N*m
