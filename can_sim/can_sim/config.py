"""
Frozen configuration of the CAN simulator core (one dataclass per concern).

Physics constants that belong to the robot (masses, damping, actuator limits, geometry) live in
the MJCF files under ``can_sim/models``; the dataclasses here hold what a run may tune: time
discretisation, episode length, the target zone and every sampling range of the random level.

Random level ``l`` in [0, 1] (the curriculum knob): every randomised initial quantity ``x``
(robot joint positions and velocities, the target, and every attribute parameter) is drawn as::

    x = x_nominal + l * (u - x_nominal),   u ~ Uniform(x_low, x_high)

so ``l = 0`` gives the fixed nominal episode, ``l = 1`` the whole sampling range, and the spread
of ``x`` around the nominal value grows linearly (monotonically) with ``l``. A discrete choice
(the joint a force disturbance acts on) is the nominal one with probability ``1 - l`` and a
uniformly drawn one with probability ``l``.

Units: metres, seconds, radians, newtons (N*m on hinges).
"""

import dataclasses


Pair = tuple[float, float]


@dataclasses.dataclass(frozen=True)
class ObstacleConfig:
    """
    Moving circular obstacle: centre(t) = c0 + A sin(2 pi t / T + phi) n.

    c0 = p + d n, p the point at a fraction ``s`` of the segment from the robot's initial end
    effector to the target, n the unit normal of that segment; the obstacle sweeps along n,
    across the straight path. The lateral offset d is ``offset_nominal`` (alternating sides
    for instance k = 0, 1, ...) at level 0 and shrinks linearly to 0 at level 1, and the
    amplitude is 0 at level 0: the random level orders the obstacle's difficulty, from a still
    obstacle beside the path (inactive: the base module alone succeeds) to the whole sampling
    range (it sweeps across the path), which is what the curriculum (the paper's Algorithm 1)
    needs. At level 1 the distribution does not depend on the nominal values. Instance k of n
    has nominal s = (k + 1) / (n + 1) and phase pi / 2 + k * pi / n.
    """

    penalty: float = 0.3
    """Reward -penalty per control step while touching (the paper's -0.3)."""
    radius_nominal: float = 0.1
    """Obstacle radius at random level 0, m."""
    radius_range: Pair = (0.08, 0.14)
    """Radius sampling range, m."""
    path_fraction_range: Pair = (0.25, 0.75)
    """Range of s, the position of c0 along the start-to-target segment."""
    offset_nominal: float = 0.45
    """Lateral offset d of c0 from the path at level 0 (d = offset_nominal * (1 - level)), m."""
    amplitude_nominal: float = 0.0
    """Oscillation amplitude A at level 0, m."""
    amplitude_range: Pair = (0.0, 0.35)
    """Range of A, m."""
    period_nominal: float = 2.0
    """Oscillation period T at level 0, s."""
    period_range: Pair = (1.5, 3.0)
    """Range of T, s."""
    start_window: float = 0.2
    """Feasibility: a robot that stands still is not touched during the first start_window s."""
    start_margin: float = 0.02
    """Feasibility: least robot-to-obstacle gap during that window, m."""
    target_margin: float = 0.02
    """Feasibility: at some time the obstacle leaves a point of the target zone free by this, m."""


@dataclasses.dataclass(frozen=True)
class DoorConfig:
    """
    Wall along x = wall_x with a doorway [opening_low, opening_high] and a timed panel.

    The panel closes the doorway except while ``(t - phase) mod period < open_duration``.
    As in the paper the door is closed at first and opens in time slots: ``phase`` is the time
    of the first opening, a fraction (``first_open_*``) of the closed duration
    ``(1 - open_fraction) * period``, so the panel is closed on [0, phase) and open on
    [phase + k period, phase + k period + open_duration). The wall is put between the robot's
    initial footprint and the target (a fraction of the free gap, at least ``clearance`` from
    the robot), and the doorway is centred where the straight start-to-target line crosses the
    wall, plus a random offset.
    """

    penalty: float = 0.01
    """Reward -penalty per control step while touching the wall or the closed panel."""
    thickness: float = 0.05
    """Wall and panel thickness along x, m."""
    opening_width: float = 0.3
    """Doorway width along y, m (fixed: the panel is one MuJoCo box)."""
    clearance: float = 0.04
    """Least free distance between the robot's initial footprint and the wall, m."""
    gap_fraction_range: Pair = (0.2, 0.8)
    """Where the wall sits in the free gap between robot and target (nominal 0.5)."""
    offset_range: Pair = (-0.3, 0.3)
    """Doorway centre offset from the straight-line crossing, m (nominal 0)."""
    center_bounds: Pair = (-0.75, 0.75)
    """The doorway centre is clipped into this y range, m."""
    period_nominal: float = 2.0
    """Schedule period at level 0, s."""
    period_range: Pair = (1.5, 3.0)
    """Range of the period, s."""
    open_fraction: float = 0.5
    """open_duration = open_fraction * period."""
    first_open_nominal: float = 0.5
    """First opening at level 0, as a fraction of the closed duration."""
    first_open_range: Pair = (0.2, 1.0)
    """Range of the first opening, as a fraction of the closed duration (> 0: closed at t=0)."""
    reach_speed: float = 2.0
    """Feasibility bound: the end effector never moves faster than this, m/s."""
    contact_tolerance: float = 0.002
    """The robot touches the door when its distance to a blocking box is at most this, m."""


@dataclasses.dataclass(frozen=True)
class SpeedLimitConfig:
    """
    Time-varying speed limit L(t) = mid + amplitude * sin(2 pi t / T + phi).

    Reward per step: -coefficient * max(v_max - L(t), 0), v_max = max_j |qdot_j|.
    """

    coefficient: float = 0.3
    """The paper's 0.3."""
    mid: float = 0.6
    """Mean of L(t), m/s or rad/s."""
    amplitude: float = 0.3
    """Amplitude of L(t); must stay below ``mid`` so that L(t) > 0."""
    period_nominal: float = 3.0
    """Period T at level 0, s."""
    period_range: Pair = (2.0, 4.0)
    """Range of T, s (phi is drawn from [0, 2 pi), nominal 0)."""
    start_fraction: float = 0.9
    """Feasibility: the initial v_max is at most start_fraction * L(0)."""


@dataclasses.dataclass(frozen=True)
class ForceConfig:
    """Constant generalized force on one joint (indexed as the action vector); no reward."""

    force_max: tuple[float, ...] = (0.5, 0.5)
    """Largest |force| per action index, N or N*m."""
    nominal_index: int = 0
    """Joint (action index) at random level 0."""
    nominal_fraction: float = 0.6
    """Force at level 0 is nominal_fraction * force_max[index]; its range is [-max, max]."""


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """
    Everything :func:`can_sim.make_env` needs beyond the task string.

    Robot state vectors below are in RobotState order: the robot's joints (``joint_names``),
    then, for the articulated robot, the base slide.
    """

    timestep: float = 0.02
    """MuJoCo physics timestep, s."""
    substeps: int = 1
    """Physics steps per control step (control period = timestep * substeps)."""
    episode_steps: int = 150
    """Time limit in control steps; reaching it truncates the episode."""
    target_radius: float = 0.1
    """Radius of the target zone, m (reach succeeds when the end effector is inside)."""
    min_start_distance: float = 0.15
    """Initial end effector and target are at least this far apart, m (resampled otherwise)."""
    qpos_nominal: tuple[float, ...] = (-0.1, 0.0)
    """Initial joint positions at level 0."""
    qpos_low: tuple[float, ...] = (-0.9, -0.9)
    """Lower bound of the initial joint positions at level 1."""
    qpos_high: tuple[float, ...] = (0.9, 0.9)
    """Upper bound of the initial joint positions at level 1."""
    qvel_max: tuple[float, ...] = (0.5, 0.5)
    """Initial joint velocities are drawn from [-qvel_max, qvel_max] (nominal 0)."""
    target_nominal: Pair = (0.1, 0.0)
    """Target centre at level 0, m."""
    target_low: Pair = (-0.8, -0.8)
    """Lower corner of the target sampling box, m."""
    target_high: Pair = (0.8, 0.8)
    """Upper corner of the target sampling box, m."""
    obstacle: ObstacleConfig = ObstacleConfig()
    """Obstacle attribute settings."""
    door: DoorConfig = DoorConfig()
    """Door attribute settings."""
    speed_limit: SpeedLimitConfig = SpeedLimitConfig()
    """Speed limit attribute settings."""
    force: ForceConfig = ForceConfig()
    """Force disturbance attribute settings."""

    @property
    def control_dt(self) -> float:
        """Control period, s."""
        return self.timestep * self.substeps


POINT_MASS_CONFIG = EnvConfig()
"""Defaults of the point mass (150 steps of 0.02 s = 3 s episodes)."""

ARTICULATED_CONFIG = EnvConfig(
    timestep=0.005,
    substeps=4,
    episode_steps=200,
    target_radius=0.08,
    min_start_distance=0.15,
    # joint_1 .. joint_4 (rad), base_slide (m)
    qpos_nominal=(0.3, 0.5, 0.5, 0.4, 0.0),
    qpos_low=(-1.3, -2.2, -2.2, -2.2, -0.8),
    qpos_high=(1.3, 2.2, 2.2, 2.2, 0.8),
    qvel_max=(0.5, 0.5, 0.5, 0.5, 0.2),
    target_nominal=(-0.55, 0.55),
    target_low=(-1.1, 0.25),
    target_high=(1.1, 0.9),
    door=DoorConfig(thickness=0.04, opening_width=0.3, center_bounds=(0.3, 0.85),
                    reach_speed=3.0),
    speed_limit=SpeedLimitConfig(mid=1.2, amplitude=0.5),
    force=ForceConfig(force_max=(0.3, 0.2, 0.1, 0.05, 0.4)),
)
"""Defaults of the articulated robot (200 steps of 0.02 s = 4 s episodes)."""


def default_config(robot: str) -> EnvConfig:
    """Return the default :class:`EnvConfig` of ``robot`` ('point_mass' or 'articulated')."""
    if robot == 'point_mass':
        return POINT_MASS_CONFIG
    if robot == 'articulated':
        return ARTICULATED_CONFIG
    raise ValueError(f"unknown robot {robot!r}: expected 'point_mass' or 'articulated'")
