"""The bag verbs (info, check, reindex, convert) and every tool on damaged and bad bags."""

import json
import pathlib
import shutil
import subprocess

from can_bag import BagWriter, open_bag, TopicMetadata, WriterOptions
from can_bag.cli import main as bag
from can_msgs.msg import Action, StepReward
from can_policy.offline.bag_train import main as train_from_bags
from mcap.reader import make_reader, SeekingReader
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.rosbag2 import Reader as RosbagsReader
import rosproc
import zstandard

STEPS = 300


def _write(path: pathlib.Path, compression: str = 'zstd') -> pathlib.Path:
    options = WriterOptions(chunk_size=4096, compression=compression, flush_interval_s=0)
    with BagWriter(path, options) as writer:
        writer.add_topic(TopicMetadata('/can/action', 'can_msgs/msg/Action'))
        writer.add_topic(TopicMetadata('/can/reward', 'can_msgs/msg/StepReward'))
        for k in range(STEPS):
            writer.write('/can/action', serialize_message(Action(step=k, action=[0.1, 0.2])),
                         10**18 + 2 * k)
            writer.write('/can/reward', serialize_message(StepReward(step=k, total=1.0)),
                         10**18 + 2 * k + 1)
    return path


def _chunk_offsets(mcap: pathlib.Path) -> list:
    with open(mcap, 'rb') as stream:
        return [c.chunk_start_offset for c in SeekingReader(stream).get_summary().chunk_indexes]


def _flip(mcap: pathlib.Path, at: int) -> None:
    data = bytearray(mcap.read_bytes())
    data[at] ^= 0x10
    mcap.write_bytes(bytes(data))


def _flip_in_chunk(mcap: pathlib.Path, index: int, at: int) -> None:
    """
    Flip a bit ``at`` bytes into chunk ``index``, or after it: the first that alters data.

    About 1 % of single-bit flips in zstd data decompress to the very same records (a CI run
    drew one: the serialized messages' padding bytes differ from run to run, so the compressed
    bytes do): such a bag is intact, and ``bag check`` rightly calls it OK.
    """
    with open(mcap, 'rb') as stream:
        chunk = SeekingReader(stream).get_summary().chunk_indexes[index]
    begin = chunk.chunk_start_offset + chunk.chunk_length - chunk.compressed_size
    data = mcap.read_bytes()
    original = data[begin:begin + chunk.compressed_size]
    for offset in range(chunk.chunk_start_offset + at, begin + chunk.compressed_size):
        flipped = bytearray(original)
        flipped[offset - begin] ^= 0x10
        if chunk.compression == 'zstd':
            try:
                same = zstandard.ZstdDecompressor().decompress(
                    bytes(flipped), max_output_size=chunk.uncompressed_size) == \
                    zstandard.ZstdDecompressor().decompress(
                        original, max_output_size=chunk.uncompressed_size)
            except zstandard.ZstdError:
                same = False
            if same:
                continue
        _flip(mcap, offset)
        return
    raise AssertionError(f'no bit of chunk {index} of {mcap} alters its records')


@pytest.fixture
def bags(tmp_path):
    """Bags of each kind, made here: good, cut, bit-flipped (zstd, none), empty, junk."""
    out = {'good': _write(tmp_path / 'good')}
    cut = _write(tmp_path / 'cut')
    (cut / 'metadata.yaml').unlink()
    mcap = cut / 'cut_0.mcap'
    mcap.write_bytes(mcap.read_bytes()[:mcap.stat().st_size // 2])
    out['cut'] = cut
    for compression in ('zstd', 'none'):
        flipped = _write(tmp_path / f'flip_{compression}', compression)
        mcap = flipped / f'flip_{compression}_0.mcap'
        _flip_in_chunk(mcap, 2, 200)
        out[f'flip_{compression}'] = flipped
    empty = tmp_path / 'empty'
    empty.mkdir()
    (empty / 'empty_0.mcap').write_bytes(b'')
    out['empty'] = empty
    only_meta = tmp_path / 'only_meta'
    only_meta.mkdir()
    shutil.copy(out['good'] / 'metadata.yaml', only_meta / 'metadata.yaml')
    out['only_meta'] = only_meta
    junk = tmp_path / 'junk'
    junk.mkdir()
    (junk / 'junk_0.mcap').write_bytes(bytes(range(256)) * 40)
    (junk / 'metadata.yaml').write_text('rosbag2_bagfile_information: [unclosed\n')
    out['junk'] = junk
    out['missing'] = tmp_path / 'no_such_bag'
    return out


def _run(capsys, *argv) -> tuple:
    code = bag(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_info_prints_what_ros2_bag_info_prints(bags, capsys):
    code, out, _ = _run(capsys, 'info', str(bags['good']))
    assert code == 0
    lines = out.splitlines()
    assert [line.split(':')[0] for line in lines if line and not line.startswith(' ')] == [
        'Files', 'Bag size', 'Storage id', 'ROS Distro', 'Duration', 'Start', 'End',
        'Messages', 'Compression', 'Topic information', 'Service', 'Service information']
    assert f'Messages:          {2 * STEPS}' in out and 'Duration:          0.000000599s' in out
    assert (f'Topic: /can/action | Type: can_msgs/msg/Action | Count: {STEPS} | '
            'Serialization Format: cdr') in out
    code, out, _ = _run(capsys, 'info', '--json', str(bags['good']))
    data = json.loads(out)
    assert data['message_count'] == 2 * STEPS and data['compression']['chunks'] == ['zstd']
    assert {t['name']: t['count'] for t in data['topics']} == {'/can/action': STEPS,
                                                               '/can/reward': STEPS}


def test_check_finds_the_flipped_bit_that_played_silently(bags, capsys):
    assert _run(capsys, 'check', str(bags['good']))[0] == 0
    for kind in ('flip_none', 'flip_zstd'):
        offset = _chunk_offsets(bags[kind] / f'{kind}_0.mcap')[2]
        code, out, _ = _run(capsys, 'check', str(bags[kind]))
        assert code == 1, out
        # One line naming the file, the byte offset and the topics the chunk held.
        assert f'{kind}_0.mcap: damaged record at byte {offset} skipped' in out, out
        assert '/can/action' in out and '/can/reward' in out
    code, out, _ = _run(capsys, 'check', str(bags['cut']))
    assert code == 1 and 'truncated' in out


def test_readers_skip_the_damaged_chunk_with_a_warning(bags):
    """The reader no longer hands out the messages of a chunk whose CRC differs."""
    lines = []
    reader = open_bag(bags['flip_none'])
    reader.on_warning = lines.append
    steps = [deserialize_message(m.data, Action).step
             for m in reader.messages(topics=['/can/action'])]
    assert len(lines) == 1 and 'CRC' in lines[0] and '/can/action' in lines[0]
    assert 0 < len(steps) < STEPS and steps == sorted(steps)
    assert set(steps) <= set(range(STEPS))  # no altered value got through


def test_reindex_repairs_a_cut_bag_for_other_readers(bags, capsys):
    code, out, _ = _run(capsys, 'reindex', str(bags['cut']))
    assert code == 0 and 'wrote' in out
    assert (bags['cut'] / 'cut_0.mcap.truncated').is_file()
    with RosbagsReader(bags['cut']) as reader:
        assert 0 < reader.message_count == sum(1 for _ in reader.messages()) < 2 * STEPS


def test_convert_round_trips_sqlite3_filters_merges_and_splits(bags, tmp_path, capsys):
    db = tmp_path / 'as_sqlite'
    code, out, _ = _run(capsys, 'convert', '-i', str(bags['good']), '-o', str(db),
                        '--storage', 'sqlite3', '--exclude', 'reward')
    assert code == 0, out
    with RosbagsReader(db) as reader:
        assert [c.topic for c in reader.connections] == ['/can/action']
        assert reader.message_count == STEPS
    merged = tmp_path / 'merged'
    code, out, _ = _run(capsys, 'convert', '-i', str(db), '-i', str(bags['good']), '-o',
                        str(merged), '--max-bag-size', '6000', '--compression', 'none')
    assert code == 0, out
    files = sorted(merged.glob('*.mcap'))
    assert len(files) >= 2
    assert open_bag(merged).message_counts == {'/can/action': 2 * STEPS, '/can/reward': STEPS}
    with RosbagsReader(merged) as reader:
        assert sum(1 for _ in reader.messages()) == 3 * STEPS
    total = 0
    for path in files:
        with open(path, 'rb') as stream:
            total += sum(1 for _ in make_reader(stream).iter_messages())
    assert total == 3 * STEPS


@pytest.mark.parametrize('verb', ['info', 'check', 'reindex', 'convert'])
def test_every_verb_gives_one_line_on_bad_input(bags, verb, tmp_path, capsys):
    for kind in ('cut', 'flip_zstd', 'flip_none', 'empty', 'only_meta', 'junk', 'missing'):
        argv = [verb, str(bags[kind])] if verb != 'convert' else [
            verb, '-i', str(bags[kind]), '-o', str(tmp_path / f'out_{kind}')]
        code, out, err = _run(capsys, *argv)
        assert 'Traceback' not in out + err
        if code == 2:  # one error line (after any warnings on what was read around)
            errors = [line for line in err.splitlines() if ': warning: ' not in line]
            assert len(errors) == 1 and errors[0].startswith(f'bag {verb}: '), (kind, err)
        else:
            assert code in (0, 1), (kind, code, out, err)


def test_train_from_bags_gives_one_line_on_bad_input(bags, tmp_path, capsys):
    for kind in ('cut', 'flip_zstd', 'empty', 'only_meta', 'junk', 'missing', 'good'):
        code = train_from_bags(['--task', 'point_mass:reach', '--init', 'point_mass_base',
                                '--bags', str(bags[kind]), '--out', str(tmp_path / kind)])
        captured = capsys.readouterr()
        assert code == 2 and 'Traceback' not in captured.err, (kind, captured.err)
        errors = [line for line in captured.err.splitlines() if 'warning' not in line]
        assert len(errors) == 1 and errors[0].startswith('train_from_bags: '), captured.err


@pytest.mark.ros
def test_installed_bag_and_player_on_a_damaged_bag(bags):
    out = subprocess.run([rosproc.executable('can_bag', 'bag'), 'check', str(bags['flip_zstd'])],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 1 and 'damaged record' in out.stdout and not out.stderr
    player = rosproc.start('can_bag', 'player', '-p', f'bag:={bags["flip_zstd"]}',
                           '-p', 'rate:=1000.0')
    code, out, err = rosproc.finish(player, timeout=60)
    assert code == 0 and 'Traceback' not in out + err, err
    assert 'damaged record at byte' in err and 'played' in err
    assert f'played {2 * STEPS} messages' not in err
