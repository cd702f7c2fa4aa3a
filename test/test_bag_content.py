"""A lock-step run records what the shipped sample bag holds: the same topics, types, message
counts and messages (the sample was recorded one process per node, this run in one).

What may differ between two runs is only what says when or where they ran: the diagnostics,
the readiness reports, the run facts, parameter events, the targets' stamps (wall clock); and
the log and publish times.
"""
import json
import subprocess

import pytest
from rclpy.serialization import deserialize_message
from test_bag_analyze import SAMPLE

from conftest import cli_command
from thermal_mgmt import topics
from thermal_mgmt.bag import open_bag
from thermal_mgmt.bag.msgdefs import message_class

# topics whose messages carry wall times, host paths or discovery states
NOT_COMPARED = {topics.DIAGNOSTICS, topics.GRAPH_READY, topics.GRAPH_START, '/parameter_events'}


def _content(path):
    """({topic: (type, count)}, {topic: [CDR bytes]} of the compared topics) of a bag."""
    with open_bag(path) as bag:
        listing = {t.name: (t.type, t.message_count) for t in bag.topics()}
        data = {}
        for m in bag.messages([t for t in listing if t not in NOT_COMPARED],
                              log_time_order=False):
            data.setdefault(m.topic, []).append(bytes(m.data))
    return listing, data


@pytest.mark.slow
@pytest.mark.ros
@pytest.mark.parametrize('layout', ['single'])
def test_lockstep_run_records_the_sample_bags_content(tmp_path, layout):
    with open_bag(SAMPLE) as bag:
        info = json.loads(bag.columns([topics.GRAPH_START])[topics.GRAPH_START].messages[-1].data)
    bag_dir = tmp_path / 'run'
    proc = subprocess.run(cli_command(
        'run', '--controller', info['controller'], '--lockstep', '--laps', info['laps'],
        '--anti-windup', info['anti_windup'], '--processes', layout, '--compression', 'zstd',
        '--bag', bag_dir, '--json'),
        capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    listing, data = _content(bag_dir)
    sample_listing, sample_data = _content(SAMPLE)
    # parameter events depend on what a process declares at start-up
    listing.pop('/parameter_events', None)
    sample_listing.pop('/parameter_events', None)
    assert {t: v[0] for t, v in listing.items()} == {t: v[0] for t, v in sample_listing.items()}
    assert {t: v[1] for t, v in listing.items() if t not in NOT_COMPARED} == \
        {t: v[1] for t, v in sample_listing.items() if t not in NOT_COMPARED}
    for topic, messages in sample_data.items():
        if data[topic] != messages:   # serialisers may pad the CDR data differently
            cls = message_class(sample_listing[topic][0])
            assert [_timeless(topic, deserialize_message(m, cls)) for m in data[topic]] == \
                [_timeless(topic, deserialize_message(m, cls)) for m in messages], topic


def _timeless(topic, msg):
    """The targets are stamped with the wall clock when they are set: the stamp zeroed."""
    if topic.endswith('/target_temperature'):
        msg.header.stamp.sec = msg.header.stamp.nanosec = 0
    return msg
