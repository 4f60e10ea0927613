"""
The compensation gate g_i(s_i): where an attribute module may act at all.

The paper asks that a module's compensation stay near zero where its attribute does not matter,
because that sparsity is what lets modules trained alone be cascaded. A penalty on ||a^c_i||^2
alone did not give it (docs/results.md, "Sparsity": the 0.2 point-mass obstacle module changed
the applied action by 0.45 of the action-range norm with the obstacle more than 0.4 m away), so
since 0.3 an attribute module's output is gated by a fixed function of its own minimal state:

    a_i = clip(a_{i-1}) + w_i * g_i(s_i) * a^c_i,    g_i in [0, 1]

``g_i`` ramps linearly from 0 at ``off`` to 1 at ``on`` (ModuleSpec.gate = (off, on)) in the
attribute's activity variable, read from the named S_i columns:

=============  ==============================================================================
kind           activity variable (g = 0 beyond ``off``, 1 from ``on``)
=============  ==============================================================================
obstacle       ``obstacle_clearance``, the least robot-to-obstacle gap (m)
door           ``door_clearance`` (m), with (off, on) while the panel is closed or closes
               within ``DOOR_CLOSING_S``; while it stays open, (wall_off, wall_on): a
               robot about to touch a wall, and with (plane_off, plane_on, margin) a robot
               near the wall's plane (``|door_dx|``) whose end effector is not lined up
               with the doorway (within ``margin`` of an edge or outside it): gate =
               (off, on, wall_off, wall_on[, plane_off, plane_on, margin[, horizon]]);
               with a horizon (s), lined up where the robot will cross the plane at its
               velocity (point mass)
speed_limit    ``v_max / limit`` (the robot near or above the limit)
force          none: a constant disturbance matters everywhere (g = 1)
=============  ==============================================================================

The gate is part of the policy, not of the learning rule: PPO still samples a^c_i from the
module's Gaussian, and the environment sees g_i a^c_i (the applied action is a deterministic
function of the sample, so the likelihood ratio is unchanged). A spec without a gate (every
module trained before 0.3) has g = 1.
"""

from typing import Sequence

from can_policy.model.spec import GATE_COLUMNS, missing_gate_columns, ModuleSpec
import numpy as np

DOOR_CLOSING_S = 1.0
"""An open door that closes within this many seconds counts as active, s."""

DOOR_ALIGN_RAMP = 0.02
"""Width of the ramp from lined up with the doorway to not, m."""


__all__ = ['DEFAULT_GATES', 'DOOR_CLOSING_S', 'GATE_COLUMNS', 'default_gate', 'gate_values',
           'progress_potential', 'shaping_potential']

DEFAULT_GATES = {
    'obstacle': (0.45, 0.1),
    # While the door stays open the robot passing the doorway's middle is 0.1 m from both
    # walls: (0.05, 0.015) leaves it alone there (a first wall gate of (0.1, 0.03) moved the
    # applied action by a median 0.18 of the range in those steps).
    # A robot heading for the wall beside an open doorway needs to steer before it is 5 cm
    # from it: (0.3, 0.1, 0.05) gates in a robot within 0.3 m of the wall's plane that is not
    # lined up with the doorway, and leaves one passing through it alone.
    'door': (0.5, 0.15, 0.05, 0.015, 0.3, 0.1, 0.05),
    'speed_limit': (0.8, 0.95),
}
"""(off, on) of each gated kind, as the trainer builds new modules (TrainConfig.gate)."""


def _ramp(x: np.ndarray, off, on) -> np.ndarray:
    """Return clip((x - off) / (on - off), 0, 1): 0 at ``off``, 1 at ``on`` (either order)."""
    return np.clip((x - off) / (on - off), 0.0, 1.0)


def _column(fields: Sequence[str], state: np.ndarray, name: str) -> np.ndarray:
    return state[..., list(fields).index(name)]


def closest_approach(fields: Sequence[str], state: np.ndarray, horizon: float
                     ) -> tuple[np.ndarray, np.ndarray]:
    """
    Return (offset (..., 2), contact distance (...,)) at the closest approach within ``horizon``.

    p = obstacle centre - robot, w = obstacle velocity - robot velocity; the offset is p + w s
    at the s in [0, horizon] that makes it shortest, at constant velocities, and the contact
    distance is |p| - clearance (the gap is |offset| minus it).
    """
    p = np.stack([_column(fields, state, 'obstacle_dx'), _column(fields, state, 'obstacle_dy')],
                 axis=-1)
    w = np.stack([_column(fields, state, 'obstacle_vx') - _column(fields, state, 'root_x_vel'),
                  _column(fields, state, 'obstacle_vy') - _column(fields, state, 'root_y_vel')],
                 axis=-1)
    ww = (w * w).sum(-1)
    s = np.clip(-(p * w).sum(-1) / np.where(ww > 0.0, ww, 1.0), 0.0, horizon)
    contact = np.linalg.norm(p, axis=-1) - _column(fields, state, 'obstacle_clearance')
    return p + w * s[..., None], contact


def predicted_clearance(fields: Sequence[str], state: np.ndarray, horizon: float) -> np.ndarray:
    """Return the least clearance over the next ``horizon`` s at constant velocities (...,)."""
    offset, contact = closest_approach(fields, state, horizon)
    return np.linalg.norm(offset, axis=-1) - contact


def crossing_time(fields: Sequence[str], state: np.ndarray, horizon: float) -> np.ndarray:
    """
    Return when the robot reaches the door's wall plane at its x velocity, capped at horizon.

    0 for a robot that does not move toward the plane (``door_dx`` = wall - robot).
    """
    dx = _column(fields, state, 'door_dx')
    vx = _column(fields, state, 'root_x_vel')
    toward = dx * vx > 0.0
    return np.where(toward, np.minimum(dx / np.where(toward, vx, 1.0), horizon), 0.0)


def gate_values(spec: ModuleSpec, state: np.ndarray) -> np.ndarray:
    """
    Return g_i (...,) for raw S_i ``state`` (..., len(spec.state_fields)).

    Ones for an ungated module (no ``spec.gate``, the base, force).
    """
    state = np.asarray(state)
    if not spec.gate:
        return np.ones(state.shape[:-1], dtype=state.dtype)
    off, on = spec.gate[:2]
    fields = spec.state_fields
    if spec.kind == 'obstacle':
        clearance = _column(fields, state, 'obstacle_clearance')
        if len(spec.gate) == 3:
            clearance = np.minimum(clearance, predicted_clearance(fields, state, spec.gate[2]))
        g = _ramp(clearance, off, on)
    elif spec.kind == 'door':
        clearance = _column(fields, state, 'door_clearance')
        closing = ((_column(fields, state, 'door_open') < 0.5)
                   | (_column(fields, state, 'door_time_to_change') <= DOOR_CLOSING_S))
        # A 2-value door gate is the first 0.3 form, trained with the wall gate (0.1, 0.03).
        g_open = _ramp(clearance, *(spec.gate[2:4] if len(spec.gate) > 2 else (0.1, 0.03)))
        if len(spec.gate) >= 7:
            # Near the wall's plane and not lined up with the doorway: steer into it.
            plane_off, plane_on, margin = spec.gate[4:7]
            low = _column(fields, state, 'door_low_dy')
            high = _column(fields, state, 'door_high_dy')
            if len(spec.gate) == 8:
                # Lined up where the robot will cross the plane at its velocity, within the
                # horizon (not where it is now: a robot heading across the doorway at an
                # angle is lined up now and hits an edge when it gets there).
                shift = _column(fields, state, 'root_y_vel') * crossing_time(fields, state,
                                                                             spec.gate[7])
                low, high = low - shift, high - shift
            outside = np.maximum(low + margin, margin - high)
            g_open = np.maximum(g_open, _ramp(np.abs(_column(fields, state, 'door_dx')),
                                              plane_off, plane_on)
                                * _ramp(outside, -DOOR_ALIGN_RAMP, 0.0))
        g = np.where(closing, _ramp(clearance, off, on), g_open)
    elif spec.kind == 'speed_limit':
        limit = _column(fields, state, 'limit')
        ratio = _column(fields, state, 'v_max') / np.maximum(limit, 1e-6)
        g = _ramp(ratio, off, on)
    else:
        raise ValueError(f'module {spec.name!r}: kind {spec.kind!r} has no gate')
    return g.astype(state.dtype, copy=False)


SHAPING_MARGIN = {'obstacle': 0.2, 'door': 0.2, 'speed_limit': 0.15}
"""Where the shaping potential starts: clearance (m) or 1 - v_max / limit."""


def shaping_potential(spec: ModuleSpec, state: np.ndarray) -> np.ndarray:
    """
    Return Phi(s_i) <= 0 (...,), the potential of the trainer's shaping term (ungated: 0).

    Phi falls linearly from 0 at ``SHAPING_MARGIN`` to -1 at contact (obstacle; the door's
    blocking boxes while the panel is closed or closing) or at the limit (speed), and on
    below. The trainer adds kappa (gamma Phi(s') - Phi(s)) to the reward
    (TrainConfig.shaping): potential-based shaping (Ng, Harada, Russell 1999) leaves the
    optimal policy unchanged, and tells the module it is getting close before it touches.
    """
    state = np.asarray(state)
    fields = spec.state_fields
    if not spec.gate:
        return np.zeros(state.shape[:-1], dtype=state.dtype)
    margin = SHAPING_MARGIN[spec.kind]
    if spec.kind == 'obstacle':
        closeness = 1.0 - _column(fields, state, 'obstacle_clearance') / margin
    elif spec.kind == 'door':
        closing = ((_column(fields, state, 'door_open') < 0.5)
                   | (_column(fields, state, 'door_time_to_change') <= DOOR_CLOSING_S))
        closeness = np.where(closing,
                             1.0 - _column(fields, state, 'door_clearance') / margin, 0.0)
    else:
        ratio = _column(fields, state, 'v_max') / np.maximum(
            _column(fields, state, 'limit'), 1e-6)
        closeness = (ratio - (1.0 - margin)) / margin
    return -np.maximum(closeness, 0.0).astype(state.dtype, copy=False)


def near_miss(spec: ModuleSpec, state: np.ndarray, margin: float) -> np.ndarray:
    """
    Return where the module's attribute is within ``margin`` of a violation (..., bool).

    Obstacle: ``obstacle_clearance`` < margin (m); door: ``door_clearance`` < margin while the
    panel is closed or closes within DOOR_CLOSING_S; speed limit: ``v_max`` > (1 - margin)
    ``limit`` (margin a fraction of L(t): the limits differ between robots); force: never.
    The trainer adds its violation penalty there (TrainConfig.violation_margin).
    """
    state = np.asarray(state)
    fields = spec.state_fields
    if spec.kind == 'obstacle':
        return _column(fields, state, 'obstacle_clearance') < margin
    if spec.kind == 'door':
        closing = ((_column(fields, state, 'door_open') < 0.5)
                   | (_column(fields, state, 'door_time_to_change') <= DOOR_CLOSING_S))
        return closing & (_column(fields, state, 'door_clearance') < margin)
    if spec.kind == 'speed_limit':
        return _column(fields, state, 'v_max') > (1.0 - margin) * _column(fields, state, 'limit')
    return np.zeros(state.shape[:-1], dtype=bool)


def progress_potential(spec: ModuleSpec, state: np.ndarray, reach_fields: Sequence[str],
                       reach_state: np.ndarray) -> np.ndarray:
    """
    Return Phi_p(s) = -(the end effector's route length to the target), m (...,).

    The route is the straight line, but through the doorway's centre while a door's wall lies
    between the end effector and the target (``door_dx`` and the target on its far side):
    |c| + |t - c| with c the doorway centre and t the target, both relative to the end
    effector (``reach_state``: the base's S_0, which alone holds the target). The trainer
    adds kappa_p (gamma Phi_p(s') - Phi_p(s)) (TrainConfig.progress_shaping): potential-based,
    so the optimal policy is unchanged (Ng, Harada, Russell 1999), and it pays for progress
    toward the target at every step, where the paper's +1 comes only at the end: a module
    that holds the robot before a wall or behind an obstacle sees what waiting costs.
    """
    state = np.asarray(state)
    reach_state = np.asarray(reach_state)
    tx = _column(reach_fields, reach_state, 'target_dx')
    ty = _column(reach_fields, reach_state, 'target_dy')
    route = np.hypot(tx, ty)
    if spec.kind == 'door':
        fields = spec.state_fields
        cx = _column(fields, state, 'door_dx')
        cy = 0.5 * (_column(fields, state, 'door_low_dy') + _column(fields, state, 'door_high_dy'))
        between = np.sign(cx) == np.sign(tx - cx)
        route = np.where(between, np.hypot(cx, cy) + np.hypot(tx - cx, ty - cy), route)
    return -route.astype(state.dtype, copy=False)


INACTIVE = {'obstacle_clearance': 0.3, 'door_time_to_change': 1.0, 'speed_fraction': 0.8}
"""Where an attribute does not matter, for the sparsity measure (issue 12): obstacle
clearance above 0.3 m, the door open and not closing within 1 s, speed more than 20 % under
the limit."""


def inactive_mask(kind: str, fields: Sequence[str], state: np.ndarray) -> np.ndarray:
    """
    Return (...,) bool: where an attribute of ``kind`` does not matter (``INACTIVE``).

    Read from S_i columns ``fields``; all False for a kind that always matters (force).
    """
    state = np.asarray(state)
    if kind == 'obstacle':
        return _column(fields, state, 'obstacle_clearance') > INACTIVE['obstacle_clearance']
    if kind == 'door':
        return ((_column(fields, state, 'door_open') > 0.5)
                & (_column(fields, state, 'door_time_to_change')
                   > INACTIVE['door_time_to_change']))
    if kind == 'speed_limit':
        return (_column(fields, state, 'v_max')
                < INACTIVE['speed_fraction'] * _column(fields, state, 'limit'))
    return np.zeros(state.shape[:-1], bool)


def default_gate(kind: str, fields: Sequence[str],
                 override: Sequence[float] = ()) -> tuple[float, ...]:
    """
    Return the gate a new module of ``kind`` reading ``fields`` is built with.

    ``override`` (TrainConfig.gate_range) replaces the kind's default (off, on). () for an
    ungated kind (force), or when ``fields`` lack the gate's columns (a custom env).
    """
    gate = tuple(float(v) for v in override) or tuple(DEFAULT_GATES.get(kind, ()))
    lookahead = (kind == 'obstacle' and len(gate) == 3) or (kind == 'door' and len(gate) == 8)
    if kind not in DEFAULT_GATES or missing_gate_columns(kind, fields, lookahead):
        return ()
    return gate
