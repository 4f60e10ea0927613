"""
Checkpoint files of CAN modules: safetensors weights beside a JSON metadata file.

A checkpoint named ``NAME`` is two files:

- ``NAME.safetensors``: the module's tensors (weights, log-std, observation-normalization
  statistics, attribute weight w_i; optionally the critic under ``critic.``). safetensors is a
  JSON header plus raw little-endian buffers: reading it executes nothing.
- ``NAME.json``: robot, attribute kind, state fields, action size, normalization statistics
  (a readable copy; the tensors are authoritative), the training config, the project version
  and a training summary.

The two files are one record: the JSON holds the SHA-256 of the safetensors file it was
written with (``weights_sha256``), and loading refuses a pair whose checksums differ, as a
crash between the two renames of a save leaves it (a torn pair: weights of one save, JSON of
another; issue 14). Checkpoints written before the checksum have none and load as before.

Every float tensor must be finite and every ``normalizer.var`` non-negative: a checkpoint with
NaN or inf weights would otherwise be accepted and its module would publish NaN actions
(issue 14); the refusal names the tensor. The spec's numbers (``action_scale``, ``obs_clip``,
limits) are checked by :class:`~can_policy.model.spec.ModuleSpec` itself.

Pickle-based files (``.pt``, ``.pth``, ``.pkl``, ``.ckpt``, or anything that starts like a
pickle or a torch zip archive) are refused without being opened by a deserializer, so a crafted
file cannot run code. Loading a module into a task checks that it fits the slot
(:class:`TaskSlot`) and raises :class:`CheckpointMismatch` naming every field that differs.

This module imports numpy and safetensors only (no torch), so ROS nodes can use it.
"""

import hashlib
import json
import os
from pathlib import Path
from typing import Any, Mapping, NamedTuple, Optional, Union

from can_policy import __version__
from can_policy.model.spec import instance_kind, ModuleSpec, MONOLITHIC_KIND
import numpy as np
from safetensors import SafetensorError
import safetensors.numpy

FORMAT = 'can_policy.module/1'
"""Value of the JSON ``format`` key of a module checkpoint."""
TRAINING_STATE_FORMAT = 'can_policy.training_state/1'
"""Value of the JSON ``format`` key of a resumable training state."""
WEIGHTS_SUFFIX = '.safetensors'
METADATA_SUFFIX = '.json'
CHECKSUM_KEY = 'weights_sha256'
"""JSON key of the SHA-256 (hex) of the safetensors file written with it."""
PICKLE_SUFFIXES = ('.pt', '.pth', '.pkl', '.pickle', '.ckpt', '.bin')
"""Suffixes of pickle-based formats, refused outright."""
_UNSAFE_MAGIC = (b'PK\x03\x04', b'\x80')
"""First bytes of a zip archive (torch.save) and of a pickle (protocol >= 2)."""

PathLike = Union[str, os.PathLike]


class CheckpointError(Exception):
    """Base class of every checkpoint error."""


class CheckpointNotFound(CheckpointError, FileNotFoundError):
    """A checkpoint file does not exist."""


class CheckpointFormatError(CheckpointError):
    """A file is not a valid, safe checkpoint (pickle, corrupt, tensors not matching)."""


class Mismatch(NamedTuple):
    """One field in which a checkpoint differs from the slot it is put into."""

    field: str
    """'robot', 'kind', 'state_fields' or 'action_dim'."""
    checkpoint: Any
    """The checkpoint's value."""
    task: Any
    """The task slot's value."""


class CheckpointMismatch(CheckpointError, ValueError):
    """A valid checkpoint that does not fit the task slot it is put into."""

    def __init__(self, message: str, mismatches: tuple[Mismatch, ...]):
        """Keep the message and the list of mismatching fields."""
        super().__init__(message)
        self.mismatches = mismatches


class TaskSlot(NamedTuple):
    """What a task expects of the module serving one of its instances."""

    robot: str
    """Robot of the task."""
    kind: str
    """Attribute kind of the instance ('reach' for the base)."""
    state_fields: tuple[str, ...]
    """``env.state_fields(instance)``."""
    action_dim: int
    """``env.action_dim``."""
    instance: str = ''
    """Instance name, for messages."""
    task: str = ''
    """Task string, for messages."""


def whole_state_fields(env) -> tuple[str, ...]:
    """Return every instance's S_i columns as ``INSTANCE/FIELD``, in task order."""
    return tuple(f'{inst}/{field}' for inst in env.instances
                 for field in env.state_fields(inst))


def slot_from_env(env, instance: str) -> TaskSlot:
    """
    Build the :class:`TaskSlot` of ``instance`` in a ``can_sim`` batched env.

    Instance 'task' is the slot of a monolithic policy: every instance's fields, qualified.
    """
    if instance == MONOLITHIC_KIND:
        fields = whole_state_fields(env)
    else:
        fields = tuple(env.state_fields(instance))
    return TaskSlot(robot=env.spec.robot, kind=instance_kind(instance),
                    state_fields=fields,
                    action_dim=int(env.action_dim), instance=instance, task=str(env.spec))


class Checkpoint(NamedTuple):
    """The contents of a checkpoint as read from disk."""

    path: Path
    """Stem of the checkpoint (without suffix)."""
    metadata: dict[str, Any]
    """Parsed JSON metadata."""
    tensors: dict[str, np.ndarray]
    """Every tensor of the safetensors file."""


def checkpoint_stem(path: PathLike) -> Path:
    """
    Return the stem ``NAME`` of a checkpoint given as NAME, NAME.json or NAME.safetensors.

    Raises :class:`CheckpointFormatError` for pickle-based suffixes (``.pt`` ...).
    """
    path = Path(path)
    if path.suffix.lower() in PICKLE_SUFFIXES:
        raise CheckpointFormatError(
            f'{path}: pickle-based checkpoint formats ({", ".join(PICKLE_SUFFIXES)}) are not '
            'loaded, because unpickling can execute code; use a .safetensors + .json checkpoint')
    if path.suffix in (WEIGHTS_SUFFIX, METADATA_SUFFIX):
        return path.with_suffix('')
    return path


def write_checkpoint(path: PathLike, tensors: Mapping[str, np.ndarray],
                     metadata: Mapping[str, Any]) -> Path:
    """
    Write ``NAME.safetensors`` and ``NAME.json`` atomically (temp file + rename).

    Returns the stem. Tensors must be numpy arrays (float32/float64/int/uint8).
    """
    stem = checkpoint_stem(path)
    stem.parent.mkdir(parents=True, exist_ok=True)
    weights = stem.parent / (stem.name + WEIGHTS_SUFFIX)
    meta = stem.parent / (stem.name + METADATA_SUFFIX)
    arrays = {name: np.ascontiguousarray(value) for name, value in tensors.items()}
    tmp_weights = weights.with_name(weights.name + '.tmp')
    tmp_meta = meta.with_name(meta.name + '.tmp')
    safetensors.numpy.save_file(arrays, str(tmp_weights),
                                metadata={'format': str(metadata.get('format', FORMAT))})
    with open(tmp_weights, 'rb') as stream:
        metadata = {**metadata, CHECKSUM_KEY: hashlib.sha256(stream.read()).hexdigest()}
    with open(tmp_meta, 'w', encoding='utf-8') as stream:
        json.dump(metadata, stream, indent=1, sort_keys=True, allow_nan=False)
        stream.write('\n')
    os.replace(tmp_weights, weights)
    os.replace(tmp_meta, meta)
    return stem


def read_checkpoint(path: PathLike, expected_format: str = FORMAT) -> Checkpoint:
    """
    Read a checkpoint's JSON and safetensors files; nothing in them is executed.

    Raises :class:`CheckpointNotFound` or :class:`CheckpointFormatError`.
    """
    stem = checkpoint_stem(path)
    weights = stem.parent / (stem.name + WEIGHTS_SUFFIX)
    meta = stem.parent / (stem.name + METADATA_SUFFIX)
    for file in (weights, meta):
        if not file.is_file():
            raise CheckpointNotFound(f'checkpoint file not found: {file}')
    try:
        with open(meta, 'r', encoding='utf-8') as stream:
            metadata = json.load(stream)
    except (ValueError, UnicodeDecodeError) as error:
        raise CheckpointFormatError(f'{meta}: not valid JSON ({error})') from None
    if not isinstance(metadata, dict) or metadata.get('format') != expected_format:
        found = metadata.get('format') if isinstance(metadata, dict) else type(metadata)
        raise CheckpointFormatError(
            f'{meta}: format is {found!r}, expected {expected_format!r}')
    with open(weights, 'rb') as stream:
        data = stream.read()
    if any(data.startswith(magic) for magic in _UNSAFE_MAGIC):
        raise CheckpointFormatError(
            f'{weights}: looks like a pickle or torch.save archive, not safetensors; refused '
            'without unpickling')
    try:
        tensors = safetensors.numpy.load(data)
    except (SafetensorError, ValueError, OSError, TypeError) as error:
        raise CheckpointFormatError(f'{weights}: not a valid safetensors file ({error})') from None
    recorded = metadata.get(CHECKSUM_KEY)
    if recorded is not None and recorded != hashlib.sha256(data).hexdigest():
        what = f' (the JSON is of iteration {metadata["iteration"]})' \
            if 'iteration' in metadata else ''
        raise CheckpointFormatError(
            f'{meta} was not written with {weights.name}{what}: the checksum it records does '
            'not match the weights file, so the two come from different saves (a torn pair, '
            'e.g. a crash between the two renames); refused')
    check_finite(tensors, weights)
    return Checkpoint(stem, metadata, tensors)


def check_finite(tensors: Mapping[str, np.ndarray], path: PathLike) -> None:
    """Raise :class:`CheckpointFormatError` naming the first non-finite or negative-var tensor."""
    for name in sorted(tensors):
        value = tensors[name]
        if not np.issubdtype(value.dtype, np.floating):
            continue
        bad = int(np.size(value) - np.count_nonzero(np.isfinite(value)))
        if bad:
            kinds = '/'.join(k for k, f in (('NaN', np.isnan), ('inf', np.isinf))
                             if np.any(f(value)))
            raise CheckpointFormatError(
                f'{path}: tensor {name!r} has {bad} non-finite value(s) ({kinds}) of '
                f'{np.size(value)}; refused')
        if name.endswith('normalizer.var') and np.any(value < 0):
            raise CheckpointFormatError(
                f'{path}: tensor {name!r} (a variance) has negative values; refused')


def spec_from_metadata(metadata: Mapping[str, Any], path: Optional[PathLike] = None
                       ) -> ModuleSpec:
    """Return the :class:`ModuleSpec` stored in a module checkpoint's metadata."""
    try:
        return ModuleSpec.from_json(metadata)
    except (KeyError, TypeError, ValueError) as error:
        raise CheckpointFormatError(f'{path}: invalid module metadata ({error})') from None


def shape_fits(found, expected) -> bool:
    """Whether a stored tensor shape is the expected one (a scalar may be stored as (1,))."""
    found, expected = tuple(found), tuple(expected)
    return found == expected or (expected == () and found == (1,))


def find_mismatches(spec: ModuleSpec, slot: TaskSlot) -> tuple[Mismatch, ...]:
    """List the fields in which ``spec`` does not fit ``slot``."""
    found = []
    for name, mine, theirs in (
            ('robot', spec.robot, slot.robot),
            ('kind', spec.kind, slot.kind),
            ('state_fields', tuple(spec.state_fields), tuple(slot.state_fields)),
            ('action_dim', spec.action_dim, slot.action_dim)):
        if mine != theirs:
            found.append(Mismatch(name, mine, theirs))
    return tuple(found)


def check_fits(spec: ModuleSpec, slot: TaskSlot, path: Optional[PathLike] = None) -> None:
    """Raise :class:`CheckpointMismatch` unless ``spec`` fits ``slot``, naming each field."""
    mismatches = find_mismatches(spec, slot)
    if not mismatches:
        return
    where = f'instance {slot.instance!r}' if slot.instance else 'the slot'
    if slot.task:
        where += f' of task {slot.task!r}'
    lines = [f'checkpoint {path} (module {spec.name!r}) does not fit {where}:']
    for field, mine, theirs in mismatches:
        if field == 'state_fields':
            missing = [f for f in theirs if f not in mine]
            extra = [f for f in mine if f not in theirs]
            detail = (f'  state fields: checkpoint has {len(mine)} {list(mine)}, task has '
                      f'{len(theirs)} {list(theirs)}')
            if missing or extra:
                detail += f' (missing {missing}, unexpected {extra})'
            else:
                detail += ' (same names, different order)'
            lines.append(detail)
        else:
            label = {'action_dim': 'action size'}.get(field, field)
            lines.append(f'  {label}: checkpoint {mine!r}, task {theirs!r}')
    raise CheckpointMismatch('\n'.join(lines), mismatches)


def module_metadata(spec: ModuleSpec, tensors: Mapping[str, np.ndarray],
                    config: Optional[Mapping[str, Any]] = None,
                    training: Optional[Mapping[str, Any]] = None,
                    critic: Optional[Mapping[str, Any]] = None) -> dict[str, Any]:
    """Build the JSON metadata of a module checkpoint."""
    data: dict[str, Any] = {'format': FORMAT, 'version': __version__}
    data.update(spec.to_json())
    data['weight'] = float(tensors['weight']) if 'weight' in tensors else 1.0
    data['normalization'] = {
        'mean': [float(v) for v in tensors['normalizer.mean']],
        'var': [float(v) for v in tensors['normalizer.var']],
        'count': float(tensors['normalizer.count']),
    }
    data['critic'] = dict(critic) if critic is not None else None
    data['config'] = dict(config) if config is not None else None
    data['training'] = dict(training) if training is not None else None
    return data
