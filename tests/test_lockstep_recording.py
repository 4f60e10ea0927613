"""
A recorder that is held up in a lockstep run still records every step (issue 17's demo defect).

Real processes: sim_node in lockstep, one attribute_node, the recorder. The recorder is stopped
(SIGSTOP: its middleware threads too, as when the machine does not schedule it):

- for 0.3 s and until the graph has run on past the old depth. A lockstep graph takes hundreds
  of steps a second; with the publishers' former keep-last 10 the recorder missed what was
  overwritten meanwhile (the demo's bag lost 28 steps of every topic this way on a busy
  machine). The control publishers now keep the last 1000 (can_ros.node_main.CONTROL_DEPTH)
  and the recorder keeps all it is sent, so the bag must hold every step sim_node took;
- for seconds, longer than the graph takes for CONTROL_DEPTH steps: sim_node holds its next
  step once the recorder has ``max_backlog_steps`` steps unacknowledged, so the graph waits
  for the recorder instead of running past what the publishers keep (before, a recorder more
  than 1000 steps behind lost the excess).
"""

import re
import time

from can_bag.qos import adapt_request_to_offers
from can_bag.records import QosProfile
from can_ros.node_main import CONTROL_DEPTH
import pytest
from recorder_stall import log_counts, StalledRun

EPISODES = 8
"""800 steps (of recorder_stall.STEPS), under CONTROL_DEPTH messages a topic: before sim_node
held a step for its subscribers, a fresh clone's recorder, behind before the stall and after it,
lost 243 of 4546 messages of 1600 steps. The first test is about the stall."""
STALL_S = 0.3
OLD_DEPTH = 10
"""The publishers' depth before: a stall longer than this many steps lost messages."""
STALL_STEPS = OLD_DEPTH + 10
"""The recorder stays stopped until sim_node has published more steps than this since."""


def test_the_recorder_keeps_all_from_reliable_publishers():
    reliable = adapt_request_to_offers([QosProfile(reliability='reliable')] * 2)
    assert (reliable.history, reliable.reliability) == ('keep_all', 'reliable')
    mixed = adapt_request_to_offers([QosProfile(reliability='reliable'),
                                     QosProfile(reliability='best_effort')])
    assert (mixed.history, mixed.depth, mixed.reliability) == ('keep_last', 100, 'best_effort')


@pytest.mark.ros
def test_a_stalled_recorder_misses_no_step_of_a_lockstep_run(tmp_path):
    run = StalledRun(tmp_path, '/stalled_recorder', EPISODES)
    try:
        # Held for STALL_S and until this probe has seen more steps published since the stop
        # than the old depth: on a loaded machine the graph (or this probe) can take the
        # whole 0.3 s for a few steps, and a stall the graph did not run through tests nothing.
        during = run.stall(lambda stopped_ns: time.time_ns() - stopped_ns > STALL_S * 1e9
                           and run.since(stopped_ns) > STALL_STEPS,
                           f'{STALL_STEPS} steps of sim_node')
        sim_log, rec_log = run.finish()
    finally:
        run.close()
    # The stall must have outlasted the old depth, and stayed within the new one.
    assert OLD_DEPTH < during < CONTROL_DEPTH, (during, sim_log)
    run.assert_every_step_recorded(sim_log, rec_log)


BACKLOG = 200
"""max_backlog_steps of the long stall: sim_node holds once the recorder is this far behind."""
LONG_EPISODES = 20
"""Up to 2000 steps (an episode ends early at the target): more than CONTROL_DEPTH, which the
graph would run through while the recorder is stopped."""
HELD_S = 3.5
"""The long stall lasts until sim_node published no step for this long (it logs at 3 s)."""


@pytest.mark.ros
def test_a_recorder_stopped_for_long_holds_the_graph_and_misses_nothing(tmp_path):
    run = StalledRun(tmp_path, '/held_recorder', LONG_EPISODES,
                     '-p', f'max_backlog_steps:={BACKLOG}')
    try:
        def held(stopped_ns: int) -> bool:
            latest = max(msg.stamp_ns for msg in run.states)
            return time.time_ns() - max(latest, stopped_ns) > HELD_S * 1e9 \
                or run.since(stopped_ns) > CONTROL_DEPTH
        during = run.stall(held, f'a hold of {HELD_S} s')
        sim_log, rec_log = run.finish()
    finally:
        run.close()
    # Without the hold the graph runs on (at hundreds of steps a second) past the depth.
    assert during <= BACKLOG, (during, sim_log)
    assert re.search(r'holding episode \d+ step \d+ for \d+ s: a reliable subscriber has not '
                     r'acknowledged the last \d+ steps of .*state/robot', sim_log), sim_log
    counts = log_counts(sim_log, rec_log)
    assert counts['holds'] >= 1 and counts['held'] >= HELD_S, sim_log
    assert run.assert_every_step_recorded(sim_log, rec_log) > CONTROL_DEPTH
