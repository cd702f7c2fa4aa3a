"""The CDR layout of the fixed-layout messages the graph publishes: decoded and encoded here.

Little-endian plain CDR (encapsulation header 00 01 00 00), each primitive aligned to its size
counted from the end of the header. The numpy column reader (`columns`) decodes bags with these
layouts; `encoder` serialises a message of one of these types with `struct`, which is a third
of what rclpy's own conversion and serialisation take, and `decoder` reads one into a view with
the message's attributes (a quarter less per delivery than rclpy's message). The encoders write
zeros where Fast CDR leaves its alignment padding as it was in memory, so the bytes can differ
there, never in a value (test_bag_columns.py decodes both with rclpy and rosbags).
"""
import struct

ENCAPSULATION = b'\x00\x01\x00\x00'   # little-endian plain CDR
HEADER_SIZE = len(ENCAPSULATION)

# Fixed-layout types: {type: ([(field, numpy type, offset after the header)], size with it)}
FIXED = {
    'std_msgs/msg/Float64': ([('data', '<f8', 0)], 12),
    'std_msgs/msg/Bool': ([('data', 'u1', 0)], 5),
    'rosgraph_msgs/msg/Clock': ([('stamp_sec', '<i4', 0), ('stamp_nanosec', '<u4', 4)], 12),
}
# Header-led types: stamp (sec, nanosec), frame_id (uint32 length with the NUL, characters),
# then these doubles, the first aligned to 8: {type: [double field names]}.
STAMPED = {
    'std_msgs/msg/Header': [],
    'sensor_msgs/msg/Temperature': ['temperature', 'variance'],
}

_FLOAT64 = struct.Struct('<4sd')
_CLOCK = struct.Struct('<4siI')
_STAMP = struct.Struct('<4siII')
_TWO_DOUBLES = struct.Struct('<dd')


def _float64(msg):
    return _FLOAT64.pack(ENCAPSULATION, msg.data)


def _bool(msg):
    return ENCAPSULATION + (b'\x01' if msg.data else b'\x00')


def _clock(msg):
    return _CLOCK.pack(ENCAPSULATION, msg.clock.sec, msg.clock.nanosec)


def _temperature(msg):
    header = msg.header
    name = header.frame_id.encode()
    head = _STAMP.pack(ENCAPSULATION, header.stamp.sec, header.stamp.nanosec, len(name) + 1)
    padding = -(12 + len(name) + 1) % 8
    return b''.join((head, name, b'\x00' * (1 + padding),
                     _TWO_DOUBLES.pack(msg.temperature, msg.variance)))


_ENCODERS = {
    'std_msgs/msg/Float64': _float64,
    'std_msgs/msg/Bool': _bool,
    'rosgraph_msgs/msg/Clock': _clock,
    'sensor_msgs/msg/Temperature': _temperature,
}


class Data:
    """A decoded Float64 or Bool: its `data`, as the message's attribute."""

    __slots__ = ('data',)

    def __init__(self, data):
        self.data = data


class Stamp:
    """builtin_interfaces/Time's fields."""

    __slots__ = ('sec', 'nanosec')

    def __init__(self, sec, nanosec):
        self.sec, self.nanosec = sec, nanosec


class Header:
    """std_msgs/Header's fields."""

    __slots__ = ('stamp', 'frame_id')

    def __init__(self, stamp, frame_id):
        self.stamp, self.frame_id = stamp, frame_id


class TemperatureView:
    """A decoded sensor_msgs/Temperature: header, temperature, variance."""

    __slots__ = ('header', 'temperature', 'variance')

    def __init__(self, header, temperature, variance):
        self.header, self.temperature, self.variance = header, temperature, variance


class ClockView:
    """A decoded rosgraph_msgs/Clock: its `clock` stamp."""

    __slots__ = ('clock',)

    def __init__(self, clock):
        self.clock = clock


_UNPACK_FLOAT64 = struct.Struct('<4sd').unpack
_UNPACK_CLOCK = _CLOCK.unpack
_UNPACK_STAMP = struct.Struct('<iII').unpack_from
_UNPACK_TWO_DOUBLES = _TWO_DOUBLES.unpack_from


def _decode_float64(data):
    if len(data) < 12:
        return None
    kind, value = _UNPACK_FLOAT64(data[:12])
    return Data(value) if kind == ENCAPSULATION else None


def _decode_bool(data):
    return Data(data[4] != 0) if data[:4] == ENCAPSULATION and len(data) >= 5 else None


def _decode_clock(data):
    if len(data) < 12:
        return None
    kind, sec, nanosec = _UNPACK_CLOCK(data[:12])
    return ClockView(Stamp(sec, nanosec)) if kind == ENCAPSULATION else None


def _decode_temperature(data):
    if data[:4] != ENCAPSULATION or len(data) < 17:
        return None
    sec, nanosec, length = _UNPACK_STAMP(data, 4)
    end = 16 + length
    first = 4 + (12 + length + 7) // 8 * 8
    if length < 1 or len(data) < first + 16 or data[end - 1] != 0:
        return None
    temperature, variance = _UNPACK_TWO_DOUBLES(data, first)
    return TemperatureView(Header(Stamp(sec, nanosec), data[16:end - 1].decode()),
                           temperature, variance)


_DECODERS = {
    'std_msgs/msg/Float64': _decode_float64,
    'std_msgs/msg/Bool': _decode_bool,
    'rosgraph_msgs/msg/Clock': _decode_clock,
    'sensor_msgs/msg/Temperature': _decode_temperature,
}


def decoder(msg_type):
    """For an rclpy message class, a function CDR bytes -> view, or None (not fixed-layout).

    The view has the message's attributes; the function returns None for bytes it does not
    read (big-endian CDR, a size that does not fit the layout).
    """
    return _DECODERS.get(type_name(msg_type))


def type_name(msg_type):
    """`pkg/msg/Name` of an rclpy message class."""
    module = msg_type.__module__.split('.')
    return f'{module[0]}/{module[1]}/{msg_type.__name__}'


def encoder(msg_type):
    """A function message -> CDR bytes for an rclpy message class, or None (not fixed-layout)."""
    return _ENCODERS.get(type_name(msg_type))
