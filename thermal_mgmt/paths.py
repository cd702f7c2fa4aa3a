"""Where the shipped config lives: the source tree (editable install) or share/thermal_mgmt."""
import os
import pathlib
import sys

PACKAGE = 'thermal_mgmt'


def config_dir():
    """The directory of the shipped config files."""
    source_tree = pathlib.Path(__file__).resolve().parents[1] / 'config'
    if source_tree.is_dir():
        return source_tree
    for prefix in os.environ.get('AMENT_PREFIX_PATH', sys.prefix).split(os.pathsep):
        share = pathlib.Path(prefix) / 'share' / PACKAGE / 'config'
        if share.is_dir():
            return share
    return source_tree


def default_config_path():
    """The model params-file (paper parameters and the calibration the paper leaves open)."""
    return config_dir() / 'thermal_mgmt.yaml'


def default_lap_path():
    """The default race lap."""
    return config_dir() / 'default_lap.csv'


def fastdds_profile_path():
    """The Fast DDS XML profile of the graph (faster discovery at start-up)."""
    return config_dir() / 'fastdds.xml'
