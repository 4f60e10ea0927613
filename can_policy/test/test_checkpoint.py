"""Checkpoints: round trip, fit checks with exact messages, and no code execution on load."""

import json
import pickle

from can_policy.model import checkpoint as ckpt
from can_policy.model.inference import load_numpy_module
from can_policy.model.modules import AttributeModule, BaseModule, load_cascade, load_module, \
    save_module, ValueNetwork
import numpy as np
import pytest
import torch

FIELDS = ('root_x', 'root_y', 'root_x_vel', 'root_y_vel', 'target_x', 'target_y')
SLOT = ckpt.TaskSlot('point_mass', 'reach', FIELDS, 2, 'reach', 'point_mass:reach')


def _trained_base():
    torch.manual_seed(0)
    module = BaseModule('point_mass', FIELDS, 2)
    module.normalizer.update(np.random.default_rng(0).normal(size=(20, 6)))
    with torch.no_grad():
        module.log_std.fill_(-0.7)
    return module


class _Payload:
    """Unpickling this would create the sentinel file."""

    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return (open, (self.path, 'w'))


def test_round_trip(tmp_path):
    module = _trained_base()
    critic = ValueNetwork(['a', 'b'])
    stem = save_module(module, tmp_path / 'base', config={'lr': 1e-4},
                       training={'env_steps': 10}, critic=critic)
    meta = json.loads((tmp_path / 'base.json').read_text())
    for key in ('robot', 'kind', 'state_fields', 'action_dim', 'normalization', 'config',
                'version', 'training'):
        assert key in meta
    assert meta['robot'] == 'point_mass' and meta['kind'] == 'reach'
    assert meta['state_fields'] == list(FIELDS) and meta['action_dim'] == 2
    loaded = load_module(stem, expect=SLOT)
    for name, value in module.state_dict().items():
        torch.testing.assert_close(loaded.state_dict()[name], value, rtol=0, atol=0)
    x = np.random.default_rng(1).normal(size=(3, 6))
    np.testing.assert_array_equal(load_numpy_module(tmp_path / 'base.json').act(x)[0],
                                  module.to_numpy().act(x)[0])


def test_one_module_serves_two_instances(tmp_path):
    base = save_module(_trained_base(), tmp_path / 'base')
    obst = save_module(AttributeModule('point_mass', 'obstacle', ('a', 'b'), 2),
                       tmp_path / 'obst')
    cascade = load_cascade([('reach', base), ('obstacle_0', obst), ('obstacle_1', obst)])
    assert cascade.stages[1][0] is cascade.stages[2][0]


@pytest.mark.parametrize('slot,fragments', [
    (SLOT._replace(robot='articulated'), ["robot: checkpoint 'point_mass', task 'articulated'"]),
    (SLOT._replace(kind='obstacle', instance='obstacle_0'),
     ["kind: checkpoint 'reach', task 'obstacle'", "instance 'obstacle_0'"]),
    (SLOT._replace(action_dim=5), ['action size: checkpoint 2, task 5']),
    (SLOT._replace(state_fields=FIELDS[:4] + ('target_dx', 'target_dy')),
     ["missing ['target_dx', 'target_dy']", "unexpected ['target_x', 'target_y']"]),
    (SLOT._replace(state_fields=FIELDS[::-1]), ['same names, different order']),
])
def test_mismatch_says_exactly_what_differs(tmp_path, slot, fragments):
    stem = save_module(_trained_base(), tmp_path / 'base')
    with pytest.raises(ckpt.CheckpointMismatch) as info:
        load_module(stem, expect=slot)
    for fragment in fragments:
        assert fragment in str(info.value)
    assert len(info.value.mismatches) == 1
    with pytest.raises(ckpt.CheckpointMismatch):
        load_numpy_module(stem, expect=slot)


def test_all_mismatches_listed(tmp_path):
    stem = save_module(_trained_base(), tmp_path / 'base')
    slot = ckpt.TaskSlot('articulated', 'door', ('q',), 5)
    with pytest.raises(ckpt.CheckpointMismatch) as info:
        load_module(stem, expect=slot)
    assert [m.field for m in info.value.mismatches] == [
        'robot', 'kind', 'state_fields', 'action_dim']


def test_wrong_shaped_tensors_rejected(tmp_path):
    save_module(_trained_base(), tmp_path / 'base')
    meta_path = tmp_path / 'base.json'
    meta = json.loads(meta_path.read_text())
    meta['state_fields'] = meta['state_fields'] + ['extra']
    meta_path.write_text(json.dumps(meta))
    pattern = r"tensor '[a-z0-9.]+' has shape \((64, )?6,?\).* implies \((64, )?7,?\)"
    with pytest.raises(ckpt.CheckpointFormatError, match=pattern):
        load_module(tmp_path / 'base')
    with pytest.raises(ckpt.CheckpointFormatError, match=pattern):
        load_numpy_module(tmp_path / 'base')


def test_missing_and_corrupt_files(tmp_path):
    with pytest.raises(ckpt.CheckpointNotFound):
        load_module(tmp_path / 'nothing')
    save_module(_trained_base(), tmp_path / 'base')
    (tmp_path / 'base.safetensors').write_bytes(b'\x10\x00\x00\x00\x00\x00\x00\x00{garbage')
    with pytest.raises(ckpt.CheckpointFormatError, match='not a valid safetensors'):
        load_module(tmp_path / 'base')
    (tmp_path / 'base.json').write_text('{"format": "something else"}')
    with pytest.raises(ckpt.CheckpointFormatError, match='format'):
        load_module(tmp_path / 'base')


def test_pickle_payload_executes_nothing(tmp_path):
    sentinel = tmp_path / 'pwned'
    payload = pickle.dumps(_Payload(str(sentinel)))
    # Sanity: the payload really does create the file when unpickled.
    probe = tmp_path / 'probe'
    pickle.loads(pickle.dumps(_Payload(str(probe))))
    assert probe.exists()

    save_module(_trained_base(), tmp_path / 'evil')
    (tmp_path / 'evil.safetensors').write_bytes(payload)
    (tmp_path / 'evil.pt').write_bytes(payload)
    torch.save({'x': _Payload(str(sentinel))}, tmp_path / 'zip.pt')
    (tmp_path / 'zip.safetensors').write_bytes((tmp_path / 'zip.pt').read_bytes())
    (tmp_path / 'zip.json').write_text((tmp_path / 'evil.json').read_text())
    assert not sentinel.exists()
    for path in ('evil', 'evil.safetensors', 'evil.pt', 'zip.pt', 'zip'):
        with pytest.raises(ckpt.CheckpointFormatError):
            load_module(tmp_path / path)
        with pytest.raises(ckpt.CheckpointFormatError):
            load_numpy_module(tmp_path / path)
    assert not sentinel.exists()


@pytest.mark.parametrize('tensor, value, needle', [
    ('net.0.weight', np.nan, "tensor 'net.0.weight' has 1 non-finite value(s) (NaN)"),
    ('normalizer.mean', np.inf, "tensor 'normalizer.mean' has 1 non-finite value(s) (inf)"),
    ('log_std', -np.inf, "tensor 'log_std'"),
    ('normalizer.var', -1.0, "tensor 'normalizer.var' (a variance) has negative values"),
])
def test_non_finite_weights_and_statistics_are_refused_naming_the_tensor(
        tmp_path, tensor, value, needle):
    stem = save_module(_trained_base(), tmp_path / 'base')
    data = ckpt.read_checkpoint(stem)
    tensors = dict(data.tensors)
    poisoned = tensors[tensor].copy()
    poisoned.reshape(-1)[0] = value
    tensors[tensor] = poisoned
    ckpt.write_checkpoint(stem, tensors, data.metadata)
    for load in (load_numpy_module, load_module):
        with pytest.raises(ckpt.CheckpointFormatError) as error:
            load(str(stem))
        assert needle in str(error.value)


@pytest.mark.parametrize('key, value, needle', [
    ('action_scale', 'NaN', "action_scale must be a finite number > 0, got 'NaN'"),
    ('action_scale', float('nan'), 'action_scale must be a finite number > 0, got nan'),
    ('obs_clip', -1.0, 'obs_clip must be a finite number > 0'),
    ('action_low', ['NaN', -1.0], 'action_low must be finite numbers'),
])
def test_non_finite_numbers_in_the_json_are_refused_naming_them(tmp_path, key, value, needle):
    stem = save_module(_trained_base(), tmp_path / 'base')
    meta = json.loads((tmp_path / 'base.json').read_text())
    meta[key] = value
    if key == 'action_low':
        meta['action_high'] = [1.0, 1.0]
    (tmp_path / 'base.json').write_text(json.dumps(meta))
    for load in (load_numpy_module, load_module):
        with pytest.raises(ckpt.CheckpointFormatError) as error:
            load(str(stem))
        assert needle in str(error.value)


def test_a_torn_pair_is_refused_with_the_reason(tmp_path):
    first = save_module(_trained_base(), tmp_path / 'a')
    module = _trained_base()
    with torch.no_grad():
        module.log_std.fill_(0.3)
    second = save_module(module, tmp_path / 'b')
    # b's weights beside a's JSON: what a crash between the two renames of a save leaves.
    (tmp_path / 'b.json').write_text((tmp_path / 'a.json').read_text())
    with pytest.raises(ckpt.CheckpointFormatError, match='torn pair') as error:
        load_numpy_module(str(second))
    assert 'b.json was not written with b.safetensors' in str(error.value)
    load_numpy_module(str(first))  # the intact pair still loads
    # A checkpoint from before the checksum (none recorded) loads as before.
    meta = json.loads((tmp_path / 'a.json').read_text())
    del meta[ckpt.CHECKSUM_KEY]
    (tmp_path / 'a.json').write_text(json.dumps(meta))
    load_numpy_module(str(first))
