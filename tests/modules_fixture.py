"""Checkpoints with random (untrained) weights, to test plumbing without training."""

import pathlib

from can_policy.model.modules import module_from_spec, save_module
from can_policy.model.spec import ModuleSpec, ROLE_ATTRIBUTE, ROLE_BASE, ROLE_MONOLITHIC
from can_sim.observations import state_fields
from can_sim.robots import robot_geometry
import torch


def random_module(folder: pathlib.Path, robot: str, kind: str, seed: int,
                  name: str = '') -> pathlib.Path:
    """Write a checkpoint of a module with non-trivial random weights; return its stem."""
    role = {'reach': ROLE_BASE, 'task': ROLE_MONOLITHIC}.get(kind, ROLE_ATTRIBUTE)
    geometry = robot_geometry(robot)
    # Attribute modules clip a_(i-1) to the actuator limits, as trained ones do since 0.2.
    limits = {} if role != ROLE_ATTRIBUTE else {'action_low': tuple(geometry.action_low),
                                                'action_high': tuple(geometry.action_high)}
    if role == ROLE_MONOLITHIC:  # kind 'task': a from-scratch policy on ROBOT:reach+obstacle
        sources = (('reach', 'reach'), ('obstacle_0', 'obstacle'))
        fields = tuple(f'{inst}/{f}' for inst, k in sources for f in state_fields(k, robot))
    else:
        fields = state_fields(kind, robot)
    spec = ModuleSpec(name=name or f'{robot}_{kind}_random', role=role, robot=robot, kind=kind,
                      state_fields=fields, action_dim=geometry.action_dim, **limits)
    torch.manual_seed(seed)
    module = module_from_spec(spec)
    with torch.no_grad():
        for param in module.parameters():
            param.add_(0.3 * torch.randn_like(param))
        if spec.is_attribute:
            module.weight.fill_(0.5)
    return save_module(module, folder / spec.name)
