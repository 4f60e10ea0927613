"""
The command line shared by the one-module diagnosis tools (#12).

tools/speed_limit_violations.py and tools/door_contacts.py each run ``ROBOT:reach+KIND`` with
the shipped base and one module on ``can_evaluate``'s episodes and print a summary; this is
their common frame: the arguments, their checks, and one line for a bad module.
"""

import argparse
import sys
from typing import Callable

MODELS = 'can_policy/models'


def run_module_tool(tool: str, doc: str, kind: str, robot: str,
                    run: Callable[[str, str, int, int], tuple],
                    summary: Callable[[str, str, int, tuple], list[str]],
                    argv=None) -> int:
    """
    Parse ``argv``, run ``run(robot, module, episodes, seed)``, print ``summary``; exit code.

    ``tool`` names the errors, ``doc`` (the tool's docstring) the --help, ``kind`` the default
    module (the shipped ROBOT_KIND) and ``robot`` the default --robot. A module that does not
    load, or a task it does not fit, is one line and exit 2.
    """
    parser = argparse.ArgumentParser(description=doc.split('\n\n')[0].strip(),
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--robot', default=robot, choices=('point_mass', 'articulated'))
    parser.add_argument('--module', default='',
                        help=f'the {kind.replace("_", "-")} module (default: the shipped '
                             f'ROBOT_{kind})')
    parser.add_argument('--episodes', type=int, default=200)
    parser.add_argument('--seed', type=int, default=1, help='use a tuning seed (1, 2)')
    args = parser.parse_args(argv)
    if args.episodes < 1:
        print(f'{tool}: --episodes must be >= 1, got {args.episodes}', file=sys.stderr)
        return 2
    module = args.module or f'{MODELS}/{args.robot}_{kind}'
    import torch
    # Rows of a few hundred through small MLPs: a second intra-op thread gains nothing.
    torch.set_num_threads(1)
    from can_policy.model.checkpoint import CheckpointError
    try:
        result = run(args.robot, module, args.episodes, args.seed)
    except (CheckpointError, ValueError) as error:
        print(f'{tool}: {error}', file=sys.stderr)
        return 2
    print('\n'.join(summary(args.robot, module, args.seed, result)))
    return 0
