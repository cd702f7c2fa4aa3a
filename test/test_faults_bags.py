"""Damaged bags: truncated at 50 offsets and with seeded byte flips.

`bag info`, `analyze` and `plot` either work on what is intact (then give the intact bag's
answer) or print one line and exit 2; `play` likewise in its own process; `bag recover` keeps
every message of every chunk that lies wholly before the damage, counted independently from the
undamaged file with the `mcap` library's own chunk reader.
"""
import contextlib
import functools
import io
import json
import random
import shutil
import subprocess

import pytest
from mcap.data_stream import ReadDataStream
from mcap.reader import SeekingReader
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType

from conftest import REPO, cli_command
from thermal_mgmt.bag import BagWriter, open_bag, recover_bag
from thermal_mgmt.bag.errors import BagError
from thermal_mgmt.cli import main as cli_main

SAMPLE = REPO / 'bags' / 'sample_lap'
SAMPLE_FILE = SAMPLE / 'sample_lap_0.mcap'
SHORT_S = 8.0               # the truncation bag: the sample's first seconds, in small chunks
SHORT_CHUNK_BYTES = 16 * 1024
OFFSETS = 50
FLIP_SEEDS = range(8)
FLIPS_PER_BAG = 8


def _chunk_table(path):
    """[(start offset, end offset, messages)] of every chunk, read with mcap's own reader."""
    table = []
    with open(path, 'rb') as f:
        summary = SeekingReader(f).get_summary()
        for index in summary.chunk_indexes:
            f.seek(index.chunk_start_offset + 1 + 8)
            chunk = Chunk.read(ReadDataStream(f))
            count = sum(isinstance(r, Message) for r in breakup_chunk(chunk, validate_crc=True))
            table.append((index.chunk_start_offset,
                          index.chunk_start_offset + index.chunk_length, count))
    return table


def _file_messages(path):
    """(channel topic, log time, publish time, data) of every message in file order (mcap)."""
    out, topics = [], {}
    with open(path, 'rb') as f:
        for record in StreamReader(f, validate_crcs=True).records:
            if hasattr(record, 'topic') and hasattr(record, 'message_encoding'):
                topics[record.id] = record.topic
            elif isinstance(record, Message):
                out.append((topics[record.channel_id], record.log_time, record.publish_time,
                            record.data))
    return out


def _intact_before(table, offset):
    """Messages in the chunks that end at or before `offset`."""
    return sum(n for _, end, n in table if end <= offset)


def _run(argv):
    """(exit code, stdout, stderr) of the CLI in this process; anything escaping main fails."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = cli_main(argv)
        except SystemExit as exc:
            code = exc.code
    return code, out.getvalue(), err.getvalue()


def _one_line_exit_2(code, err, command):
    assert code == 2, f'{command}: exit {code}, stderr {err!r}'
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f'thermal-mgmt {command}: error: '), lines
    assert 'Traceback' not in err


@pytest.fixture(scope='module')
def short_bag(tmp_path_factory):
    """The sample's first SHORT_S seconds, zstd, in small chunks: many chunk boundaries."""
    path = tmp_path_factory.mktemp('short') / 'short'
    with open_bag(SAMPLE) as sample:
        end = sample.start_ns + int(SHORT_S * 1e9)
        with BagWriter(path, chunk_size=SHORT_CHUNK_BYTES,
                       compression=CompressionType.ZSTD) as writer:
            for t in sample.topics():
                writer.add_topic(t.name, t.type, t.offered_qos_profiles, type_hash=t.type_hash)
            for m in sample.messages(log_time_order=False):
                if m.log_time_ns < end:
                    writer.write(m.topic, m.data, m.log_time_ns, m.publish_time_ns)
    file = path / 'short_0.mcap'
    return file, file.read_bytes(), _chunk_table(file), _file_messages(file)


def _damaged_copy(tmp_path, name, data):
    bag = tmp_path / name
    bag.mkdir()
    (bag / f'{name}_0.mcap').write_bytes(data)
    return bag


@pytest.mark.slow
def test_truncated_at_50_offsets(short_bag, tmp_path):
    file, data, table, messages = short_bag
    assert len(table) > 20   # the offsets fall between and inside many chunks
    offsets = [round(i * len(data) / OFFSETS) for i in range(OFFSETS)]
    for k, offset in enumerate(offsets):
        bag = _damaged_copy(tmp_path, f'cut{k}', data[:offset])
        for argv in (['bag', 'info', bag], ['analyze', bag],
                     ['plot', bag, '-o', tmp_path / f'cut{k}.png']):
            code, _, err = _run([str(a) for a in argv])
            _one_line_exit_2(code, err, argv[0])
        assert not (tmp_path / f'cut{k}.png').exists()
        before = _intact_before(table, offset)
        if offset < 8:   # not even the magic: nothing to recover, one line
            code, _, err = _run(['bag', 'recover', str(bag)])
            _one_line_exit_2(code, err, 'bag')
            continue
        result = recover_bag(bag)
        kept = _file_messages(bag / f'cut{k}_0.mcap')
        # every complete chunk before the cut, nothing else, byte for byte
        assert len(kept) == before, (offset, len(kept), before)
        assert kept == messages[:before]
        assert result.message_count == before
        assert (bag / f'cut{k}_0.mcap.orig').read_bytes() == data[:offset]   # original kept


def _flipped(data, seed):
    rng = random.Random(seed)
    damaged = bytearray(data)
    positions = sorted(rng.randrange(8, len(data) - 8) for _ in range(FLIPS_PER_BAG))
    for p in positions:
        damaged[p] ^= 1 << rng.randrange(8)
    return bytes(damaged), positions[0]


@pytest.fixture(scope='module')
def sample_answers(tmp_path_factory):
    """The undamaged sample's `bag info --json` and `analyze --json`."""
    answers = {}
    for argv in (['bag', 'info', '--json'], ['analyze', '--json']):
        code, out, _ = _run(argv + [str(SAMPLE)])
        assert code == 0
        answers[argv[0]] = json.loads(out)
    return answers


def _comparable(payload, bag):
    """A JSON answer without the fields that name the bag's path."""
    text = json.dumps(payload).replace(str(bag), '<bag>').replace(str(SAMPLE), '<bag>')
    return json.loads(text.replace('sample_lap_0.mcap', '<file>')
                      .replace(f'{bag.name}_0.mcap', '<file>'))


@pytest.mark.slow
@pytest.mark.parametrize('seed', FLIP_SEEDS)
def test_flipped_bytes(seed, tmp_path, sample_answers):
    data = SAMPLE_FILE.read_bytes()
    damaged, first = _flipped(data, seed)
    bag = _damaged_copy(tmp_path, f'flip{seed}', damaged)
    for argv, key in ((['bag', 'info', '--json'], 'bag'), (['analyze', '--json'], 'analyze')):
        code, out, err = _run(argv + [str(bag)])
        if code == 0:    # what it read was intact: the intact bag's answer
            got = _comparable(json.loads(out), bag)
            want = _comparable(sample_answers[key], SAMPLE)
            if key == 'bag':
                got.pop('size_bytes'), want.pop('size_bytes')
            assert got == want
        else:
            _one_line_exit_2(code, err, argv[0])
    png = tmp_path / 'flip.png'
    code, _, err = _run(['plot', str(bag), '-o', str(png)])
    assert png.exists() if code == 0 else (_one_line_exit_2(code, err, 'plot') or
                                           not png.exists())
    before = _intact_before(_sample_chunks(), first)
    result = recover_bag(bag)
    kept = _file_messages(bag / f'flip{seed}_0.mcap')
    assert len(kept) >= before, (first, len(kept), before)
    assert kept == _sample_messages()[:len(kept)]   # what it kept is the original, in order
    assert result.message_count == len(kept)


@functools.cache
def _sample_messages():
    return _file_messages(SAMPLE_FILE)


@functools.cache
def _sample_chunks():
    return _chunk_table(SAMPLE_FILE)


@pytest.mark.slow
@pytest.mark.ros
@pytest.mark.parametrize('damage', ['cut', 'flip'])
def test_play_damaged(damage, tmp_path, short_bag):
    """`play` in its own process: one line and exit 2 at the damage, no traceback."""
    file, data, _, _ = short_bag
    if damage == 'cut':
        damaged = data[:len(data) // 2]
    else:
        damaged, _ = _flipped(data, 1)
    bag = _damaged_copy(tmp_path, damage, damaged)
    proc = subprocess.run(cli_command('play', bag, '--rate', '50', '--quiet', '--nice', '0'),
                          capture_output=True, text=True, timeout=120, cwd=REPO)
    if proc.returncode == 0:
        assert damage == 'flip'   # a truncated file has no summary: never playable as is
    else:
        _one_line_exit_2(proc.returncode, proc.stderr, 'play')


def test_damage_error_is_a_bag_error(short_bag, tmp_path):
    """The reader raises the bag package's error (a UserError) for a damaged chunk."""
    _, data, table, _ = short_bag
    start, end, _ = table[len(table) // 2]
    damaged = bytearray(data)
    damaged[(start + end) // 2] ^= 0xFF
    bag = _damaged_copy(tmp_path, 'mid', bytes(damaged))
    with open_bag(bag) as b, pytest.raises(BagError, match='is damaged'):
        for _ in b.messages():
            pass
    shutil.rmtree(bag)
