"""A disk that fills while a lock-step run records (a small tmpfs the test mounts).

The run ends with one line naming the bag file and the cause and a non-zero exit, no traceback;
every message written before the failure reads with `rosbags` (an independent reader) and with
`bag recover`, the recorded steps form an unbroken prefix of the run; nothing is left running.
"""
import os
import subprocess
from pathlib import Path

import pytest
from rosbags.rosbag2 import Reader

from conftest import alive, cli_command, write_test_lap
from thermal_mgmt import topics
from thermal_mgmt.bag import open_bag
from thermal_mgmt.bag.writer import RESERVE_FILE
from thermal_mgmt.cli import main as cli_main
from thermal_mgmt.model.params import load_config
from thermal_mgmt.paths import default_config_path

TMPFS_BYTES = 2 * 1024 * 1024   # fills after about 25 s of a lock-step run, uncompressed
RUN_TIMEOUT_S = 180
HEAD = topics.HEAD_TEMPERATURE


@pytest.fixture
def small_disk(tmp_path):
    """A 2 MiB tmpfs under tmp_path, unmounted at teardown."""
    if os.geteuid() != 0:
        pytest.skip('mounting a tmpfs needs root')
    mount = tmp_path / 'disk'
    mount.mkdir()
    subprocess.run(['mount', '-t', 'tmpfs', '-o', f'size={TMPFS_BYTES}', 'tmpfs', str(mount)],
                   check=True)
    try:
        yield mount
    finally:
        subprocess.run(['umount', '-l', str(mount)], check=False)


def _session_members(sid):
    """Live processes of session `sid` (the run and everything it started)."""
    out = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / 'stat').read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == sid and alive(int(entry.name)):
            out.append(int(entry.name))
    return out


@pytest.mark.slow
@pytest.mark.ros
def test_disk_full_while_recording(small_disk, tmp_path, spawned):
    lap = write_test_lap(tmp_path / 'lap.csv', duration_s=20.0)
    bag = small_disk / 'bag'
    proc = spawned.start(cli_command('run', '--controller', 'pid', '--lockstep', '--lap', lap,
                                     '--laps', 10, '--bag', bag, '--quiet'), text=True)
    _, err = proc.communicate(timeout=RUN_TIMEOUT_S)
    assert proc.returncode == 1, err[-2000:]
    assert 'Traceback' not in err
    failed = [line for line in err.splitlines() if line.startswith('FAILED:')]
    assert len(failed) == 1, err[-2000:]
    assert f'{bag}/bag_0.mcap' in failed[0] and 'No space left on device' in failed[0]
    assert _session_members(proc.pid) == []   # the run, its nodes and its reaper are gone

    # the bag is closed: every reader opens it as it is, on the full disk
    assert sorted(p.name for p in bag.iterdir()) == ['bag_0.mcap', 'metadata.yaml']
    assert not (bag / RESERVE_FILE).exists()
    with open_bag(bag) as b:
        ours = b.message_count
        stamps = [msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
                  for _, msg in b.decoded([HEAD], log_time_order=False)]
    with Reader(bag) as reader:
        theirs = sum(1 for _ in reader.messages())
        theirs_head = sum(1 for c, _, _ in reader.messages() if c.topic == HEAD)
    assert ours == theirs > 1000
    assert theirs_head == len(stamps)
    # lock-step: one head temperature per step, so an unbroken prefix has no gap in it
    period_ns = round(load_config(default_config_path()).control.period_s * 1e9)
    gaps = {b - a for a, b in zip(stamps, stamps[1:])}
    assert gaps == {period_ns}, sorted(gaps)[:5]
    # the run stopped well before its 10 laps: the disk, not the end, ended it
    assert stamps[-1] - stamps[0] < 100e9

    before = (bag / 'bag_0.mcap').read_bytes()
    assert cli_main(['bag', 'recover', str(bag)]) == 0   # complete: nothing to repair
    assert (bag / 'bag_0.mcap').read_bytes() == before
    with open_bag(bag) as b:
        assert b.message_count == ours
