"""The parameter bridge: typed ROS parameters, the model's with its bounds, validated by it.

Every node parameter is declared with its type, a description with the unit and, where the model
or the node bounds it, a range (`ros2 param describe` shows them; rclpy refuses a value outside).
Every graph node declares the model's dotted parameters (defaults from the params-file named by
the environment variable THERMAL_MGMT_CONFIG, else config/thermal_mgmt.yaml), so
`--ros-args --params-file FILE` overrides them; their ranges are `validation.BOUNDS`, and a
change is validated through the model (`params.parse_flat`) as well, for the rules a range cannot
say (min below max flow, ...). A rejected change keeps the old value and says why. Plant, pump
and combustion parameters and the control period are read-only; control.* (targets, gains) may
change.

Integers: as in the model's own files, an integer given for a double parameter (`rate: 2`, or
`ros2 param set NODE rate 2`) is taken as that double; a double for an integer parameter
(`steps: 2.0`) is refused. A refused params-file value ends the node with one line (UserError).
"""
import os

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.parameter import Parameter

from thermal_mgmt import paths
from thermal_mgmt.errors import UserError
from thermal_mgmt.model import params
from thermal_mgmt.model import validation as check

CONFIG_ENV = 'THERMAL_MGMT_CONFIG'
INT64_MAX = check.INT64_MAX   # the top of the nodes' integer ranges
_FIXED_PREFIXES = ('engine.', 'combustion.', 'pump.', 'hydraulics.', 'simulation.',
                   'control.period_s')
# units of the SI name suffixes, longest first; no suffix: dimensionless
_UNITS = (('_j_kg_k', 'J/(kg K)'), ('_w_m2_k', 'W/(m^2 K)'), ('_kg_k_s2', 'kg/(K s^2)'),
          ('_kg_k_s', 'kg/(K s)'), ('_kg_s_rpm', 'kg/s per rpm'), ('_kg_m3', 'kg/m^3'),
          ('_kg_k', 'kg/K'), ('_kg_s', 'kg/s'), ('_m2', 'm^2'), ('_pa', 'Pa'), ('_rpm', 'rpm'),
          ('_k', 'K'), ('_s', 's'), ('_m', 'm'))
_WIDER = {(ParameterType.PARAMETER_DOUBLE, Parameter.Type.INTEGER): Parameter.Type.DOUBLE,
          (ParameterType.PARAMETER_DOUBLE_ARRAY, Parameter.Type.INTEGER_ARRAY):
              Parameter.Type.DOUBLE_ARRAY}
_TYPE_WORDS = {ParameterType.PARAMETER_BOOL: 'a bool', ParameterType.PARAMETER_INTEGER:
               'an integer', ParameterType.PARAMETER_DOUBLE: 'a number',
               ParameterType.PARAMETER_STRING: 'a string',
               ParameterType.PARAMETER_DOUBLE_ARRAY: 'a list of numbers',
               ParameterType.PARAMETER_STRING_ARRAY: 'a list of strings'}


def model_config_path():
    """The params-file whose model values are the declared defaults."""
    return os.environ.get(CONFIG_ENV) or str(paths.default_config_path())


def unit(name):
    """The unit of a parameter name's SI suffix ('1': dimensionless)."""
    return next((u for suffix, u in _UNITS if name.endswith(suffix)), '1')


def value_range(low_high):
    """The descriptor keywords of closed bounds: an integer range for integer ends, else float."""
    low, high = low_high
    if isinstance(low, int) and isinstance(high, int):
        return {'integer_range': [IntegerRange(from_value=low, to_value=high)]}
    return {'floating_point_range': [FloatingPointRange(from_value=float(low),
                                                        to_value=float(high))]}


def model_parameter(name, value):
    """(value, descriptor) of a model parameter: typed as the model reads it, bounds a range."""
    low_high = check.bounds(name)
    fixed = name.startswith(_FIXED_PREFIXES)
    if isinstance(value, str):
        kind, text = ParameterType.PARAMETER_STRING, \
            f'one of {", ".join(check.ANTI_WINDUP_MODES)}'
    elif isinstance(value, list):
        kind, value = ParameterType.PARAMETER_DOUBLE_ARRAY, [float(v) for v in value]
        text = f'{unit(name)}, each {check.describe_bounds(low_high)}'
    elif low_high is not None and isinstance(low_high[0], int):
        kind, text = ParameterType.PARAMETER_INTEGER, check.describe_bounds(low_high)
    else:
        kind, value = ParameterType.PARAMETER_DOUBLE, float(value)
        text = f'{unit(name)}, {check.describe_bounds(low_high)}'
    extra = value_range(low_high) if low_high is not None and not isinstance(value, list) else {}
    descriptor = ParameterDescriptor(
        type=kind, read_only=fixed, **extra,
        description=f'model parameter ({text}{"; fixed while running" if fixed else ""})')
    return value, descriptor


def _allowed(descriptor):
    """What a descriptor allows, in words: its type and range."""
    words = _TYPE_WORDS.get(descriptor.type, 'a value')
    for rng in list(descriptor.floating_point_range) + list(descriptor.integer_range):
        words += f' {check.describe_bounds((rng.from_value, rng.to_value))}'
    return words


def _widened(parameter, declared_type):
    """`parameter` as a double (array) if it is an integer (array) for a double (array)."""
    wider = _WIDER.get((declared_type, parameter.type_))
    if wider == Parameter.Type.DOUBLE:
        return Parameter(parameter.name, wider, float(parameter.value))
    if wider == Parameter.Type.DOUBLE_ARRAY:
        return Parameter(parameter.name, wider, [float(v) for v in parameter.value])
    return parameter


class TypedParameters:
    """Mixin of a rclpy Node: integers widen to doubles; a refused declaration is a UserError."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.add_pre_set_parameters_callback(self._widen_integers)

    def declare_parameter(self, name, value=None, descriptor=None, ignore_override=False):
        """Rclpy's declare_parameter, an integer override of a double widened, refusals in words.

        The params-file's values are the node's overrides (rclpy keeps them in
        `_parameter_overrides`, widened before the declaration checks them).
        """
        descriptor = descriptor or ParameterDescriptor()
        if not descriptor.type and value is not None:
            descriptor.type = Parameter.Type.from_parameter_value(value).value
        overrides = getattr(self, '_parameter_overrides', {})
        shown = value
        if name in overrides and not ignore_override:
            overrides[name] = _widened(overrides[name], descriptor.type)
            shown = overrides[name].value
        try:
            return super().declare_parameter(name, value, descriptor, ignore_override)
        except InvalidParameterTypeException:
            raise UserError(f'{self.get_name()}: parameter {name} = {shown!r}: must be '
                            f'{_allowed(descriptor)}') from None
        except InvalidParameterValueException as exc:
            reason = str(exc).partition('Reason: ')[2] or str(exc)
            if 'out of range' in reason:
                reason = f'must be {_allowed(descriptor)}'
            raise UserError(f'{self.get_name()}: parameter {name} = {shown!r}: {reason}') \
                from None

    def _widen_integers(self, parameters):
        """A run-time integer for a double parameter as that double (pre-set callback)."""
        return [_widened(p, self.describe_parameter(p.name).type)
                if self.has_parameter(p.name) else p for p in parameters]


class ModelParameters(TypedParameters):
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
        for name, default in defaults.items():
            self.declare_parameter(name, *model_parameter(name, default))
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
            flat = {n: self.get_parameter(n).value for n in self._model_names}
            flat.update(model_changes)
            try:
                new_config = params.parse_flat(flat, source=f'{self.get_name()} parameters')
            except UserError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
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
