"""Values for another node's parameters: one typing rule for `thermal-mgmt param` and Foxglove.

The value goes to the node through its own parameter services (rclpy's parameter_client), so
the node's checks decide (type, read-only, declared range, its callbacks); the one rule here is
the widening the model's params-files have too: an integer for a double parameter is that
double (`param set NODE rate 2`, or a Foxglove client that sends 2 for 2.0).
"""
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter

# the services every rclpy node has for its parameters (not proxied as services of their own)
PARAMETER_SERVICES = ('describe_parameters', 'get_parameters', 'get_parameter_types',
                      'list_parameters', 'set_parameters', 'set_parameters_atomically')


def widened(value, declared_type):
    """A ParameterValue, an integer (array) given for a double (array) one made that double."""
    if value.type == ParameterType.PARAMETER_INTEGER and \
            declared_type == ParameterType.PARAMETER_DOUBLE:
        value.type, value.double_value = ParameterType.PARAMETER_DOUBLE, float(value.integer_value)
    elif value.type == ParameterType.PARAMETER_INTEGER_ARRAY and \
            declared_type == ParameterType.PARAMETER_DOUBLE_ARRAY:
        value.type = ParameterType.PARAMETER_DOUBLE_ARRAY
        value.double_array_value = [float(v) for v in value.integer_array_value]
    return value


def parameter_msg(name, python_value, declared_type):
    """rcl_interfaces/Parameter of a Python value (typed as rclpy types it, then widened)."""
    value = Parameter(name, value=python_value).get_parameter_value()
    return ParameterMsg(name=name, value=widened(value, declared_type))
