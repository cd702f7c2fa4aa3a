"""Republish a bag with its original timing, with the controls of `ros2 bag play`.

    player = Player(node, bag, rate=1.0, duration_s=None, until_ns=None)
    player.play(executor)

Messages go out as raw CDR bytes on publishers created with the recorded offered QoS
(`qos.playback_profile`), at `log_time` deltas divided by the rate. With `clock_hz`, /clock
(rosgraph_msgs/Clock) is published at that rate on bag time (also while paused, standing still).

Controls, on the player's node (as rosbag2's player has them):
  services (std_srvs/Trigger) `~/pause`, `~/resume`, `~/toggle_paused`, `~/play_next` (publish
  the next message at once; only while paused), `~/is_paused` (success = paused);
  `~/set_rate` and `~/seek` (rcl_interfaces/SetParameters: `rate` > 0; `time_ns`, the bag
  time to go to, ns since the epoch, or `time_s` in s; outside the playback range it is
  clamped to it); their reply's `reason` is the state as JSON {"bag_time_ns", "rate",
  "paused"}; rosbag2's own types (rosbag2_interfaces) have no PyPI wheel;
  the parameter `rate` (> 0), changeable while playing (`ros2 param set`, SetParameters);
  with a `keyboard.Keyboard` (a terminal on stdin): space toggles pause, up/down arrow
  multiply the rate by 1.1 / divide it by 1.1, right arrow plays the next message.
A rate change or a resume re-anchors the schedule at the current bag time, so the bag time runs
on without a jump. A seek re-reads the bag from the new time (paused, it stays paused there).

Waiting: the executor is spun up to `_EXECUTOR_MARGIN_S` before a deadline (its wake-ups are
coarse; it serves the control services meanwhile), then the thread sleeps up to `_SLEEP_MARGIN_S`
before it (a sleep oversleeps ~0.1-0.3 ms at normal priority), then busy-waits that fraction of
a millisecond. Under a real-time policy (SCHED_FIFO/RR) there is no busy-wait: a spinning
real-time thread starves every normal task on its core, and real-time sleeps wake on time.
"""
import itertools
import json
import os
import re
import time

from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import SetParameters
from rclpy.executors import ExternalShutdownException
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from thermal_mgmt import topics
from thermal_mgmt.bag import msgdefs, qos
from thermal_mgmt.bag.errors import BagError, UnknownTypeError

_EXECUTOR_MARGIN_S = 0.002
_SLEEP_MARGIN_S = 0.0004
_SETTLE_S = 0.2
_CONTROL_POLL_S = 0.05    # longest idle while a keyboard is read or while paused
_CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
_RATE_STEP = 1.1
CLOCK_TOPIC = topics.CLOCK
PLAYER_NODE = topics.BAG_PLAYER_NODE    # `thermal-mgmt play`'s node: /bag_player/pause, ...
_NS = 1_000_000_000


def realtime_policy():
    """True if this thread runs under SCHED_FIFO or SCHED_RR."""
    return os.sched_getscheduler(0) in (os.SCHED_FIFO, os.SCHED_RR)


class Player:
    """Publishers for a bag's topics on `node`, the timed loop that feeds them, the controls.

    `duration_s` plays that much bag time from the start (after `start_offset_s`); `until_ns`
    stops at that bag time (ns since the epoch, as rosbag2's --playback-until); with both, the
    earlier end wins. `progress` is a ProgressLine or None; `keyboard` a Keyboard or None.
    """

    def __init__(self, node, bag, *, rate=1.0, topics=None, exclude=None, start_offset_s=0.0,
                 clock_hz=0.0, duration_s=None, until_ns=None, progress=None, keyboard=None,
                 start_paused=False):
        if rate <= 0:
            raise BagError(f'rate must be > 0, got {rate}')
        if clock_hz < 0:
            raise BagError(f'clock rate must be >= 0, got {clock_hz}')
        if duration_s is not None and duration_s <= 0:
            raise BagError(f'playback duration must be > 0 s, got {duration_s}')
        self.node = node
        self.bag = bag
        self.clock_hz = clock_hz
        self.start_ns = bag.start_ns + int(start_offset_s * _NS)
        ends = [bag.end_ns]
        if duration_s is not None:
            ends.append(self.start_ns + int(duration_s * _NS))
        if until_ns is not None:
            ends.append(int(until_ns))
        self.end_ns = min(ends)
        known = {t.name: t for t in bag.topics()}
        wanted = list(known) if topics is None else list(topics)
        if missing := [t for t in wanted if t not in known]:
            raise BagError(f'topics not in {bag.path}: {", ".join(missing)}')
        if exclude:
            try:
                skip = re.compile(exclude)
            except re.error as exc:
                raise BagError(f'exclude {exclude!r}: not a regular expression ({exc})') from None
            wanted = [t for t in wanted if not skip.fullmatch(t)]
        self.publishers = {}
        for name in wanted:
            info = known[name]
            try:
                msg_class = msgdefs.message_class(info.type)
            except UnknownTypeError as exc:
                node.get_logger().warning(f'not playing {name}: {exc}')
                continue
            self.publishers[name] = node.create_publisher(
                msg_class, name, qos.playback_profile(info.offered_qos_profiles))
        self.clock_publisher = (node.create_publisher(Clock, CLOCK_TOPIC, _CLOCK_QOS)
                                if clock_hz else None)
        self.published = 0
        self.progress = progress
        self.keyboard = keyboard
        self._realtime = realtime_policy()
        # schedule: bag time = anchor_bag + (perf_counter - anchor_wall) * rate
        self.rate = float(rate)
        self.paused = bool(start_paused)
        self._anchor_wall = time.perf_counter()
        self._anchor_bag = self.start_ns
        self._paused_at_ns = self.start_ns
        self._next_requested = False
        self._seek_to = None      # a bag time asked for by ~/seek, until the loop goes there
        self._next_clock = 0.0
        node.declare_parameter('rate', self.rate)
        node.add_on_set_parameters_callback(self._on_parameters)
        for name, handler in (('pause', self._srv_pause), ('resume', self._srv_resume),
                              ('toggle_paused', self._srv_toggle),
                              ('play_next', self._srv_play_next),
                              ('is_paused', self._srv_is_paused)):
            node.create_service(Trigger, f'~/{name}', handler)
        node.create_service(SetParameters, '~/set_rate', self._srv_set_rate)
        node.create_service(SetParameters, '~/seek', self._srv_seek)

    # -- controls -------------------------------------------------------------------------
    def bag_time_ns(self, now=None):
        """The current bag time (standing still while paused)."""
        if self.paused:
            return self._paused_at_ns
        now = time.perf_counter() if now is None else now
        return self._anchor_bag + int((now - self._anchor_wall) * self.rate * _NS)

    def _reanchor(self, bag_ns):
        self._anchor_wall = time.perf_counter()
        self._anchor_bag = bag_ns

    def pause(self):
        """Stop the bag time (no effect if paused)."""
        if not self.paused:
            self._paused_at_ns = self.bag_time_ns()
            self.paused = True

    def resume(self):
        """Let the bag time run on from where it stood (no effect if playing)."""
        if self.paused:
            self.paused = False
            self._reanchor(self._paused_at_ns)

    def seek(self, bag_ns):
        """Go to bag time `bag_ns` (clamped to the playback range); returns where it went."""
        bag_ns = min(max(int(bag_ns), self.start_ns), self.end_ns)
        self._seek_to = bag_ns
        if self.paused:
            self._paused_at_ns = bag_ns
        else:
            self._reanchor(bag_ns)
        return bag_ns

    def state(self):
        """{bag_time_ns, rate, paused}: what the control services reply."""
        return {'bag_time_ns': self.bag_time_ns(), 'rate': self.rate, 'paused': self.paused}

    def set_rate(self, rate):
        """Change the speed factor from now on (> 0)."""
        if not rate > 0:
            raise BagError(f'rate must be > 0, got {rate}')
        if not self.paused:
            self._reanchor(self.bag_time_ns())
        self.rate = float(rate)

    def _on_parameters(self, parameters):
        for p in parameters:
            if p.name == 'rate':
                value = p.value
                if not isinstance(value, (int, float)) or isinstance(value, bool) \
                        or not value > 0:
                    return SetParametersResult(successful=False,
                                               reason=f'rate must be a number > 0, got {value!r}')
                self.set_rate(float(value))
        return SetParametersResult(successful=True)

    def _reply(self, response, success, message):
        response.success, response.message = success, message
        return response

    def _srv_pause(self, _request, response):
        self.pause()
        return self._reply(response, True, 'paused')

    def _srv_resume(self, _request, response):
        self.resume()
        return self._reply(response, True, 'playing')

    def _srv_toggle(self, _request, response):
        if self.paused:
            self.resume()
        else:
            self.pause()
        return self._reply(response, True, 'paused' if self.paused else 'playing')

    def _srv_play_next(self, _request, response):
        if not self.paused:
            return self._reply(response, False, 'play_next works only while paused')
        self._next_requested = True
        return self._reply(response, True, 'publishing the next message')

    def _srv_is_paused(self, _request, response):
        return self._reply(response, self.paused, 'paused' if self.paused else 'playing')

    @staticmethod
    def _arguments(request):
        return {p.name: parameter_value_to_python(p.value) for p in request.parameters}

    def _set_result(self, response, ok, error=''):
        response.results = [SetParametersResult(
            successful=ok, reason=json.dumps(self.state()) if ok else error)]
        return response

    def _srv_set_rate(self, request, response):
        rate = self._arguments(request).get('rate')
        if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not rate > 0:
            return self._set_result(response, False, f'rate must be a number > 0, got {rate!r}')
        # through the parameter, so `rate` always reads the speed in force
        result = self.node.set_parameters([Parameter('rate', value=float(rate))])[0]
        return self._set_result(response, result.successful, result.reason)

    def _srv_seek(self, request, response):
        args = self._arguments(request)
        if isinstance(args.get('time_ns'), int) and not isinstance(args['time_ns'], bool):
            target = args['time_ns']
        elif isinstance(args.get('time_s'), (int, float)) and not isinstance(args['time_s'],
                                                                             bool):
            target = int(args['time_s'] * _NS)
        else:
            return self._set_result(response, False, 'seek needs time_ns (integer ns since '
                                    'the epoch) or time_s (s), as bag info prints Start/End')
        self.seek(target)
        return self._set_result(response, True)

    def _apply_keys(self):
        for key in self.keyboard.poll():
            if key == 'toggle':
                self.resume() if self.paused else self.pause()
            elif key in ('faster', 'slower'):
                factor = _RATE_STEP if key == 'faster' else 1 / _RATE_STEP
                # through the parameter, so `rate` always reads the speed in force
                self.node.set_parameters([Parameter('rate', value=self.rate * factor)])
            elif key == 'next' and self.paused:
                self._next_requested = True

    # -- waiting and publishing --------------------------------------------------------------
    def wait_for_subscribers(self, timeout_s, executor=None):
        """Wait until every publisher is matched (True) or `timeout_s` passed (False)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if all(p.get_subscription_count() for p in self.publishers.values()):
                # A writer sees the match before the reader side is ready for data; without
                # this settling time the first samples arrive late (or not at all).
                self._idle(_SETTLE_S, executor)
                return True
            self._idle(min(0.05, deadline - time.monotonic()), executor)
        return False

    @staticmethod
    def _idle(seconds, executor):
        if seconds <= 0:
            return
        if executor is not None:
            executor.spin_once(timeout_sec=seconds)
        else:
            time.sleep(seconds)

    def _show_progress(self, now):
        if self.progress is None or not self.progress.due():
            return
        position = max(self.bag_time_ns(now) - self.start_ns, 0) / 1e9
        duration = (self.end_ns - self.start_ns) / 1e9
        state = 'PAUSED ' if self.paused else 'RUNNING'
        self.progress.update(f'[{state}] bag time {self.bag_time_ns(now) / 1e9:.3f}  '
                             f'duration {position:.2f}/{duration:.2f} s  rate {self.rate:.3g}')

    def _wait_for(self, log_time_ns, executor):
        """Return when the message of `log_time_ns` is due (or play_next asked for it)."""
        while True:
            if self.keyboard is not None:
                self._apply_keys()
            now = time.perf_counter()
            if self.clock_publisher is not None and now >= self._next_clock:
                self._publish_clock(now)
            self._show_progress(now)
            if self._seek_to is not None:
                return
            if self._next_requested:
                self._next_requested = False
                self._paused_at_ns = log_time_ns
                return
            if not self.node.context.ok():
                return
            limit = _CONTROL_POLL_S if self.keyboard is not None or self.paused else 1.0
            if self.progress is not None:
                limit = min(limit, self.progress.period_s)
            if self.clock_publisher is not None:
                limit = min(limit, max(self._next_clock - now, 0.0))
            if self.paused:
                self._idle(limit, executor)
                continue
            remaining = (self._anchor_wall - now
                         + (log_time_ns - self._anchor_bag) / self.rate / _NS)
            if remaining <= 0:
                return
            if remaining > _EXECUTOR_MARGIN_S:
                self._idle(min(remaining - _EXECUTOR_MARGIN_S, limit), executor)
            elif self._realtime:
                time.sleep(remaining)
            elif remaining > _SLEEP_MARGIN_S:
                time.sleep(remaining - _SLEEP_MARGIN_S)
            # else: spin on the last fraction of a millisecond (normal priority only)

    def _publish_clock(self, now):
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(self.bag_time_ns(now), _NS)
        self.clock_publisher.publish(msg)
        self._next_clock = max(self._next_clock + 1.0 / self.clock_hz, now)

    def _messages_from(self, bag_ns):
        return self.bag.messages(list(self.publishers), start_ns=bag_ns)

    def play_once(self, executor=None):
        """Publish every selected message once, timed from now; returns how many were sent."""
        if not self.publishers:
            return 0
        position, sent, started = self.start_ns, 0, False
        if self._seek_to is not None:       # a seek before the start (e.g. --start-paused)
            position, self._seek_to = self._seek_to, None
        while True:
            messages = self._messages_from(position)
            first = next(messages, None)  # reads the first chunk before the clock starts
            if first is None or first.log_time_ns > self.end_ns:
                break
            if not started:
                started = True
                if self.paused:
                    self._paused_at_ns = position
                self._reanchor(position)
                self._next_clock = time.perf_counter()
            position = None
            for m in itertools.chain([first], messages):
                if m.log_time_ns > self.end_ns:
                    break
                self._wait_for(m.log_time_ns, executor)
                if not self.node.context.ok():  # SIGINT/SIGTERM shut rclpy down meanwhile
                    raise ExternalShutdownException()
                if self._seek_to is not None:   # read on from the new bag time
                    position, self._seek_to = self._seek_to, None
                    break
                self.publishers[m.topic].publish(m.data)
                sent += 1
                self.published += 1
            if position is None:
                break
        if self.progress is not None and started:
            self._show_progress_final()
        return sent

    def _show_progress_final(self):
        duration = (self.end_ns - self.start_ns) / 1e9
        self.progress.update(f'[DONE   ] {self.published} messages, '
                             f'duration {duration:.2f}/{duration:.2f} s  rate {self.rate:.3g}',
                             force=True)
        self.progress.finish()

    def play(self, executor=None, loop=False):
        """Play once, or forever with `loop`; returns messages sent.

        Raises ExternalShutdownException when rclpy is shut down (SIGINT/SIGTERM) meanwhile.
        """
        while True:
            if not self.play_once(executor) or not loop:
                return self.published
