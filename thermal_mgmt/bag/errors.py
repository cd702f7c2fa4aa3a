"""Errors of the bag package: each is a UserError, so the CLI shows one line and exits 2."""
from thermal_mgmt.errors import UserError


class BagError(UserError):
    """A bag that cannot be read, written or repaired as asked."""


class BagNotFoundError(BagError):
    """The bag directory or file does not exist."""


class NotMcapError(BagError):
    """The file does not start with the MCAP magic."""


class TruncatedBagError(BagError):
    """The MCAP file has no footer (writer killed); `thermal-mgmt bag recover` repairs it."""


class DamagedBagError(BagError):
    """A chunk, record or message of the file does not decode (CRC, compression, CDR)."""


class BagWriteError(BagError):
    """Writing the bag failed (a full disk): recording stopped, the bag closed as it was."""


class UnknownTypeError(BagError):
    """A message type whose definition or Python class is not installed."""
