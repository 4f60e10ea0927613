r"""
Console entry point: train a CAN base or attribute module (``can_train``; not a ROS node).

Every :class:`~can_policy.rl.config.TrainConfig` field is a ``--flag`` (underscores as dashes;
booleans as ``--flag``/``--no-flag``; tuples as several values). Examples::

    can_train --task point_mass:reach --out-dir runs --run-name base
    can_train --task point_mass:reach+obstacle --upstream runs/base/module \\
        --out-dir runs --run-name obstacle
    can_train --task point_mass:reach+obstacle --upstream runs/base/module --resume
"""

import argparse
import dataclasses
import sys
import typing
from typing import Any, Optional

from can_policy.model.checkpoint import CheckpointError
from can_policy.rl.config import TrainConfig


def _field_type(field):
    hint = typing.get_type_hints(TrainConfig)[field.name]
    args = typing.get_args(hint)
    if typing.get_origin(hint) is typing.Union:  # Optional[X]
        return [a for a in args if a is not type(None)][0], 'optional'
    if typing.get_origin(hint) is tuple:
        return args[0], 'tuple'
    return hint, 'scalar'


def _optional(kind):
    """Return an argparse type: ``kind`` of the text, or None for 'none' (any case)."""
    def parse(text: str):
        return None if text.lower() == 'none' else kind(text)
    parse.__name__ = kind.__name__  # argparse names it in "invalid float value: 'x'"
    return parse


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser with one flag per TrainConfig field, plus --resume."""
    parser = argparse.ArgumentParser(
        prog='can_train', description='Train a CAN module with PPO (paper Algorithm 1).')
    docs = _field_docs()
    for field in dataclasses.fields(TrainConfig):
        flag = '--' + field.name.replace('_', '-')
        kind, shape = _field_type(field)
        help_text = docs.get(field.name, '') + f' (default: {field.default!r})'
        help_text = help_text.replace('%', '%%')
        if kind is bool:
            parser.add_argument(flag, action=argparse.BooleanOptionalAction,
                                default=field.default, help=help_text)
        elif shape == 'tuple':
            parser.add_argument(flag, type=kind, nargs='*', default=field.default,
                                help=help_text)
        elif shape == 'optional':
            # 'none' turns it off: a later flag undoes an earlier one (tools/trials.sh).
            parser.add_argument(flag, type=_optional(kind), default=field.default,
                                help=help_text + "; 'none': off")
        else:
            parser.add_argument(flag, type=kind, default=field.default, help=help_text)
    parser.add_argument('--resume', action='store_true',
                        help="continue from the run directory's last training state")
    return parser


def _field_docs():
    """Read each field's docstring from the source of TrainConfig."""
    import ast
    import inspect
    tree = ast.parse(inspect.getsource(TrainConfig))
    docs = {}
    body = tree.body[0].body
    for node, nxt in zip(body, body[1:]):
        if (isinstance(node, ast.AnnAssign) and isinstance(nxt, ast.Expr)
                and isinstance(getattr(nxt, 'value', None), ast.Constant)):
            docs[node.target.id] = ' '.join(str(nxt.value.value).split())
    return docs


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """Build the config from parsed arguments."""
    values: dict[str, Any] = {}
    for field in dataclasses.fields(TrainConfig):
        value = getattr(args, field.name)
        values[field.name] = tuple(value) if isinstance(value, list) else value
    config = TrainConfig(**values)
    check_task(config.task)
    return config


def check_task(text: str) -> None:
    """Raise ValueError naming the task when it does not parse (a typo in a kind, a robot)."""
    from can_sim.task import TaskSpec
    try:
        TaskSpec.parse(text)
    except ValueError as error:
        raise ValueError(f'--task {text!r}: {error}') from None


def main(argv: Optional[list[str]] = None) -> int:
    """Parse arguments, train, print a summary; return the exit code."""
    args = build_parser().parse_args(argv)
    try:
        config = config_from_args(args)
    except ValueError as error:
        print(f'can_train: invalid configuration: {error}', file=sys.stderr)
        return 2
    from can_policy.rl.trainer import train, TrainingInterrupted
    try:
        result = train(config, resume=args.resume)
    except CheckpointError as error:
        print(f'can_train: {error}', file=sys.stderr)
        return 1
    except TrainingInterrupted as stop:
        done = stop.result
        plot = f', {done.run_dir / "training.png"}' if config.plot else ''
        print(f'can_train: interrupted: {done.iterations} iterations finished, '
              f'{done.env_steps} env steps; wrote {done.module_path}.safetensors / .json{plot} '
              'and the resumable state (continue with --resume)', file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print('can_train: aborted (second Ctrl-C); the last periodic state is kept',
              file=sys.stderr)
        return 130
    print(f'trained {result.iterations} iterations, {result.env_steps} env steps, '
          f'{result.steps_per_second:.0f} steps/s; random level '
          f'{result.final_random_level:.3f} (terminal reached: '
          f'{result.reached_terminal_level}); episode reward {result.final_episode_reward:.3f}')
    print(f'module: {result.module_path}.safetensors / .json; log: '
          f'{result.run_dir / "progress.csv"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
