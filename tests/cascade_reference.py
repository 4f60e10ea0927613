"""The in-process cascade as the reference of a chain of attribute_node processes."""

import pathlib
from typing import Sequence

from can_policy.model.inference import load_numpy_module, NumpyCascade
from can_sim.env import make_env
from modules_fixture import random_module
import numpy as np


def chain_modules(folder: pathlib.Path, robot: str,
                  kinds: Sequence[str]) -> tuple[list[pathlib.Path], list[str]]:
    """
    Return (checkpoint stems, instances): a random base, then one module per attribute kind.

    Instances are numbered per kind (``obstacle_0``, ``obstacle_1``); repeated kinds share one
    checkpoint, as the zero-shot cascades do.
    """
    paths = [random_module(folder, robot, 'reach', seed=1)]
    instances = ['reach']
    by_kind: dict[str, pathlib.Path] = {}
    for k, kind in enumerate(kinds):
        instances.append(f'{kind}_{list(kinds[:k]).count(kind)}')
        if kind not in by_kind:
            by_kind[kind] = random_module(folder, robot, kind, seed=10 + k)
        paths.append(by_kind[kind])
    return paths, instances


def stage_topics(namespace: str, instances: Sequence[str]) -> list[str]:
    """Return each stage's action topic; the last stage's is the one sim applies."""
    topics = [f'{namespace}/{inst}/action' for inst in instances]
    topics[-1] = f'{namespace}/action'
    return topics


def replay_in_process(task: str, paths, instances, seed: int, n_steps: int):
    """Run the same cascade in process (NumpyCascade) from the same seed; return its outputs."""
    env = make_env(task, num_envs=1)
    env.reset(seed=seed, random_level=1.0)
    cascade = NumpyCascade([(load_numpy_module(str(p)), inst)
                            for p, inst in zip(paths, instances)])
    outputs = []
    for _ in range(n_steps):
        out = cascade.act({inst: env.observe(inst)[0] for inst in instances})
        outputs.append(out)
        result = env.step(out.action[None, :])
        if result.terminated[0] or result.truncated[0]:
            break
    return outputs


def assert_chain_matches(seen: dict[str, list], topics: Sequence[str], reference) -> None:
    """
    Assert every stage's Action of every step equals the in-process cascade's to 1e-6.

    ``seen[topic]`` holds the Action messages of that stage in step order.
    """
    final = seen[topics[-1]]
    assert len(reference) == len(final)
    for step, (msg, ref) in enumerate(zip(final, reference)):
        assert msg.step == step
        np.testing.assert_allclose(msg.action, ref.action, rtol=0, atol=1e-6)
        for depth, topic in enumerate(topics):
            stage_msg = seen[topic][step]
            stage = ref.stages[depth]
            assert stage_msg.depth == depth and stage_msg.module == stage.module
            np.testing.assert_allclose(stage_msg.action, stage.action, rtol=0, atol=1e-6)
            np.testing.assert_allclose(stage_msg.compensation, stage.compensation,
                                       rtol=0, atol=1e-6)
            assert abs(stage_msg.weight - stage.weight) <= 1e-6 * max(1.0, abs(stage.weight))
    # The attribute modules changed the action: the chain is not just the base.
    assert any(np.abs(np.asarray(m.action) - np.asarray(b.action)).max() > 1e-3
               for m, b in zip(final, seen[topics[0]]))
