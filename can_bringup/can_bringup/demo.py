"""
demo: the main job. The point-mass cascade through ROS topics, recorded, rendered, reported.

    ./demo.sh            (= ./can-env ros2 run can_bringup demo)

Two phases, each a real graph of processes (sim_node in lockstep, one attribute_node per
module, the recorder), run for ``--episodes`` episodes:

1. ``point_mass:reach+obstacle`` with the shipped base and obstacle modules;
2. zero-shot: ``point_mass:reach+obstacle+obstacle`` with the base and *two copies* of the same
   obstacle module, one per obstacle instance (no module was trained on two obstacles).

Every node runs with ``use_sim_time:=true`` on the clock sim_node publishes. Each phase is
recorded to ``bags/demo/<phase>`` (a rosbag2 MCAP bag) with the scene (markers, joint states,
end-effector pose and transform), /clock and /diagnostics beside the step messages. From the
bags the demo reports per episode clean success (reached with no contact step), success, steps
and obstacle contact steps, and renders the first episode of each phase: it replays the recorded
actions through the simulator with the same seed (lockstep runs are exact, so the replay must
reproduce the recorded states; the report says how closely it did) into an MP4 and a PNG
trajectory plot under ``bags/demo/``.
"""

import argparse
import json
import os
from pathlib import Path
import shutil
import sys
import time
from typing import Optional, Sequence

from can_bag import BagError, open_bag
from can_bringup.graph import cascade
from can_bringup.supervise import start_node, stop_node
from can_policy.offline.bag_transitions import decoded_messages
from can_sim.env import make_env
from can_sim.render import (FrameRenderer, label_frames, run_episode, save_trajectory_plot,
                            save_video)
from can_sim.task import TaskSpec
import numpy as np

PHASES = (
    ('obstacle', 'point_mass:reach+obstacle'),
    ('zero_shot_two_obstacles', 'point_mass:reach+obstacle+obstacle'),
)
NAMESPACE = '/can_demo'
HOLD_FRAMES = 50
"""The last frame of each episode is held this many frames (1 s) in the video."""
LEGEND = 'green: target   red: obstacle   blue: robot'
"""What the colours of the MuJoCo frames mean (can_sim/robots.py)."""
RECORDED_TYPES = ('can_msgs', 'visualization_msgs', 'sensor_msgs', 'geometry_msgs',
                  'rosgraph_msgs', 'diagnostic_msgs')
"""The recorder's type packages: the step messages, the scene, /clock and /diagnostics, so
that a bag opened in Foxglove Studio or RViz shows the episode without project code."""
SIM_TIME = {'use_sim_time': True}
"""Every node of the demo runs on the simulated clock sim_node publishes."""


def run_phase(name: str, task: str, out: Path, episodes: int, seed: int, level: float,
              base: str, obstacle: str) -> Path:
    """Run one graph until sim_node has finished ``episodes`` episodes; return the bag."""
    logs = out / 'logs'
    logs.mkdir(parents=True, exist_ok=True)
    bag = out / name
    if bag.exists():
        shutil.rmtree(bag)
    chain = TaskSpec.parse(task).instances
    graph = cascade(
        task, {inst: base if k == 0 else obstacle for k, inst in enumerate(chain)},
        f'{NAMESPACE}/{name}',
        sim={'mode': 'lockstep', 'seed': seed, 'random_level': level,
             'max_episodes': episodes, 'start_delay': 1.5, **SIM_TIME},
        module_parameters={inst: SIM_TIME for inst in chain},
        recorder_parameters={'output': str(bag), 'discovery_interval': 0.1,
                             'type_packages': list(RECORDED_TYPES), **SIM_TIME})
    # The recorder subscribes to every topic it discovers; sim_node starts once the modules
    # and the recorder subscribe to its state (min_subscribers), so the bag misses no step.
    procs = [start_node(node.package, node.executable, node.ros_args(graph.namespace),
                        logs / f'{name}_{node.name}.log') for node in graph.nodes]
    sim = procs.pop()
    try:
        code = sim.wait(timeout=600)
        if code != 0:
            raise RuntimeError(f'sim_node of {name} exited {code}: {logs / (name + "_sim.log")}')
        time.sleep(0.5)  # the last messages reach the recorder
    finally:
        for proc in reversed(procs):
            stop_node(proc)
        stop_node(sim)
    return bag


def read_episodes(bag: Path) -> dict[int, dict]:
    """Per episode: steps, success, obstacle contact steps, recorded actions and positions."""
    episodes: dict[int, dict] = {}
    for _, type_name, _, msg in decoded_messages([bag]):
        if type_name == 'can_msgs/msg/StepReward':
            ep = episodes.setdefault(msg.episode, {'rewards': [], 'states': {}})
            ep['rewards'].append(msg)
        elif type_name == 'can_msgs/msg/RobotState':
            ep = episodes.setdefault(msg.episode, {'rewards': [], 'states': {}})
            ep['states'][msg.step] = list(msg.end_effector)
    report = {}
    for index, ep in sorted(episodes.items()):
        rewards = sorted(ep['rewards'], key=lambda r: r.step)
        if not rewards:
            continue
        terms = list(rewards[0].terms)
        contacts = {t: int(sum(r.rewards[terms.index(t)] < 0 for r in rewards))
                    for t in terms if t.startswith('obstacle')}
        success = bool(rewards[-1].success)
        recorded = {r.step for r in rewards}
        report[index] = {
            'steps': rewards[-1].step + 1, 'success': success,
            # Steps the bag has no reward of (the recorder lost them): not replayable.
            'missing_steps': sorted(set(range(rewards[-1].step + 1)) - recorded),
            'ended': bool(rewards[-1].terminated or rewards[-1].truncated),
            # The task done with its attributes satisfied: reached, no contact step.
            'clean': success and not any(contacts.values()),
            'return': float(sum(r.total for r in rewards)), 'contact_steps': contacts,
            'fallbacks': int(sum(r.fallback for r in rewards)),
            'actions': [list(r.applied_action) for r in rewards],
            'end_effector': [ep['states'].get(k) for k in range(len(rewards) + 1)]}
    return report


def missing_parts(episodes: dict[int, dict]) -> dict[int, str]:
    """Return what the bag misses of each incomplete episode (``steps 40-67``, ``its end``)."""
    gaps = {k: 'all steps' for k in range(max(episodes, default=-1) + 1) if k not in episodes}
    for index, ep in episodes.items():
        parts = [f'steps {spans(ep["missing_steps"])}'] if ep['missing_steps'] else []
        parts += [] if ep['ended'] else ['its end']
        if parts:
            gaps[index] = ' and '.join(parts)
    return gaps


def gap_line(phase: str, bag: Path, gaps: dict[int, str]) -> str:
    """Return the one line that reports a phase whose bag misses parts of episodes."""
    return (f'demo: {phase}: the bag {bag} misses '
            + '; '.join(f'{v} of episode {k}' for k, v in sorted(gaps.items()))
            + f' ({recorder_counts(bag)}): not replayed')


def recorder_counts(bag: Path) -> str:
    """Return ``lost L of P messages`` from the recorder's counts stored with the bag."""
    try:
        with open_bag(bag) as reader:
            data = reader.info.custom_data or {}
    except (BagError, OSError) as exc:
        return f'no recorder counts ({exc})'
    return (f'the recorder lost {data.get("recorder.lost", "?")} of '
            f'{data.get("recorder.published", "?")} messages')


def spans(steps: Sequence[int]) -> str:
    """Return ``40-67, 80`` for the sorted steps [40, ..., 67, 80]."""
    out: list[str] = []
    start = prev = steps[0]
    for step in list(steps[1:]) + [None]:
        if step is not None and step == prev + 1:
            prev = step
            continue
        out.append(f'{start}-{prev}' if prev > start else f'{start}')
        if step is not None:
            start = prev = step
    return ', '.join(out)


def outcome(episode: dict) -> str:
    """Return ``success in 84 steps, 0 contact steps`` (or FAILED ...) for a title."""
    contacts = sum(episode['contact_steps'].values())
    return (f'{"success" if episode["success"] else "FAILED"} in {episode["steps"]} steps, '
            f'{contacts} contact step{"" if contacts == 1 else "s"}')


def render_episodes(task: str, modules: str, episodes: dict, seed: int, level: float,
                    stem: Path) -> dict:
    """
    Replay every recorded episode through the simulator; write one MP4 and the first's PNG.

    sim_node seeds once and draws every later episode from the same generator, so the
    episodes are replayed in order in one environment: reset with ``seed``, then without.
    Each frame is labelled with the task, the modules, the episode, its time and outcome.
    """
    env = make_env(task, num_envs=1)
    renderer = FrameRenderer(env)
    frames, deviation, plot = [], 0.0, ''
    try:
        for k, (index, episode) in enumerate(sorted(episodes.items())):
            actions = iter(episode['actions'])
            trajectory, raw = run_episode(
                env, policy=lambda e: np.asarray([next(actions)]),
                seed=seed if k == 0 else None, random_level=level, renderer=renderer)
            recorded = np.asarray([p for p in episode['end_effector'] if p is not None])
            replayed = trajectory['end_effector'][:len(recorded)]
            deviation = max(deviation, float(np.abs(recorded - replayed).max()))
            raw = raw + [raw[-1]] * HOLD_FRAMES  # the outcome stays readable for a second

            def lines(j: int, index=index, episode=episode, n=len(raw)) -> list[str]:
                t = min(j, n - HOLD_FRAMES - 1) * env.control_dt
                end = f': {outcome(episode)}' if j >= n - HOLD_FRAMES - 1 else ''
                return [task, f'modules: {modules}', LEGEND,
                        f'episode {index + 1} of {len(episodes)}, t = {t:4.2f} s{end}']
            frames += label_frames(raw, lines)
            if k == 0:
                plot = save_trajectory_plot(
                    env, trajectory, f'{stem}.png',
                    title=f'{task}\nmodules: {modules}\nepisode 1 (seed {seed}, level '
                          f'{level}): {outcome(episode)}')
    finally:
        renderer.close()
    video = save_video(frames, f'{stem}.mp4')
    return {'video': video, 'plot': plot, 'backend': renderer.backend,
            'rendered_episodes': len(episodes), 'replay_max_deviation_m': deviation}


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of ``demo``."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--out', type=Path, default=Path(os.environ.get('CAN_ROOT', '.'))
                        / 'bags' / 'demo', help='where bags, videos and plots go')
    parser.add_argument('--episodes', type=int, default=3, help='episodes per phase')
    parser.add_argument('--seed', type=int, default=3)
    parser.add_argument('--random-level', type=float, default=1.0)
    parser.add_argument('--base', default='point_mass_base')
    parser.add_argument('--obstacle', default='point_mass_obstacle')
    args = parser.parse_args(argv)
    if os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') != 'LOCALHOST':
        print('demo: set ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (run it through ./demo.sh)',
              file=sys.stderr)
        return 2
    start = time.monotonic()
    args.out.mkdir(parents=True, exist_ok=True)
    summary: list[dict] = []
    ok = True
    for name, task in PHASES:
        t0 = time.monotonic()
        print(f'== {name}: {task}, {args.episodes} episodes through ROS topics', flush=True)
        bag = run_phase(name, task, args.out, args.episodes, args.seed, args.random_level,
                        args.base, args.obstacle)
        episodes = read_episodes(bag)
        gaps = missing_parts(episodes)
        for index, ep in episodes.items():
            if index in gaps:
                continue
            contacts = ', '.join(f'{k} {v}' for k, v in ep['contact_steps'].items())
            outcome = ('clean success' if ep['clean'] else
                       'reached with contact' if ep['success'] else 'FAILED')
            print(f'   episode {index}: {outcome} in '
                  f'{ep["steps"]} steps, contact steps: {contacts}, return {ep["return"]:.2f}'
                  + (f', fallbacks {ep["fallbacks"]}' if ep['fallbacks'] else ''))
        if gaps:
            # A replay needs every action of every episode up to the last one it shows.
            ok = False
            print(gap_line(name, bag, gaps), flush=True)
            summary.append({'phase': name, 'task': task, 'bag': str(bag), 'missing': gaps})
            continue
        modules = ' + '.join([args.base] + [args.obstacle] * task.count('+obstacle'))
        media = render_episodes(task, modules, episodes, args.seed, args.random_level,
                                args.out / name)
        successes = sum(ep['success'] for ep in episodes.values())
        cleans = sum(ep['clean'] for ep in episodes.values())
        ok = ok and len(episodes) == args.episodes
        print(f'   clean success {cleans}/{len(episodes)} (reached {successes}/{len(episodes)}); '
              f'bag {bag}; video {media["video"]} '
              f'({media["backend"]}); plot {media["plot"]}; replay matches the bag to '
              f'{media["replay_max_deviation_m"]:.1e} m; {time.monotonic() - t0:.0f} s',
              flush=True)
        summary.append({'phase': name, 'task': task, 'seed': args.seed,
                        'random_level': args.random_level, 'bag': str(bag), **media,
                        'episodes': {k: {x: v[x] for x in ('steps', 'clean', 'success',
                                                           'return', 'contact_steps',
                                                           'fallbacks')}
                                     for k, v in episodes.items()}})
    report = args.out / 'report.json'
    report.write_text(json.dumps(summary, indent=1) + '\n')
    print(f'== done in {time.monotonic() - start:.0f} s; report {report}')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
