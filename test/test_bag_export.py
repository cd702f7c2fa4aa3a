"""`bag export`: MDF4 read back by asammdf, CSV by pandas (and csv), Parquet by pyarrow."""
import datetime
import subprocess

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from asammdf import MDF
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Temperature
from std_msgs.msg import Bool, Float64, String

from conftest import cli_command
from thermal_mgmt import topics

T0 = 1_700_000_000_123_456_789
STEP_NS = 10_000_000
N = 30
# what the bag holds, written independently of the exporter: channel -> (unit, values, log times)
SPEED = [5000.0 + 17.25 * i for i in range(N)]
HEAD_C = [120.0 + 0.125 * i for i in range(N)]
LOAD = [i % 3 != 0 for i in range(N)]
# the flow arrives in pairs at one log time, as in a sim-time bag (log time = last /clock)
FLOW = [0.25 + 0.01 * i for i in range(N)]


def _stamp(ns):
    return Time(sec=ns // 10**9, nanosec=ns % 10**9)


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    from thermal_mgmt.bag import BagWriter
    path = tmp_path_factory.mktemp('export') / 'run'
    with BagWriter(path) as writer:
        writer.add_topic(topics.ENGINE_SPEED, 'std_msgs/msg/Float64')
        writer.add_topic(topics.HEAD_TEMPERATURE, 'sensor_msgs/msg/Temperature')
        writer.add_topic(topics.ENGINE_FULL_LOAD, 'std_msgs/msg/Bool')
        writer.add_topic(topics.PUMP_FLOW, 'std_msgs/msg/Float64')
        writer.add_topic(topics.CLOCK, 'rosgraph_msgs/msg/Clock')
        writer.add_topic(topics.ACTIVE_CONTROLLER, 'std_msgs/msg/String')
        writer.add_topic(topics.DIAGNOSTICS, 'diagnostic_msgs/msg/DiagnosticArray')
        writer.write_message(topics.ACTIVE_CONTROLLER, String(data='pid'), T0)
        for i in range(N):
            t = T0 + i * STEP_NS
            writer.write_message(topics.ENGINE_SPEED, Float64(data=SPEED[i]), t)
            msg = Temperature(temperature=HEAD_C[i], variance=0.5)
            msg.header.stamp = _stamp(t + 1)
            writer.write_message(topics.HEAD_TEMPERATURE, msg, t)
            writer.write_message(topics.ENGINE_FULL_LOAD, Bool(data=LOAD[i]), t)
            writer.write_message(topics.PUMP_FLOW, Float64(data=FLOW[i]), T0 + (i // 2) * STEP_NS)
            writer.write_message(topics.CLOCK, Clock(clock=_stamp(t)), t)
            writer.write_message(topics.DIAGNOSTICS, DiagnosticArray(), t)
    return path


def _export(bag, out, *extra):
    proc = subprocess.run([*cli_command('bag', 'export'), str(bag), '-o', str(out), *extra],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return proc


def test_mdf4_read_back_by_asammdf(bag, tmp_path):
    out = tmp_path / 'run.mf4'
    _export(bag, out, '--format', 'mdf4')
    with MDF(out) as mdf:
        start = mdf.header.start_time.astimezone(datetime.timezone.utc)
        assert start == datetime.datetime.fromtimestamp(T0 // 10**9, datetime.timezone.utc) \
            .replace(microsecond=(T0 % 10**9) // 1000)
        speed = mdf.get('/engine/speed/data')
        assert speed.unit == 'rpm'
        np.testing.assert_array_equal(speed.samples, SPEED)
        np.testing.assert_allclose(speed.timestamps, np.arange(N) * STEP_NS * 1e-9, atol=1e-12)
        head = mdf.get('/engine/cylinder_head_temperature/temperature')
        assert head.unit == 'degC'
        np.testing.assert_array_equal(head.samples, HEAD_C)
        stamp = mdf.get('/engine/cylinder_head_temperature/header/stamp')
        assert stamp.unit == 's'
        np.testing.assert_allclose(stamp.samples, (T0 + np.arange(N) * STEP_NS + 1) * 1e-9,
                                   rtol=0, atol=1e-6)
        load = mdf.get('/engine/full_load/data')
        np.testing.assert_array_equal(load.samples, np.array(LOAD, dtype=np.uint8))
        flow = mdf.get('/pump/flow/data')
        assert flow.unit == 'kg/s'
        np.testing.assert_array_equal(flow.samples, FLOW)
        np.testing.assert_allclose(flow.timestamps, np.arange(N) // 2 * STEP_NS * 1e-9,
                                   atol=1e-12)
        clock = mdf.get('/clock/clock')
        np.testing.assert_allclose(clock.samples, (T0 + np.arange(N) * STEP_NS) * 1e-9,
                                   rtol=0, atol=1e-6)
        names = set(mdf.channels_db)
    # strings and header-only messages are no channels
    assert not any(n.startswith(('/diagnostics', topics.ACTIVE_CONTROLLER)) for n in names)


def test_csv_read_by_pandas(bag, tmp_path):
    out = tmp_path / 'run.csv'
    proc = _export(bag, out)     # format from the suffix
    assert '/diagnostics' in proc.stdout      # named as not numeric
    frame = pd.read_csv(out)
    assert frame.columns[0] == '__time'
    speed = frame['/engine/speed/data [rpm]'].dropna()
    np.testing.assert_array_equal(speed.to_numpy(), SPEED)
    times = frame['__time'][speed.index].to_numpy()
    np.testing.assert_allclose(times, (T0 + np.arange(N) * STEP_NS) * 1e-9, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(
        frame['/engine/cylinder_head_temperature/temperature [degC]'].dropna(), HEAD_C)
    # every message of the paired topic is a row of its own, at its log time
    flow = frame['/pump/flow/data [kg/s]'].dropna()
    np.testing.assert_array_equal(flow.to_numpy(), FLOW)
    np.testing.assert_allclose(frame['__time'][flow.index].to_numpy(),
                               (T0 + np.arange(N) // 2 * STEP_NS) * 1e-9, rtol=0, atol=1e-6)
    assert frame['__time'].is_monotonic_increasing
    # the time column is exact to the nanosecond in the text
    first = out.read_text().splitlines()[1].split(',')[0]
    assert first == f'{T0 // 10**9}.{T0 % 10**9:09d}'


def test_parquet_units_and_values(bag, tmp_path):
    out = tmp_path / 'run.parquet'
    _export(bag, out, '--topics', topics.ENGINE_SPEED, topics.HEAD_TEMPERATURE)
    table = pq.read_table(out)
    assert table.schema.field('/engine/speed/data').metadata[b'unit'] == b'rpm'
    assert table.schema.field('/engine/cylinder_head_temperature/temperature') \
        .metadata[b'unit'] == b'degC'
    assert '/pump/flow/data' not in table.column_names
    log_ns = table.column('log_time_ns').to_numpy()
    np.testing.assert_array_equal(log_ns, T0 + np.arange(N) * STEP_NS)
    np.testing.assert_array_equal(table.column('/engine/speed/data').to_numpy(), SPEED)


@pytest.mark.parametrize('args, needle', [
    (['--format', 'xls'], '--format xls: allowed mdf4, csv, parquet'),
    (['--topics', '/nope'], '--topics: /nope not in'),
])
def test_bad_input_is_one_line(bag, tmp_path, args, needle):
    out = tmp_path / 'x.csv'
    proc = subprocess.run([*cli_command('bag', 'export'), str(bag), '-o', str(out), *args],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert needle in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not out.exists()
