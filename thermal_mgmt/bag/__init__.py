"""rosbag2-compatible MCAP bags: write, read, recover, play.

Modules: `writer` (BagWriter), `reader` (open_bag, Bag, BagMessage), `recover` (recover_bag),
`player` (Player), `metadata` (BagMetadata YAML), `qos` (profile dicts),
`msgdefs` (schema text, type hashes), `errors` (BagError and subclasses, all UserErrors).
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
