"""Bags to the formats HIL and log tools read: MDF4 (asammdf), CSV (PlotJuggler, pandas), Parquet.

A *channel* is one numeric field of one topic, named `<topic>/<field path>` as PlotJuggler names
ROS fields (`/engine/speed/data`, `/engine/cylinder_head_temperature/temperature`,
`/engine/cylinder_head_temperature/header/stamp`). Numeric fields are the message's floats,
integers and booleans (1/0) and its `builtin_interfaces/Time`/`Duration` fields (seconds),
found by rosidl introspection, so any message type installed here is exported, not only ours;
strings, arrays and sequences are not. A topic is exported when its message has a numeric field
outside a nested `std_msgs/Header` (so `/diagnostics`, whose only number is its header stamp, is
not; `/clock` and `/pump/flow_stamp` are). Every sample keeps the message's log time (the time
rosbag2 and PlotJuggler put on it: with sim time, the sim time of the last /clock before it).

Units: `std_msgs/Float64` carries none, so the topic fixes it (`topics.py`: rpm, W, kg/s);
`sensor_msgs/Temperature` is degC by its definition (variance degC^2); times are s; a field
with no known unit has ''. Layouts:

- MDF4: one channel group per topic with its own time master (s since the bag's start, which is
  the file header's start time), each channel with its unit; the group comment is the topic and
  its type.
- CSV: `__time` (s since the epoch, log time, exact to the ns) then one column per channel, its
  unit in brackets (`/engine/speed/data [rpm]`); one row per log time, empty cells where a topic
  has no message then. A topic with several messages at one log time (sim-time bags) fills as
  many rows at that time, in recorded order, so every message is one row of its columns.
- Parquet: the CSV's table, nulls for the empty cells, `__time` as float64 s and `log_time_ns`
  as int64, each channel's unit in its field metadata (`unit`).
"""
import datetime
from dataclasses import dataclass, field

import numpy as np

from thermal_mgmt import topics
from thermal_mgmt.bag import msgdefs
from thermal_mgmt.bag.errors import BagError, UnknownTypeError

SUFFIXES = {'.mf4': 'mdf4', '.mdf': 'mdf4', '.csv': 'csv', '.parquet': 'parquet'}
TIME_COLUMN = '__time'
LOG_TIME_COLUMN = 'log_time_ns'
_INTEGERS = {'int8', 'uint8', 'int16', 'uint16', 'int32', 'uint32', 'int64', 'uint64', 'octet',
             'char', 'byte'}
_FLOATS = {'double', 'float', 'float64', 'float32', 'long double'}
_TIMES = {'builtin_interfaces/Time', 'builtin_interfaces/Duration'}
_HEADER = 'std_msgs/Header'
_CELSIUS = {('sensor_msgs/msg/Temperature', 'temperature'): 'degC',
            ('sensor_msgs/msg/Temperature', 'variance'): 'degC^2'}
# std_msgs/Float64 topics of the graph: the unit each topic's definition in topics.py states
_FLOAT64_UNITS = {topics.ENGINE_SPEED: 'rpm', topics.HEAT_FLOW: 'W', topics.PUMP_FLOW: 'kg/s',
                  topics.PUMP_COMMAND: 'kg/s', topics.NOMINAL_FLOW: 'kg/s'}


def float64_unit(topic):
    """The unit of a std_msgs/Float64 topic of the graph ('' for a topic not ours)."""
    if topic in _FLOAT64_UNITS:
        return _FLOAT64_UNITS[topic]
    if topic.startswith(topics.HEAT_FLOW + '/'):
        return 'W'             # topics.region_heat_flow_topic
    if topic.startswith('/controller/') and topic.endswith('/flow_command'):
        return 'kg/s'          # topics.candidate_command_topic
    return ''


@dataclass
class Channel:
    """One exported field: name, unit, and its samples (values and log times, ns)."""

    name: str
    unit: str
    path: tuple
    kind: str                      # 'float', 'int', 'bool' or 'time'
    values: list = field(default_factory=list)


@dataclass
class TopicData:
    """The channels of one topic and the log times of its messages."""

    topic: str
    type: str
    channels: list
    times_ns: list = field(default_factory=list)


def _kind(type_text):
    if type_text in _FLOATS:
        return 'float'
    if type_text in _INTEGERS:
        return 'int'
    if type_text == 'boolean':
        return 'bool'
    if type_text in _TIMES:
        return 'time'
    return None


def numeric_fields(msg_class, prefix=(), in_header=False):
    """(field path, kind, inside a nested Header) of every numeric field of a message class."""
    found = []
    for name, type_text in msg_class.get_fields_and_field_types().items():
        path = prefix + (name,)
        kind = _kind(type_text)
        if kind is not None:
            found.append((path, kind, in_header))
        elif '/' in type_text and '<' not in type_text and '[' not in type_text:
            nested = msgdefs.message_class(type_text)
            found += numeric_fields(nested, path, in_header or type_text == _HEADER)
    return found


def _unit(topic, type_name, path, kind):
    if kind == 'time':
        return 's'
    if type_name == 'std_msgs/msg/Float64':
        return float64_unit(topic)
    return _CELSIUS.get((type_name, '/'.join(path)), '')


def _value(msg, path, kind):
    for name in path:
        msg = getattr(msg, name)
    if kind == 'time':
        return msg.sec + msg.nanosec * 1e-9
    if kind == 'bool':
        return int(msg)
    return msg


def plan_topics(bag, wanted=None):
    """TopicData (no samples yet) of every numeric topic, and the names of the others."""
    plans, skipped = [], []
    for info in bag.topics():
        if wanted is not None and info.name not in wanted:
            continue
        try:
            fields = numeric_fields(msgdefs.message_class(info.type))
        except UnknownTypeError:
            skipped.append(info.name)
            continue
        if not any(not in_header for _, _, in_header in fields) or not info.message_count:
            skipped.append(info.name)
            continue
        channels = [Channel(f'{info.name}/{"/".join(path)}',
                            _unit(info.name, info.type, path, kind), path, kind)
                    for path, kind, _ in fields]
        plans.append(TopicData(info.name, info.type, channels))
    if wanted is not None:
        missing = sorted(set(wanted) - {t.name for t in bag.topics()})
        if missing:
            raise BagError(f'--topics: {", ".join(missing)} not in {bag.path} (bag info lists '
                           'its topics)')
    return plans, skipped


def collect(bag, wanted=None, progress=None):
    """Read the numeric topics of an open bag: (list of TopicData with samples, skipped topics)."""
    plans, skipped = plan_topics(bag, wanted)
    by_topic = {p.topic: p for p in plans}
    total = sum(t.message_count for t in bag.topics() if t.name in by_topic)
    done = 0
    for m, msg in bag.decoded(list(by_topic)):
        data = by_topic[m.topic]
        data.times_ns.append(m.log_time_ns)
        for ch in data.channels:
            ch.values.append(_value(msg, ch.path, ch.kind))
        done += 1
        if progress is not None and progress.due():
            progress.update(f'bag export: {done}/{total} messages')
    if progress is not None:
        progress.finish()
    return plans, skipped


def _samples(channel):
    dtype = {'float': np.float64, 'time': np.float64, 'int': np.int64, 'bool': np.uint8}
    return np.asarray(channel.values, dtype=dtype[channel.kind])


def write_mdf4(path, plans, start_ns):
    """One channel group per topic, time master in s since `start_ns` (the header's start)."""
    from asammdf import MDF, Signal
    mdf = MDF(version='4.10')
    mdf.header.start_time = datetime.datetime.fromtimestamp(start_ns // 10**9,
                                                            tz=datetime.timezone.utc).replace(
        microsecond=(start_ns % 10**9) // 1000)
    for data in plans:
        times_s = (np.asarray(data.times_ns, dtype=np.int64) - start_ns) * 1e-9
        signals = [Signal(_samples(ch), times_s, unit=ch.unit, name=ch.name,
                          comment=f'{data.topic} ({data.type})') for ch in data.channels]
        mdf.append(signals, comment=f'{data.topic} ({data.type})', common_timebase=True)
    mdf.save(path, overwrite=True)
    mdf.close()


def _rows(plans):
    """Row keys (log time ns, rank among the topic's messages at that time) and each cell's row."""
    keys, cells = set(), []
    for data in plans:
        times = np.asarray(data.times_ns, dtype=np.int64)
        order = np.argsort(times, kind='stable')
        sorted_t = times[order]
        first = np.searchsorted(sorted_t, sorted_t, side='left')
        rank = np.empty_like(times)
        rank[order] = np.arange(times.size) - first
        cells.append((times, rank))
        keys.update(zip(times.tolist(), rank.tolist()))
    keys = sorted(keys)
    index = {k: i for i, k in enumerate(keys)}
    rows = [np.fromiter((index[k] for k in zip(t.tolist(), r.tolist())), dtype=np.int64,
                        count=t.size) for t, r in cells]
    return np.array([k[0] for k in keys], dtype=np.int64), rows


def table(plans):
    """The CSV/Parquet table: log times (ns) and {channel: (unit, column with NaN/None gaps)}."""
    times_ns, rows = _rows(plans)
    columns = {}
    for data, row in zip(plans, rows):
        for ch in data.channels:
            column = np.full(times_ns.size, None, dtype=object)
            column[row] = _samples(ch).tolist()
            columns[ch.name] = (ch.unit, column)
    return times_ns, columns


def _time_text(ns):
    return f'{ns // 10**9}.{ns % 10**9:09d}'


def _cell(value):
    if value is None:
        return ''
    return repr(value) if isinstance(value, float) else str(value)


def write_csv(path, plans, start_ns=None):
    """The wide CSV (module docstring): `__time` in s, then one column per channel.

    `start_ns` is unused: CSV times are absolute (the writers share one signature).
    """
    import csv
    times_ns, columns = table(plans)
    header = [TIME_COLUMN] + [f'{name} [{unit}]' if unit else name
                              for name, (unit, _) in columns.items()]
    cols = [c for _, c in columns.values()]
    with open(path, 'w', newline='', encoding='utf-8') as stream:
        writer = csv.writer(stream)
        writer.writerow(header)
        for i, ns in enumerate(times_ns.tolist()):
            writer.writerow([_time_text(ns)] + [_cell(c[i]) for c in cols])


def write_parquet(path, plans, start_ns=None):
    """The CSV's table as Parquet, units in the field metadata (`start_ns` unused, as CSV's)."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    times_ns, columns = table(plans)
    kinds = {ch.name: ch.kind for data in plans for ch in data.channels}
    types = {'float': pa.float64(), 'time': pa.float64(), 'int': pa.int64(), 'bool': pa.uint8()}
    fields = [pa.field(TIME_COLUMN, pa.float64(), metadata={'unit': 's'}),
              pa.field(LOG_TIME_COLUMN, pa.int64(), metadata={'unit': 'ns'})]
    arrays = [pa.array(times_ns * 1e-9), pa.array(times_ns)]
    for name, (unit, column) in columns.items():
        kind = types[kinds[name]]
        fields.append(pa.field(name, kind, metadata={'unit': unit}))
        arrays.append(pa.array(column.tolist(), type=kind))
    pq.write_table(pa.Table.from_arrays(arrays, schema=pa.schema(fields)), path)


def format_for(output, fmt=None):
    """The format asked for, or the one the output's suffix names."""
    if fmt is not None:
        if fmt not in WRITERS:
            raise BagError(f'--format {fmt}: allowed {", ".join(FORMATS)}')
        return fmt
    import os
    suffix = os.path.splitext(output)[1].lower()
    if suffix not in SUFFIXES:
        raise BagError(f'-o {output}: give --format ({", ".join(FORMATS)}) or a suffix of '
                       f'{", ".join(SUFFIXES)}')
    return SUFFIXES[suffix]


WRITERS = {'mdf4': write_mdf4, 'csv': write_csv, 'parquet': write_parquet}
FORMATS = tuple(WRITERS)
MISSING_HINT = {'mdf4': 'asammdf', 'csv': None, 'parquet': 'pyarrow'}


def export_bag(bag_path, output, fmt=None, wanted=None, progress=None):
    """Export a bag's numeric topics to `output` (written whole or not at all); a summary dict."""
    from thermal_mgmt.atomic import atomic_output
    from thermal_mgmt.bag import open_bag
    fmt = format_for(output, fmt)
    library = MISSING_HINT[fmt]
    if library is not None:
        import importlib.util
        if importlib.util.find_spec(library) is None:
            raise BagError(f'--format {fmt} needs {library}: pip install ".[export]"')
    with open_bag(bag_path) as bag:
        plans, skipped = collect(bag, wanted, progress)
        start_ns = bag.start_ns
    if not plans:
        raise BagError(f'{bag_path}: no numeric topic to export (skipped: '
                       f'{", ".join(skipped) or "none"})')
    # asammdf gives a file without an MDF suffix one: the temp file has the format's own
    with atomic_output(output, suffix={'mdf4': '.mf4'}.get(fmt, '')) as temp:
        WRITERS[fmt](temp, plans, start_ns)
    return {'output': str(output), 'format': fmt,
            'topics': [p.topic for p in plans],
            'channels': {ch.name: ch.unit for p in plans for ch in p.channels},
            'messages': sum(len(p.times_ns) for p in plans), 'skipped_topics': skipped}
