"""rosbag2-compatible MCAP bags, pure (no rclpy): write, read, recover, export.

Modules: `writer` (BagWriter), `reader` (open_bag, Bag, BagMessage), `recover` (recover_bag),
`metadata` (BagMetadata YAML), `qos` (profile dicts), `keyboard` (the player's keys),
`msgdefs` (schema text, type hashes), `errors` (BagError and subclasses, all UserErrors).
The player, which publishes a bag on ROS 2, is a node adapter: `thermal_mgmt.nodes.bag_player`.
"""
from thermal_mgmt.bag.errors import (
                                     BagError,
                                     BagNotFoundError,
                                     DamagedBagError,
                                     NotMcapError,
                                     TruncatedBagError,
                                     UnknownTypeError,
)
from thermal_mgmt.bag.reader import Bag, BagMessage, open_bag
from thermal_mgmt.bag.recover import RecoverResult, recover_bag
from thermal_mgmt.bag.writer import BagWriter

__all__ = ['Bag', 'BagError', 'BagMessage', 'BagNotFoundError', 'BagWriter', 'DamagedBagError',
           'NotMcapError', 'RecoverResult', 'TruncatedBagError', 'UnknownTypeError', 'open_bag',
           'recover_bag']
