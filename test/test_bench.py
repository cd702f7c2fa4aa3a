"""Every benchmark in bench/ runs in its smoke mode (seconds, figures meaningless), so none rots.

The figures are not judged here (the benchmarks print them; docs/performance.md says which
target each checks); what is: the script runs to the end, exits 0, and where it has --json,
stdout is one JSON document.
"""
import json
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / 'bench'
# script -> extra options of its smoke run; the ones that start ROS nodes are marked ros
SMOKE = {
    'bench_model.py': ('--json',),
    'bench_batch.py': (),
    'bench_detailed.py': (),
    'bench_floor.py': ('--json',),
    'bench_graph.py': ('--json',),
    'bench_live.py': ('--json',),
    'bench_orphans.py': (),
    'bench_recorder.py': (),
    'bench_stalls.py': ('--json', '--no-perf'),
    'bench_bag_read.py': (),
    'bench_command.py': ('--json',),
    'bench_fmi.py': (),
    'bench_soak.py': ('--json',),
    'bench_hil.py': ('--json',),
}
ROS = {'bench_command.py', 'bench_floor.py', 'bench_graph.py', 'bench_live.py', 'bench_orphans.py',
       'bench_recorder.py', 'bench_stalls.py', 'bench_soak.py', 'bench_hil.py'}


def test_every_bench_script_has_a_smoke_run():
    scripts = {p.name for p in BENCH.glob('bench_*.py')}
    assert scripts == set(SMOKE), 'add the new benchmark to SMOKE'


@pytest.mark.slow
@pytest.mark.parametrize('script', [
    pytest.param(name, marks=[pytest.mark.ros] if name in ROS else []) for name in SMOKE])
def test_bench_runs_in_smoke_mode(script, tmp_path):
    extra = SMOKE[script]
    proc = subprocess.run([sys.executable, str(BENCH / script), '--smoke', *extra],
                          capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert proc.returncode == 0, (proc.stdout[-1500:], proc.stderr[-3000:])
    if '--json' in extra:
        assert json.loads(proc.stdout)
