"""thermal_mgmt: cylinder-head temperature control by the water mass flow of an electric pump."""
import os
import sys

# The PyPI wheels of ROS 2 do not set AMENT_PREFIX_PATH; message definitions (share/<pkg>/msg) and
# the ament index live under the venv prefix, so default it there before anything looks them up.
os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)
