"""
The README's ```bash blocks, run as written, from the repository root (issue 13).

How a block is run (the README's "How the commands in this README are checked" says the same):

* A block whose first line is ``# not run in CI: <why>`` is skipped (setup, the full demo,
  training runs of minutes to hours).
* A block without ``# terminal N`` lines is one bash script; it must exit 0.
* A block with ``# terminal N: ...`` lines shows separate terminals: each part starts as its own
  bash process (its own process group, as a terminal has), in order. A terminal whose marker
  says ``(Ctrl-C stops it)`` is a node left running: the next terminal starts once it has
  printed its first line (the node is up), and after every other terminal has ended it gets
  SIGINT, as Ctrl-C sends, and must exit 0. Every other terminal must end by itself with 0.

So a block passes only if its processes really exchange messages: an echo that hears nothing,
a player that finds no subscriber or a simulator that gets no action never ends by itself.
"""

import dataclasses
import os
import pathlib
import re
import signal
import subprocess
import time

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
README = ROOT / 'README.md'
SKIP = re.compile(r'^# not run in CI: (.+)$')
TERMINAL = re.compile(r'^# terminal (\d+)\b(.*)$')
CTRL_C = '(Ctrl-C stops it)'
BLOCK_TIMEOUT_S = 240.0
"""Longest one block may take, s (a loaded 2-core machine runs these a few times slower)."""


@dataclasses.dataclass
class Terminal:
    """One terminal of a block: its commands and whether Ctrl-C ends it."""

    script: str
    ctrl_c: bool


@dataclasses.dataclass
class Block:
    """One ```bash block: where it is, its terminals, and why it is skipped (if it is)."""

    line: int
    terminals: list[Terminal]
    skip: str = ''

    @property
    def name(self) -> str:
        """Return a test id: the README line and the first command."""
        first = next((ln for t in self.terminals for ln in t.script.splitlines()
                      if ln.strip() and not ln.startswith('#')), '')
        return f'README.md:{self.line}: {first[:60]}'


def readme_blocks(text: str) -> list[Block]:
    """Return the README's bash blocks, split into terminals."""
    blocks = []
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        if lines[i].strip() == '```bash':
            start = i + 1
            j = start
            while lines[j].strip() != '```':
                j += 1
            body = lines[start:j]
            blocks.append(_block(start + 1, body))
            i = j
        i += 1
    return blocks


def _block(line: int, body: list[str]) -> Block:
    skip = SKIP.match(body[0]) if body else None
    if skip:
        return Block(line, [Terminal('\n'.join(body), False)], skip.group(1))
    terminals: list[Terminal] = []
    current: list[str] = []
    ctrl_c = False
    for text in body:
        marker = TERMINAL.match(text)
        if marker:
            if current or terminals:
                terminals.append(Terminal('\n'.join(current), ctrl_c))
            current, ctrl_c = [], CTRL_C in marker.group(2)
            continue
        current.append(text)
    terminals.append(Terminal('\n'.join(current), ctrl_c))
    return Block(line, [t for t in terminals if t.script.strip()])


BLOCKS = readme_blocks(README.read_text())


def test_the_readme_has_blocks_to_run_and_marks_the_others():
    assert sum(1 for b in BLOCKS if not b.skip) >= 5
    assert any(len(b.terminals) >= 3 for b in BLOCKS if not b.skip)
    for block in BLOCKS:
        for terminal in block.terminals:
            for text in terminal.script.splitlines():
                assert not text.startswith('# terminal'), block.name


class _Process:
    """A terminal's bash process with its output in a file (nobody reads a pipe meanwhile)."""

    def __init__(self, terminal: Terminal, log: pathlib.Path) -> None:
        self.terminal = terminal
        self.log = log
        with open(log, 'w') as stream:
            self.proc = subprocess.Popen(
                ['bash', '-eo', 'pipefail', '-c', terminal.script], cwd=ROOT, stdout=stream,
                stderr=subprocess.STDOUT, start_new_session=True, env=dict(os.environ))

    def output(self) -> str:
        return self.log.read_text(errors='replace')

    def stop(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()


def _wait(condition, deadline: float) -> bool:
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.1)
    return condition()


@pytest.mark.ros
@pytest.mark.parametrize('block', [b for b in BLOCKS if not b.skip], ids=lambda b: b.name)
def test_readme_block_runs_as_written(block, tmp_path):
    deadline = time.monotonic() + BLOCK_TIMEOUT_S
    procs: list[_Process] = []
    try:
        for k, terminal in enumerate(block.terminals):
            procs.append(_Process(terminal, tmp_path / f'terminal{k + 1}.log'))
            if terminal.ctrl_c:
                up = _wait(lambda: procs[-1].output().strip() or procs[-1].proc.poll() is not None,
                           deadline)
                assert up and procs[-1].proc.poll() is None, _report(block, procs)
        for p in procs:
            if not p.terminal.ctrl_c:
                assert _wait(lambda: p.proc.poll() is not None, deadline), _report(block, procs)
                assert p.proc.returncode == 0, _report(block, procs)
        for p in procs:
            if p.terminal.ctrl_c:
                assert p.proc.poll() is None, _report(block, procs)  # ran until stopped
                os.killpg(p.proc.pid, signal.SIGINT)
        for p in procs:
            if p.terminal.ctrl_c:
                assert _wait(lambda: p.proc.poll() is not None, time.monotonic() + 30), \
                    _report(block, procs)
                assert p.proc.returncode == 0, _report(block, procs)
    finally:
        for p in procs:
            p.stop()


def _report(block: Block, procs: list[_Process]) -> str:
    parts = [block.name]
    for k, p in enumerate(procs):
        parts.append(f'--- terminal {k + 1} (exit {p.proc.poll()}):\n{p.terminal.script}\n'
                     f'--- output:\n{p.output()[-3000:]}')
    return '\n'.join(parts)
