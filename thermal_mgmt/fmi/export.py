"""Build the FMI 2.0 co-simulation FMU of the lumped plant with pythonfmu (docs/fmi.md).

The FMU holds the slave script (`lumped_slave.py`), the pure modules it imports (a copy of
`thermal_mgmt.model`'s physics, combustion, PID and parameter modules and `fmi.naming`, under
`resources/thermal_mgmt/`), pythonfmu's own Python files (pythonfmu adds them) and the run's
settings (`resources/thermal_mgmt_fmu.json`: the config's parameters, which become the FMU's
parameters, the mode, the default experiment). Running it needs a Python 3 with numpy and
PyYAML where the importing tool runs (pythonfmu's binary embeds that Python), not thermal_mgmt;
`resources/requirements.txt` lists them for `pythonfmu deploy -f FILE.fmu`.
"""
import json
import os
import shutil
import subprocess
import sys
import tempfile
from dataclasses import asdict
from pathlib import Path

from thermal_mgmt.control import strategies
from thermal_mgmt.errors import UserError
from thermal_mgmt.fmi.naming import INPUT_MODES

PACKAGE = Path(__file__).resolve().parents[1]
SLAVE = Path(__file__).with_name('lumped_slave.py')
# the modules the slave imports, directly or through them (all pure: no ROS, no numba)
SHIPPED_MODULES = ('errors.py', 'model/__init__.py', 'model/physics.py', 'model/combustion.py',
                   'model/params.py', 'model/validation.py', 'model/pid.py', 'fmi/naming.py',
                   'control/__init__.py', 'control/strategies.py', 'topics.py')
_BUILD = '''
import sys
from pythonfmu import FmuBuilder
if not FmuBuilder.has_binary():
    sys.exit('pythonfmu has no binary for this platform')
FmuBuilder.build_FMU(sys.argv[1], dest=sys.argv[2], project_files=sys.argv[3:])
'''
_PACKAGE_INIT = '"""The parts of thermal_mgmt an exported FMU runs (pure Python, numpy)."""\n'
# what the shipped modules import outside the standard library (setup.py's bounds)
RUNTIME_REQUIREMENTS = 'numpy>=1.26,<3\npyyaml>=6,<7\n'


def fmu_parameters(config, controller=None, mechanical_ratio=None):
    """{FMU parameter name: value} of a config (naming rule: dotted, lists 1-based)."""
    out = {}
    for section in ('engine', 'pump'):
        for key, value in asdict(getattr(config, section)).items():
            out[f'{section}.{key}'] = float(value)
    for key, values in asdict(config.combustion).items():
        for i, value in enumerate(values, start=1):
            out[f'combustion.{key}[{i}]'] = float(value)
    law = strategies.BY_NAME.get(controller)
    if law is not None and (law.uses_pid or law.uses_feedforward):
        out['control.target_k'] = config.control.target_k
        out['control.target_coasting_k'] = config.control.target_coasting_k
    if law is not None and law.uses_pid:
        pid = config.control.pid
        for key in ('kp_kg_k_s', 'ki_kg_k_s2', 'kd_kg_k', 'derivative_filter_s',
                    'tracking_time_s'):
            out[f'control.pid.{key}'] = float(getattr(pid, key))
    if controller == strategies.MECHANICAL:
        out['control.mechanical_ratio_kg_s_rpm'] = float(mechanical_ratio)
    return out


def _stage_package(root):
    package = root / 'thermal_mgmt'
    for relative in SHIPPED_MODULES:
        target = package / relative
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(PACKAGE / relative, target)
    for init in (package / '__init__.py', package / 'fmi' / '__init__.py'):
        init.write_text(_PACKAGE_INIT, encoding='utf-8')
    return package


def build_fmu(config, lap, output, controller=None, input_mode='flow', laps=None):
    """Write the FMU to `output` (whole or not at all); returns its settings dict."""
    import importlib.util
    if importlib.util.find_spec('pythonfmu') is None:
        raise UserError('fmu export needs pythonfmu: pip install ".[fmi]"')
    from thermal_mgmt.atomic import atomic_output
    from thermal_mgmt.model.simulate import STRATEGIES, Simulator
    if input_mode not in INPUT_MODES:
        raise UserError(f'--input {input_mode}: allowed {", ".join(INPUT_MODES)}')
    if controller is not None and controller not in STRATEGIES:
        raise UserError(f'--controller {controller}: allowed {", ".join(STRATEGIES)}')
    laps = config.laps if laps is None else int(laps)
    ratio = None
    if controller == strategies.MECHANICAL:
        ratio = Simulator(config, lap).reference_ratio()
    settings = {
        'controller': controller, 'input': 'command' if controller else input_mode,
        'anti_windup': config.control.pid.anti_windup,
        'step_s': config.control.period_s, 'stop_time_s': laps * lap.duration_s,
        'start_speed_rpm': float(lap.speed_rpm[0]),
        'config': config.source, 'lap': lap.source,
        'parameters': fmu_parameters(config, controller, ratio),
    }
    with tempfile.TemporaryDirectory(prefix='thermal_mgmt_fmu_') as temp:
        root = Path(temp)
        script = root / SLAVE.name
        shutil.copy2(SLAVE, script)
        package = _stage_package(root / 'project')
        settings_file = root / 'project' / 'thermal_mgmt_fmu.json'
        settings_file.write_text(json.dumps(settings, indent=1), encoding='utf-8')
        requirements = root / 'project' / 'requirements.txt'
        requirements.write_text(RUNTIME_REQUIREMENTS, encoding='utf-8')
        with atomic_output(output, suffix='.fmu') as target:
            os.unlink(target)       # pythonfmu writes a new file there
            _build(root, script, target, (package, settings_file, requirements), output)
    return settings


def _build(root, script, target, project_files, output):
    """Run the pythonfmu build in a process of its own.

    In this process `pythonfmu` may be an FMU's copy without binaries (a pythonfmu FMU that ran
    here imported its own from its resources first), and the build imports the slave and
    changes sys.path: a fresh interpreter sees neither, and the FMU gets the installed binaries.
    """
    proc = subprocess.run([sys.executable, '-c', _BUILD, str(script), str(target),
                           *map(str, project_files)], capture_output=True, text=True,
                          cwd=root, timeout=600)
    if proc.returncode != 0:
        lines = proc.stderr.strip().splitlines() or ['no output']
        raise UserError(f'-o {output}: pythonfmu could not build the FMU ({lines[-1]})')
