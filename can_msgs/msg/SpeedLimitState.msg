# State of the time-varying speed limit attribute at one control step.
#
# The limit L(t) bounds the largest joint speed v_max = max_j |qdot_j| (for the articulated
# robot over the four hinges and the base slide; for the point mass its two slide joints).
# The step's reward term is -0.3 * max(v_max - L(t), 0).
#
# Units: m/s or rad/s, as the joints they bound. Invariants: limit > 0; finite.

string instance             # attribute instance name, e.g. 'speed_limit_0'
uint32 episode              # as RobotState.episode
uint64 step                 # as RobotState.step: pairs this message with that step
int64 stamp_ns              # wall-clock time of publication, ns since the Unix epoch

float64 limit               # L(t) at this step
float64 v_max               # the largest joint speed at this step
