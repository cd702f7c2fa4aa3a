"""What every benchmark shares: the common options, the repository on sys.path, the record.

    from _common import REPO, add_options, record     # bench/ is the script's own directory

`add_options(parser)` adds `--smoke` (a few seconds: every code path once, figures meaningless;
what the test of bench/ runs), `--json` (the figures as one JSON document on stdout) and
`--record AREA` (append the figures, with the command, machine, date and commit, to
`bench/results/AREA.json`, from which `tools/gen_docs.py` writes `docs/measured_AREA.md`).
"""
import datetime
import json
import os
import platform
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / 'bench' / 'results'
if str(REPO) not in sys.path:          # a checkout without `pip install -e .` runs too
    sys.path.insert(0, str(REPO))


def add_options(parser, figures=True):
    """--smoke; with figures (a bench that reports through `report`) --json, --record AREA."""
    parser.add_argument('--smoke', action='store_true',
                        help='a few seconds: every path once, figures meaningless (for the tests)')
    if not figures:
        return parser
    if '--json' not in parser._option_string_actions:
        parser.add_argument('--json', action='store_true', help='print the figures as JSON')
    parser.add_argument('--record', metavar='AREA',
                        help='append the figures to bench/results/AREA.json '
                             '(docs/measured_AREA.md after tools/gen_docs.py); not with --smoke')
    return parser


def cli_command(*args):
    """argv of `thermal-mgmt ARGS` in this interpreter."""
    return [sys.executable, '-m', 'thermal_mgmt.cli', *map(str, args)]


def descendants(pid):
    """PIDs of the live descendants of pid."""
    import psutil  # a dependency of dask's distributed, which the package needs
    try:
        return [child.pid for child in psutil.Process(pid).children(recursive=True)]
    except psutil.NoSuchProcess:
        return []


def alive(pid):
    """True if pid exists and is not a zombie."""
    import psutil
    try:
        return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def write_lap(path, duration_s):
    """A lap file of duration_s: 5 s at full load and 7000 rpm, then 2 s coasting at 5000 rpm."""
    import numpy as np

    from thermal_mgmt.model.lap import Lap
    from thermal_mgmt.model.lap import write_lap as write
    t = np.arange(0.0, duration_s + 1e-9, 0.5)
    full = (t % 7.0) < 5.0
    full[-1] = full[0]
    write(path, Lap(t, np.where(full, 7000.0, 5000.0), full), comment='bench lap')
    return path


def machine():
    """The machine a figure was measured on."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                cpu = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    system = f'{platform.system()} {platform.release()}, Python {platform.python_version()}'
    return {'cpus': os.cpu_count(), 'cpu': cpu, 'system': system}


def commit():
    """HEAD of the checkout the benchmark ran from, '+' if its tracked files were changed."""
    try:
        head = subprocess.run(['git', 'rev-parse', '--short=12', 'HEAD'], cwd=REPO, text=True,
                              capture_output=True, check=True).stdout.strip()
        dirty = subprocess.run(['git', 'diff', '--quiet', 'HEAD'], cwd=REPO).returncode != 0
    except (OSError, subprocess.CalledProcessError):
        return 'unknown'
    return head + ('+' if dirty else '')


_COMMIT_AT_START = commit()   # what the benchmark runs: an hour's run outlives commits


def record(area, bench, figures):
    """Append one run's figures to bench/results/AREA.json (the generated page's source)."""
    path = RESULTS / f'{area}.json'
    records = json.loads(path.read_text(encoding='utf-8')) if path.exists() else []
    records = [r for r in records if r['bench'] != bench]      # the newest run of each bench
    records.append({
        'bench': bench,
        'command': ' '.join([f'.venv/bin/python bench/{Path(sys.argv[0]).name}'] + sys.argv[1:]),
        'machine': machine(),
        'date': datetime.datetime.now(datetime.timezone.utc).strftime('%Y-%m-%d'),
        'commit': _COMMIT_AT_START,
        'figures': figures,
    })
    RESULTS.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(records, indent=2) + '\n', encoding='utf-8')
    return path


def flatten(figures, prefix=''):
    """{'a': {'b': 1}, 'c': [2, 3]} -> {'a.b': 1, 'c.0': 2, 'c.1': 3}: one row per figure."""
    if isinstance(figures, (list, tuple)):
        figures = dict(enumerate(figures))
    if not isinstance(figures, dict):
        return {prefix: figures}
    out = {}
    for key, value in figures.items():
        out.update(flatten(value, f'{prefix}.{key}' if prefix else str(key)))
    return out


def save(args, bench, figures):
    """With --record AREA: the figures (flattened) into bench/results/AREA.json."""
    if not args.record:
        return
    if args.smoke:
        raise SystemExit('bench: --record of a --smoke run: its figures mean nothing')
    print(f'recorded: {record(args.record, bench, flatten(figures)).relative_to(REPO)}',
          file=sys.stderr)


def report(args, bench, figures, text=None):
    """Print the figures (JSON with --json, else `text` or one line each) and save them."""
    if args.json:
        print(json.dumps(figures, indent=2))
    else:
        print(text if text is not None else '\n'.join(f'{k}: {v}' for k, v in figures.items()))
    save(args, bench, figures)
