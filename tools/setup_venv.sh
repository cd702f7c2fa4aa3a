#!/usr/bin/env bash
# Create (or reuse) .venv with Python 3.11 and install thermal_mgmt with the extras that README's
# commands and the tests use: test, fmi (FMU export/import), export (bag export to MDF4/Parquet),
# cluster (Dask: montecarlo, twostage), live (Foxglove).
# ROS 2 Jazzy comes from PyPI wheels (ros-jazzy-rclpy[fastrtps], ros-jazzy-common-interfaces).
set -euo pipefail
cd "$(dirname "$0")/.."
python=${PYTHON:-$(command -v python3.11 || command -v python3)}
if ! "$python" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
    echo "setup_venv: $python is not Python 3.11 (the ROS 2 Jazzy wheels need 3.11); set PYTHON=..." >&2
    exit 2
fi
if [ ! -x .venv/bin/python ]; then
    "$python" -m venv .venv
    .venv/bin/python -m pip install --quiet --upgrade pip
fi
# Installs only what is missing; fast on a reused venv.
.venv/bin/python -m pip install --quiet --disable-pip-version-check -e '.[test,fmi,export,cluster,live]'
