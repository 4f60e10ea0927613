# State of the automated door attribute at one control step.
#
# The door is a wall along the line x = wall_x with a doorway spanning y in
# [opening_low, opening_high]. A door panel closes the doorway except during the open time
# slots of a periodic schedule: the door is open while
#   (sim_time - phase) mod period < open_duration
# Touching the wall or the closed panel costs -0.01 per step.
#
# Units: metres, seconds. Invariants: opening_low < opening_high; 0 < open_duration < period;
# 0 < time_to_change <= period.
#
# Stamps: header.stamp is the time of step k and equal in every message of step k (states,
# actions, reward), so exact-time pairing by header.stamp and pairing by (episode, step)
# agree: the simulated clock that sim_node publishes on /clock when the graph runs with
# use_sim_time:=true, else the wall time at which sim_node published the step's state.
# stamp_ns stays the wall-clock time of publication (latency in either mode).
#
# Frame 'world': MuJoCo's world frame, x and y span the plane the robot moves in, z up, m.

std_msgs/Header header      # stamp: the step's time (see above); frame_id 'world'
string instance             # attribute instance name, e.g. 'door_0'
uint32 episode              # as RobotState.episode
uint64 step                 # as RobotState.step: pairs this message with that step
int64 stamp_ns              # wall-clock time of publication, ns since the Unix epoch

float64 wall_x              # x of the wall's centre line, m
float64 thickness           # wall and panel thickness along x, m
float64 opening_low         # lower y edge of the doorway, m
float64 opening_high        # upper y edge of the doorway, m
bool open                   # true while the doorway is open at this step
float64 time_to_change      # simulated time until the door next opens or closes, s
float64 period              # schedule period, s
float64 open_duration       # open time per period, s
float64 phase               # schedule offset, s
bool in_contact             # true when the robot touches the wall or the closed panel
