"""The lint CI runs for a ROS 2 Python package: ruff with the checks of ament_flake8 and
ament_pep257 (pyflakes, pycodestyle at 99 columns, pep257 docstrings, import order), configured
in pyproject.toml, must find nothing in the repository."""
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_ruff_finds_nothing():
    proc = subprocess.run([sys.executable, '-m', 'ruff', 'check', '--no-cache',
                           '--output-format', 'concise', '.'],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout[-6000:] + proc.stderr[-2000:]
