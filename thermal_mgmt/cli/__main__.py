"""`python -m thermal_mgmt.cli` is `thermal-mgmt`."""
import sys

from thermal_mgmt.cli import main

sys.exit(main())
