"""What a Foxglove client may do on the live server besides watching: act on the graph.

Call services, get and set parameters, control a playing bag. The server node
(foxglove_server) advertises; this answers.

- Services: the controller manager's and the bag player's services (std_srvs/Trigger and
  rcl_interfaces/SetParameters) under their ROS names, with their ROS types (`ros2msg`
  schemas of the installed `.srv`, CDR payloads): a request is deserialised with rclpy,
  forwarded to the ROS service, and its reply serialised back.
- Parameters: every node's parameters as `/node.name` (foxglove_bridge's naming). A set goes
  to the node's own parameter service, so the node's checks decide (type, read-only, range,
  callbacks: the same as `ros2 param set`); a refusal keeps the value and comes back as a
  warning status with the node's reason.
- Playback control (`play --foxglove`): play/pause/seek/speed through the player's services.
- Read-only: no services, no playback control; parameters are read, a set is refused.

The SDK calls these from its own threads while the node's executor spins elsewhere, so the
calls go through a private node with its own executor, one call at a time.
"""
import importlib
import json
import threading

from foxglove import (
    MessageSchema,
    Parameter,
    ParameterType,
    Schema,
    Service,
    ServiceSchema,
    StatusLevel,
)
from foxglove.websocket import (
    PlaybackCommand,
    PlaybackState,
    PlaybackStatus,
    ServerListener,
)
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType as RosType
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import parameter_value_to_python
from rclpy.serialization import deserialize_message, serialize_message
from std_srvs.srv import Trigger

from thermal_mgmt import topics
from thermal_mgmt.bag import msgdefs
from thermal_mgmt.nodes.remote_params import PARAMETER_SERVICES, parameter_msg

# nodes whose control services are offered, and the service types that are forwarded
CONTROLLED_NODES = (f'/{topics.MANAGER_NODE}', f'/{topics.BAG_PLAYER_NODE}')
FORWARDED_TYPES = ('std_srvs/srv/Trigger', 'rcl_interfaces/srv/SetParameters')
PLAYER = f'/{topics.BAG_PLAYER_NODE}'
CALL_TIMEOUT_S = 3.0
FIRST_CALL_TIMEOUT_S = 10.0
_FLOAT_TYPES = {RosType.PARAMETER_DOUBLE: ParameterType.Float64,
                RosType.PARAMETER_DOUBLE_ARRAY: ParameterType.Float64Array}


def service_class(type_name):
    """The generated class of `pkg/srv/Name`."""
    package, _, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.srv'), name)


def forwarded(name, type_name):
    """True for a control service the live view offers (not the nodes' parameter services)."""
    node, _, leaf = name.rpartition('/')
    return node in CONTROLLED_NODES and type_name in FORWARDED_TYPES \
        and leaf not in PARAMETER_SERVICES


class Controls(ServerListener):
    """The SDK's listener: parameters and playback; `service()` builds a forwarded service."""

    def __init__(self, node, read_only=False):
        self.read_only = read_only
        self.server = None      # set once the server runs (status messages)
        self._node = _private_node(node)
        self._executor = SingleThreadedExecutor(context=node.context)
        self._executor.add_node(self._node)
        self._clients = {}
        self._lock = threading.Lock()
        self._own = node.get_fully_qualified_name()

    def close(self):
        """Destroy the private node."""
        self._executor.shutdown()
        self._node.destroy_node()

    # -- calls ----------------------------------------------------------------------------
    def _client(self, srv_class, name):
        """The client of `name` and whether it is new (the lock is held)."""
        client = self._clients.get(name)
        if client is not None:
            return client, False
        client = self._clients[name] = self._node.create_client(srv_class, name)
        return client, True

    def call(self, srv_class, name, request, timeout_s=CALL_TIMEOUT_S):
        """The reply of ROS service `name` (RuntimeError if it does not answer)."""
        with self._lock:
            client, new = self._client(srv_class, name)
            if new:
                # discovery matches the reply path after the request path: a first call waits
                # longer (seconds on a loaded machine)
                timeout_s = max(timeout_s, FIRST_CALL_TIMEOUT_S)
            if not client.wait_for_service(timeout_sec=timeout_s):
                raise RuntimeError(f'{name}: no service')
            future = client.call_async(request)
            self._executor.spin_until_future_complete(future, timeout_sec=timeout_s)
            if not future.done():
                raise RuntimeError(f'{name}: no answer within {timeout_s:g} s')
            return future.result()

    def service(self, name, type_name):
        """A foxglove Service that forwards to ROS service `name` of type `type_name`."""
        srv_class = service_class(type_name)
        with self._lock:    # the client now: discovered by the time someone calls
            self._client(srv_class, name)
        request_text, response_text = msgdefs.service_definitions(type_name)
        schema = ServiceSchema(
            name=type_name,
            request=MessageSchema(encoding='cdr', schema=Schema(
                name=f'{type_name}_Request', encoding='ros2msg', data=request_text.encode())),
            response=MessageSchema(encoding='cdr', schema=Schema(
                name=f'{type_name}_Response', encoding='ros2msg', data=response_text.encode())))

        def handler(request):
            ros_request = deserialize_message(request.payload, srv_class.Request)
            return serialize_message(self.call(srv_class, name, ros_request))
        return Service(name, schema=schema, handler=handler)

    # -- parameters ------------------------------------------------------------------------
    def _nodes(self):
        """The nodes that serve their parameters (not this server's own)."""
        suffix = '/list_parameters'
        return sorted(name[:-len(suffix)] for name, _ in
                      self._node.get_service_names_and_types()
                      if name.endswith(suffix) and name[:-len(suffix)] != self._own)

    def _node_values(self, node, names=None):
        """{name: (python value, ROS type)} of a node's parameters (all, or `names`)."""
        if names is None:
            names = self.call(ListParameters, f'{node}/list_parameters', ListParameters.Request(),
                              timeout_s=1.0).result.names
        reply = self.call(GetParameters, f'{node}/get_parameters',
                          GetParameters.Request(names=list(names)), timeout_s=1.0)
        return {n: (parameter_value_to_python(v), v.type) for n, v in zip(names, reply.values)
                if v.type != RosType.PARAMETER_NOT_SET}

    @staticmethod
    def _foxglove(node, name, value, ros_type):
        if ros_type == RosType.PARAMETER_BYTE_ARRAY:
            return Parameter(f'{node}.{name}', value=bytes(value))
        return Parameter(f'{node}.{name}', value=value, type=_FLOAT_TYPES.get(ros_type))

    def _values(self, wanted):
        """Foxglove Parameters of the `wanted` names (`/node.param`); every one if empty."""
        by_node = {}
        for full in wanted:
            node, _, name = full.partition('.')
            by_node.setdefault(node, []).append(name)
        out = []
        for node in (by_node or self._nodes()):
            try:
                values = self._node_values(node, by_node.get(node))
            except RuntimeError:
                continue       # a node without parameter services, or gone
            out += [self._foxglove(node, n, v, t) for n, (v, t) in sorted(values.items())]
        return out

    def on_get_parameters(self, client, param_names, request_id=None):
        """The values, from each node's get_parameters."""
        return self._values(param_names)

    def on_set_parameters(self, client, parameters, request_id=None):
        """Set through each node's set_parameters (its checks); the values in force after."""
        names = [p.name for p in parameters]
        if self.read_only:
            self._status('the live view is read-only (--foxglove-read-only): nothing set',
                         StatusLevel.Warning)
            return self._values(names)
        for p in parameters:
            node, _, name = p.name.partition('.')
            try:
                described = self.call(DescribeParameters, f'{node}/describe_parameters',
                                      DescribeParameters.Request(names=[name])).descriptors
                msg = parameter_msg(name, p.get_value(), described[0].type if described
                                    else RosType.PARAMETER_NOT_SET)
                result = self.call(SetParameters, f'{node}/set_parameters',
                                   SetParameters.Request(parameters=[msg])).results[0]
            except (RuntimeError, TypeError, ValueError) as exc:
                self._status(f'{p.name}: not set ({exc})', StatusLevel.Warning)
                continue
            if not result.successful:
                self._status(f'{p.name}: refused by {node} ({result.reason})',
                             StatusLevel.Warning)
        return self._values(names)

    def parameter_event(self, event):
        """Foxglove Parameters of an rcl_interfaces/ParameterEvent (new and changed values)."""
        return [self._foxglove(event.node, p.name, parameter_value_to_python(p.value),
                               p.value.type)
                for p in list(event.new_parameters) + list(event.changed_parameters)]

    def _status(self, message, level):
        if self.server is not None:
            self.server.publish_status(message, level)

    # -- playback -------------------------------------------------------------------------
    def on_playback_control_request(self, playback_control_request):
        """Pause/play, seek, speed through the player's services; the state it then reports."""
        req = playback_control_request
        if self.read_only:
            return None
        try:
            verb = 'pause' if req.playback_command == PlaybackCommand.Pause else 'resume'
            self.call(Trigger, f'{PLAYER}/{verb}', Trigger.Request())
            if req.seek_time is not None:
                self._player_set('seek', time_ns=int(req.seek_time))
            state = self._player_set('set_rate', rate=float(req.playback_speed))
        except RuntimeError as exc:
            self._status(f'playback control: {exc}', StatusLevel.Error)
            return None
        return PlaybackState(
            status=PlaybackStatus.Paused if state['paused'] else PlaybackStatus.Playing,
            current_time=int(state['bag_time_ns']), playback_speed=float(state['rate']),
            did_seek=req.seek_time is not None, request_id=req.request_id)

    def _player_set(self, service, **values):
        request = SetParameters.Request(parameters=[
            ParameterMsg(name=k, value=parameter_msg(k, v, RosType.PARAMETER_NOT_SET).value)
            for k, v in values.items()])
        result = self.call(SetParameters, f'{PLAYER}/{service}', request).results[0]
        if not result.successful:
            raise RuntimeError(f'{PLAYER}/{service}: {result.reason}')
        return json.loads(result.reason)


def _private_node(node):
    from rclpy.node import Node
    return Node(f'{node.get_name()}_calls', namespace=node.get_namespace(),
                context=node.context, start_parameter_services=False, enable_rosout=False)

