"""The parameter bridge: the model's dotted parameters as ROS parameters, validated by the model.

Every graph node declares them (defaults from the params-file named by the environment variable
THERMAL_MGMT_CONFIG, else config/thermal_mgmt.yaml), so `--ros-args --params-file FILE`
overrides them; run-time changes are validated through the model (`params.parse_flat`), a
rejected change keeps the old value and says why. Plant, pump and combustion parameters and the
control period are fixed while the graph runs; control.* (targets, gains) may change.
"""
import os

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult

from thermal_mgmt import paths
from thermal_mgmt.errors import UserError
from thermal_mgmt.model import params

CONFIG_ENV = 'THERMAL_MGMT_CONFIG'
_FIXED_PREFIXES = ('engine.', 'combustion.', 'pump.', 'hydraulics.', 'simulation.')


def model_config_path():
    """The params-file whose model values are the declared defaults."""
    return os.environ.get(CONFIG_ENV) or str(paths.default_config_path())


class ModelParameters:
    """Mixin of a rclpy Node: declares the model parameters, keeps `config`, checks changes.

    Subclasses override `check_node_parameters`, `apply_node_parameters` and `apply_config`.
    """

    def declare_model_parameters(self):
        """Declare the model's parameters and parse them into `self.config`."""
        path = model_config_path()
        try:
            defaults = params.config_parameters(path)
        except UserError as exc:
            raise UserError(f'{self.get_name()}: {exc}') from None
        dynamic = ParameterDescriptor(dynamic_typing=True)
        for name, value in defaults.items():
            self.declare_parameter(name, value, dynamic)
        self._model_names = list(defaults)
        self.config = params.parse_flat(
            {n: self.get_parameter(n).value for n in self._model_names},
            source=f'{self.get_name()} parameters')

    @property
    def dt(self):
        """The control period, s."""
        return self.config.control.period_s

    def on_set_parameters(self, changes):
        """The node's set-parameters callback: model changes via the model, the rest via hooks."""
        model_changes = {p.name: p.value for p in changes if p.name in self._model_names}
        other = [p for p in changes if p.name not in self._model_names]
        new_config = None
        if model_changes:
            if any(n.startswith(_FIXED_PREFIXES) for n in model_changes) \
                    and self.executor is not None:
                return SetParametersResult(
                    successful=False,
                    reason='plant/pump/combustion parameters are fixed while the graph runs; '
                           'only control.* (targets, gains) may change')
            flat = {n: self.get_parameter(n).value for n in self._model_names}
            flat.update(model_changes)
            try:
                new_config = params.parse_flat(flat, source=f'{self.get_name()} parameters')
            except UserError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            if new_config.control.period_s != self.config.control.period_s:
                return SetParametersResult(successful=False,
                                           reason='control.period_s is fixed while running')
        reason = self.check_node_parameters(other)
        if reason:
            return SetParametersResult(successful=False, reason=reason)
        if new_config is not None:
            try:
                self.apply_config(new_config)
            except (UserError, ValueError) as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            self.config = new_config
        self.apply_node_parameters(other)
        return SetParametersResult(successful=True)

    def check_node_parameters(self, changes):
        """Reason to reject node-specific parameter changes, or '' to accept (override)."""
        return ''

    def apply_node_parameters(self, changes):
        """Apply accepted node-specific parameter changes (override)."""

    def apply_config(self, config):
        """Apply an accepted model config change (override; raise ValueError to reject)."""
