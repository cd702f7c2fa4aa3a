"""`run` reports the time of the whole command: from the process's start to its report."""
import json
import subprocess
import time

import pytest

from conftest import cli_command, write_test_lap


@pytest.mark.slow
@pytest.mark.ros
def test_reported_time_covers_the_whole_command(tmp_path):
    lap = write_test_lap(tmp_path / 'lap.csv', duration_s=5.0)
    t0 = time.monotonic()
    proc = subprocess.run(cli_command('run', '--controller', 'mechanical', '--lockstep', '--laps',
                                      1, '--lap', lap, '--bag', tmp_path / 'bag', '--json'),
                          capture_output=True, text=True, timeout=300)
    elapsed = time.monotonic() - t0
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout)
    # the launcher's own span (start-up, laps, stop, metrics) lies within the command, which
    # also holds the interpreter's start and imports; the kernel counts starts in 10 ms ticks
    assert out['startup_s'] + out['run_s'] <= out['wall_s'] <= out['command_s'] + 0.01
    assert out['command_s'] <= elapsed + 0.01
    assert out['command_s'] - out['wall_s'] > 0.05    # python and the CLI's imports
