"""The command-line clients' rclpy session: the options' domain and discovery range, one node.

rclpy's own signal handlers are off: Ctrl-C is taken between spins (`interrupts.Deferred`).
"""
import time

from thermal_mgmt.errors import UserError
from thermal_mgmt.graph.options import DISCOVERY_RANGES
from thermal_mgmt.interrupts import Deferred

CLIENT_NODE = 'thermal_mgmt_cli'   # every client's node name (topic list leaves them out)


class Session:
    """rclpy with the domain and discovery range of the options, one node, closed on exit."""

    def __init__(self, args, name=CLIENT_NODE):
        import os

        import rclpy
        from rclpy.signals import SignalHandlerOptions
        domain_id = getattr(args, 'domain_id', None)
        if domain_id is not None:
            if not 0 <= domain_id <= 232:
                raise UserError(f'--domain-id {domain_id}: must be in 0..232')
            os.environ['ROS_DOMAIN_ID'] = str(domain_id)
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = DISCOVERY_RANGES[args.discovery]
        rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
        self.rclpy = rclpy
        self.node = rclpy.create_node(name, start_parameter_services=False,
                                      enable_rosout=False)
        self._stop = Deferred().install()   # Ctrl-C between spins (interrupts.Deferred: why)

    def spin(self, seconds):
        """Take what arrived within `seconds`; KeyboardInterrupt once Ctrl-C came."""
        self._stop.check()
        self.rclpy.spin_once(self.node, timeout_sec=seconds)
        self._stop.check()

    def wait(self, future, timeout_s, what):
        """The future's result, spinning; UserError naming `what` after `timeout_s`."""
        deadline = time.monotonic() + timeout_s
        while not future.done() and time.monotonic() < deadline:
            self.spin(min(0.05, max(deadline - time.monotonic(), 0.0)))
        if not future.done():
            raise UserError(f'{what} did not answer within {timeout_s:g} s')
        return future.result()

    def publishers(self, topic, timeout_s):
        """(type name, publishers' info) of `topic` once it has a publisher; UserError if not."""
        deadline = time.monotonic() + timeout_s
        while True:
            infos = self.node.get_publishers_info_by_topic(topic)
            if infos:
                return infos[0].topic_type, infos
            if time.monotonic() > deadline:
                raise UserError(f'{topic}: no publisher within {timeout_s:g} s (see '
                                '`thermal-mgmt topic list`)')
            self.spin(0.1)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        """The node and the context gone, the signal handlers as before."""
        self._stop.restore()
        self.node.destroy_node()
        self.rclpy.try_shutdown()
