"""What the subcommands print and write: metric tables, JSON, CSV text, progress bars."""
import csv
import io
import json
import os
import sys

from thermal_mgmt.model.metrics import METRIC_KEYS

# `simulate --csv`: the lumped columns (the detailed plant adds one per position)
CSV_COLUMNS = ('time_s', 'speed_rpm', 'full_load', 'target_k', 'temperature_k',
               'water_temperature_k', 'heat_flow_w', 'flow_kg_s', 'command_kg_s',
               'nominal_flow_kg_s')


def format_metrics(metrics, extra=()):
    """A two-column table of the metrics schema (plus extra (key, value) rows)."""
    rows = [(key, metrics[key]) for key in METRIC_KEYS if key in metrics] + list(extra)
    width = max(len(key) for key, _ in rows)
    return '\n'.join(f'{key:<{width}}  {value:.4g}' if isinstance(value, float) else
                     f'{key:<{width}}  {value}' for key, value in rows)


def print_json(payload):
    """Print a JSON document (sorted keys, stable for scripts; full precision)."""
    print(json.dumps(payload, indent=2, sort_keys=True))


def csv_text(columns, rows):
    """CSV text: header, then rows (sequences), floats with full precision."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator='\n')
    writer.writerow(columns)
    for row in rows:
        writer.writerow([v if isinstance(v, str) else repr(float(v)) for v in row])
    return buffer.getvalue()


def progress(total, label, unit='set'):
    """A tqdm bar on stderr: shown on a terminal, or with THERMAL_MGMT_PROGRESS=1."""
    if not (sys.stderr.isatty() or os.environ.get('THERMAL_MGMT_PROGRESS') == '1'):
        return _NoBar()
    from tqdm import tqdm
    return tqdm(total=total, desc=label, unit=unit, file=sys.stderr, leave=False,
                dynamic_ncols=True)


class _NoBar:
    """The part of a tqdm bar the commands use, for no bar: tqdm's import is 40 ms of start."""

    def __enter__(self):
        return self

    def __exit__(self, *_):
        return False

    def update(self, n=1):
        """Count nothing."""
