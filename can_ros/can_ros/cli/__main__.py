"""``python -m can_ros.cli VERB ...``: the ``ros2`` stand-in's entry point."""

import argparse
import sys


def make_parser() -> argparse.ArgumentParser:
    """Return the ``ros2`` parser with every command this stand-in knows."""
    from can_ros.cli import lifecycle, node, param, service, topic
    parser = argparse.ArgumentParser(
        prog='ros2', description='ros2 is an extensible command-line tool for ROS 2 '
        "(the CAN stack's stand-in for ros2cli: run, node, topic, param, service, lifecycle)")
    sub = parser.add_subparsers(dest='command', metavar='Call `ros2 <command> -h`')
    sub.required = True
    sub.add_parser('run', help='Run a package specific executable', add_help=False)
    for module in (lifecycle, node, param, service, topic):
        module.add_arguments(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one ``ros2`` command; return its exit code (2 for a usage error, 0 on Ctrl-C)."""
    argv = sys.argv[1:] if argv is None else argv
    try:
        if argv and argv[0] == 'run':
            from can_ros import run
            return run.main(argv[1:])
        from can_ros.cli.common import CliError
        args = make_parser().parse_args(argv)
        try:
            return args.main(args)
        except CliError as exc:
            print(f'ros2 {args.command} {args.verb}: {exc}', file=sys.stderr)
            return exc.code
    except KeyboardInterrupt:  # Ctrl-C is how `ros2 topic echo` and `hz` end
        return 0


if __name__ == '__main__':
    sys.exit(main())
