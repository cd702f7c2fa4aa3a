"""`python -m thermal_mgmt.cli` is `thermal-mgmt`."""
import sys

from thermal_mgmt.cli import console

sys.exit(console())
