"""A Foxglove WebSocket client for the live-view tests (no tests here).

It speaks the protocol as the Foxglove app does, with the `websockets` package: JSON text
frames (serverInfo, advertise, advertiseServices, getParameters, setParameters,
parameterValues, status) and binary frames, opcode first, little endian:
  server -> client: 1 message data (u32 subscription, u64 log time, payload), 2 time (u64),
      3 service call response (u32 service, u32 call, u32 encoding length, encoding, payload),
      5 playback state (u8 status, u64 time, f32 speed, u8 did seek, u32 id length, id);
  client -> server: 2 service call request (u32 service, u32 call, u32 encoding length,
      encoding, payload), 3 playback control request (u8 command 0 play / 1 pause, f32 speed,
      u8 has seek, u64 seek time, u32 id length, id).
Payloads are CDR, serialised and read back with rclpy (the ROS types' own serialiser).
"""
import asyncio
import json
import struct
import time

import websockets

SUBPROTOCOLS = ['foxglove.sdk.v1', 'foxglove.websocket.v1']
PLAYBACK_STATUS = ('playing', 'paused', 'buffering', 'ended')


class FoxgloveClient:
    """One connection; `frames` of every kind are collected as they come."""

    def __init__(self, ws):
        self.ws = ws
        self.server_info = None
        self.services = {}          # name -> advertised service
        self.statuses = []          # status messages
        self.parameter_values = {}  # request id -> parameters
        self.responses = {}         # call id -> (encoding, payload)
        self.playback_states = []   # dicts
        self.times = []
        self.channels = {}          # topic -> advertised channel
        self.messages = {}          # topic -> [(log time, CDR payload)]
        self._subscriptions = {}    # subscription id -> topic

    @classmethod
    async def connect(cls, port, proc, timeout_s=90.0):
        """Connect once the server listens (the process `proc` must stay alive meanwhile)."""
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                ws = await websockets.connect(f'ws://127.0.0.1:{port}',
                                              subprotocols=SUBPROTOCOLS, max_size=None)
                return cls(ws)
            except OSError:
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise AssertionError('no Foxglove server to connect to') from None
                await asyncio.sleep(0.2)

    async def pump(self, seconds):
        """Read frames for `seconds`."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                frame = await asyncio.wait_for(self.ws.recv(), max(end - time.monotonic(), 0.01))
            except asyncio.TimeoutError:
                return
            except websockets.ConnectionClosed:
                return
            self._take(frame)

    async def until(self, predicate, timeout_s, what):
        """Read frames until predicate() holds; AssertionError naming `what` after timeout_s."""
        end = time.monotonic() + timeout_s
        while not predicate():
            if time.monotonic() > end:
                raise AssertionError(f'{what}: not within {timeout_s} s (status: '
                                     f'{[s["message"] for s in self.statuses]})')
            await self.pump(0.1)

    def _take(self, frame):
        if isinstance(frame, str):
            op = json.loads(frame)
            kind = op['op']
            if kind == 'serverInfo':
                self.server_info = op
            elif kind == 'advertise':
                self.channels.update({c['topic']: c for c in op['channels']})
            elif kind == 'advertiseServices':
                self.services.update({s['name']: s for s in op['services']})
            elif kind == 'status':
                self.statuses.append(op)
            elif kind == 'serviceCallFailure':
                self.responses[op['callId']] = ('failure', op['message'])
            elif kind == 'parameterValues':
                self.parameter_values[op.get('id')] = {p['name']: p for p in op['parameters']}
            return
        opcode = frame[0]
        if opcode == 1:
            sub_id, log_time = struct.unpack_from('<IQ', frame, 1)
            self.messages.setdefault(self._subscriptions[sub_id], []).append(
                (log_time, frame[13:]))
        elif opcode == 2:
            self.times.append(struct.unpack_from('<Q', frame, 1)[0])
        elif opcode == 3:
            _service, call, length = struct.unpack_from('<III', frame, 1)
            self.responses[call] = (frame[13:13 + length].decode(), frame[13 + length:])
        elif opcode == 5:
            status, now, speed, did_seek, length = struct.unpack_from('<BQfBI', frame, 1)
            self.playback_states.append({
                'status': PLAYBACK_STATUS[status], 'time_ns': now, 'speed': speed,
                'did_seek': bool(did_seek), 'request_id': frame[19:19 + length].decode()})

    async def subscribe(self, topic, timeout_s=30):
        """Subscribe to the channel of `topic` once it is advertised."""
        await self.until(lambda: topic in self.channels, timeout_s, f'channel {topic}')
        sub_id = len(self._subscriptions) + 1
        self._subscriptions[sub_id] = topic
        await self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': sub_id, 'channelId': self.channels[topic]['id']}]}))

    async def get_parameters(self, names, request_id):
        """parameterValues of a getParameters request: {name: parameter}."""
        await self.ws.send(json.dumps({'op': 'getParameters', 'parameterNames': names,
                                       'id': request_id}))
        await self.until(lambda: request_id in self.parameter_values, 15, request_id)
        return self.parameter_values[request_id]

    async def set_parameters(self, parameters, request_id):
        """parameterValues of a setParameters request."""
        await self.ws.send(json.dumps({'op': 'setParameters', 'parameters': parameters,
                                       'id': request_id}))
        await self.until(lambda: request_id in self.parameter_values, 15, request_id)
        return self.parameter_values[request_id]

    async def call_service(self, name, payload, call_id):
        """(encoding, payload) of the response to a CDR request to advertised service `name`.

        A serviceCallFailure comes back as ('failure', its message).
        """
        encoding = b'cdr'
        frame = struct.pack('<BIII', 2, self.services[name]['id'], call_id, len(encoding))
        await self.ws.send(frame + encoding + payload)
        await self.until(lambda: call_id in self.responses, 15, f'response to {name}')
        return self.responses[call_id]

    async def playback_control(self, play, speed, seek_ns, request_id):
        """The playback state the server answers a playback control request with."""
        rid = request_id.encode()
        frame = struct.pack('<BBfBQI', 3, 0 if play else 1, speed, seek_ns is not None,
                            seek_ns or 0, len(rid)) + rid
        await self.ws.send(frame)
        await self.until(lambda: any(s['request_id'] == request_id
                                     for s in self.playback_states), 15, request_id)
        return next(s for s in self.playback_states if s['request_id'] == request_id)

    async def close(self):
        """Close the connection."""
        await self.ws.close()
