"""`run --plot`'s figure by a worker process (cli.plot_worker): the figure `plot BAG` draws, the
same one-line errors, and no worker left behind.
"""
import os
import subprocess
from pathlib import Path

import psutil
import pytest

from conftest import cli_command, write_test_lap
from thermal_mgmt.cli.plot_worker import PlotWorker
from thermal_mgmt.errors import UserError

SAMPLE = Path(__file__).resolve().parents[1] / 'bags' / 'sample_lap'
TAG_ENV = 'THERMAL_MGMT_TEST_TAG'


def _workers(tag):
    """Live plot workers started under the environment tag `tag` (not another test's)."""
    found = []
    for p in psutil.process_iter(['cmdline']):
        if 'thermal_mgmt.cli.plot_worker' not in ' '.join(p.info['cmdline'] or ()):
            continue
        try:
            if p.environ().get(TAG_ENV) == tag and p.status() != psutil.STATUS_ZOMBIE:
                found.append(p)
        except psutil.Error:
            pass
    return found


@pytest.mark.slow
def test_the_worker_draws_what_plot_draws_and_refuses_as_it_does(tmp_path):
    by_plot = tmp_path / 'plot.png'
    done = subprocess.run(cli_command('plot', SAMPLE, '--output', by_plot), capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    with PlotWorker() as worker:
        worker.draw(SAMPLE, tmp_path / 'worker.png')
        assert (tmp_path / 'worker.png').read_bytes() == by_plot.read_bytes()
        with pytest.raises(UserError, match='does not exist'):
            worker.draw(SAMPLE, tmp_path / 'missing' / 'x.png')
        with pytest.raises(UserError, match='no_such_bag'):
            worker.draw(tmp_path / 'no_such_bag', tmp_path / 'y.png')
        worker.draw(SAMPLE, tmp_path / 'again.png')      # still serving after the errors
        pid = worker.proc.pid
    assert not psutil.pid_exists(pid) or psutil.Process(pid).status() == psutil.STATUS_ZOMBIE
    assert sorted(p.name for p in tmp_path.iterdir()) == ['again.png', 'plot.png', 'worker.png']


@pytest.mark.slow
@pytest.mark.ros
def test_run_with_a_plot_it_cannot_write_keeps_the_bag_and_says_one_line(tmp_path):
    lap = write_test_lap(tmp_path / 'lap.csv', duration_s=5.0)
    bag = tmp_path / 'bag'
    done = subprocess.run(cli_command('run', '--lockstep', '--controller', 'pid', '--lap', lap,
                                      '--laps', 1, '--bag', bag, '--quiet',
                                      '--plot', tmp_path / 'missing' / 'run.png'),
                          capture_output=True, text=True, timeout=300,
                          env=dict(os.environ, **{TAG_ENV: str(tmp_path)}))
    assert done.returncode == 2
    errors = [line for line in done.stderr.splitlines() if 'error' in line]
    assert errors == [f'thermal-mgmt run: error: {tmp_path / "missing" / "run.png"}: directory '
                      f'{tmp_path / "missing"} does not exist'], done.stderr
    assert 'Traceback' not in done.stderr
    assert 'metrics of the last lap' in done.stdout      # the report came first
    check = subprocess.run(cli_command('bag', 'info', bag), capture_output=True, text=True,
                           timeout=120)
    assert check.returncode == 0, check.stderr
    assert not _workers(str(tmp_path))
