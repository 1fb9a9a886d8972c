"""PoseClient: a blocking client of cvbar-trackd (cvbar.v1, see proto/README.md).

Framing: every frame is a base-128 varint payload length followed by one
serialised cvbar.v1.Message. A length over max_frame_bytes (1 MiB) is refused
before any of the payload is read, so a broken or hostile server cannot make
the client allocate. Times are int64 ns on the daemon's CLOCK_MONOTONIC;
clock_offset() maps them to this host's time.monotonic_ns().

Errors: CvbarError(code, message) for a query the server refused (code is the
ErrorCode name without its prefix, e.g. 'NOT_FOUND'); FrameError for a broken
stream (the connection is closed); socket.timeout / ConnectionError from the
socket itself. Not thread-safe: one client per thread.
"""

import os
import socket
import sys
import time
from collections import deque


def _import_proto():
    try:
        from cvbar_proto import cvbar_pb2
        return cvbar_pb2
    except ImportError:
        pass
    here = os.path.dirname(os.path.abspath(__file__))
    candidates = [os.environ.get('CVBAR_PROTO_PYTHONPATH', ''),
                  os.path.join(here, '..', '..', '..', 'build', 'python')]
    for c in candidates:
        if c and os.path.isfile(os.path.join(c, 'cvbar_proto', 'cvbar_pb2.py')):
            sys.path.insert(0, os.path.abspath(c))
            from cvbar_proto import cvbar_pb2
            return cvbar_pb2
    raise ImportError('cvbar: no cvbar_proto/cvbar_pb2.py (build the cvbar_python target, '
                      'or set CVBAR_PROTO_PYTHONPATH to build/python)')


pb = _import_proto()

MAX_FRAME_BYTES = 1 << 20  # the server's limit too (proto/framing.h)
_MAX_VARINT_BYTES = 10


class CvbarError(Exception):
    """A query the server answered with an Error (the connection stays up)."""

    def __init__(self, code, message):
        super().__init__('%s: %s' % (code, message))
        self.code = code
        self.message = message


class FrameError(Exception):
    """The byte stream broke the framing; the client has closed the connection."""


def encode_varint(value):
    out = bytearray()
    while True:
        b = value & 0x7F
        value >>= 7
        if value:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


def encode_frame(message, max_frame_bytes=MAX_FRAME_BYTES):
    payload = message.SerializeToString()
    if len(payload) > max_frame_bytes:
        raise FrameError('frame of %d bytes exceeds the %d-byte limit' %
                         (len(payload), max_frame_bytes))
    return encode_varint(len(payload)) + payload


def _has_field(message_class, name):
    return name in message_class.DESCRIPTOR.fields_by_name


def _code_name(code):
    name = pb.ErrorCode.Name(code) if code in pb.ErrorCode.values() else str(code)
    return name[len('ERROR_CODE_'):] if name.startswith('ERROR_CODE_') else name


class PoseClient:
    """One TCP connection to cvbar-trackd. connect() reads the server's Hello."""

    def __init__(self, host='127.0.0.1', port=7700, timeout=5.0, client_name='cvbar-python',
                 max_frame_bytes=MAX_FRAME_BYTES, token=None):
        self.host, self.port, self.timeout = host, port, timeout
        # The access token (server/net/README.md, Security model): sent after the Hello when
        # the server requires one; None reads $CVBAR_TOKEN.
        self.token = token if token is not None else os.environ.get('CVBAR_TOKEN')
        self.role = None  # 'read' or 'control' once authenticated
        self.client_name = client_name
        self.max_frame_bytes = max_frame_bytes
        self.hello = None  # cvbar.v1.Hello once connected
        self.latest_world = None  # newest WorldSnapshot pushed to a subscriber
        self._sock = None
        self._buf = bytearray()
        self._frames = deque(maxlen=256)  # PoseFrames read while waiting for a reply
        self._next_id = 1
        self._filter = None  # client-side object filter (set of names) or None
        self._min_period_ns = 0
        self._last_t = None  # t_capture_ns of the last frame handed out

    # ------------------------------------------------------------ connection

    def connect(self):
        self.close()
        self._sock = socket.create_connection((self.host, self.port), timeout=self.timeout)
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        msg = self._read_message(time.monotonic() + self.timeout)
        kind = msg.WhichOneof('body')
        if kind == 'error':
            self.close()
            raise CvbarError(_code_name(msg.error.code), msg.error.message)
        if kind != 'hello':
            self.close()
            raise FrameError('expected Hello as the first message, got %s' % kind)
        self.hello = msg.hello
        if _has_field(type(self.hello), 'auth_required') and self.hello.auth_required:
            if not self.token:
                self.close()
                raise CvbarError('UNAUTHENTICATED', '%s:%d requires a token (token= or $CVBAR_TOKEN)'
                                 % (self.host, self.port))
            token = self.token
            try:
                reply = self._query(lambda q: setattr(q.authenticate, 'token', token))
            except CvbarError:
                self.close()
                raise
            self.role = reply.auth.role
        return self.hello

    def close(self):
        if self._sock is not None:
            self._sock.close()
        self._sock = None
        self._buf.clear()
        self._frames.clear()

    def __enter__(self):
        if self._sock is None:
            self.connect()
        return self

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------ framing

    def _recv_some(self, deadline):
        left = deadline - time.monotonic()
        if left <= 0:
            raise socket.timeout('cvbar: no data from %s:%d within %.1f s' %
                                 (self.host, self.port, self.timeout))
        self._sock.settimeout(left)
        data = self._sock.recv(65536)
        if not data:
            self.close()
            raise ConnectionError('cvbar: %s:%d closed the connection' % (self.host, self.port))
        self._buf += data

    def _read_message(self, deadline):
        """The next Message from the stream; blocks until `deadline` (time.monotonic())."""
        if self._sock is None:
            raise ConnectionError('cvbar: not connected')
        while True:
            # The length prefix: 7 bits a byte, least significant first.
            length, shift, used = 0, 0, 0
            complete = False
            for b in self._buf[:_MAX_VARINT_BYTES]:
                length |= (b & 0x7F) << shift
                shift += 7
                used += 1
                if not b & 0x80:
                    complete = True
                    break
            if not complete and len(self._buf) >= _MAX_VARINT_BYTES:
                self.close()
                raise FrameError('frame length prefix longer than %d bytes' % _MAX_VARINT_BYTES)
            if complete:
                if length > self.max_frame_bytes:
                    self.close()
                    raise FrameError('frame of %d bytes exceeds the %d-byte limit' %
                                     (length, self.max_frame_bytes))
                if len(self._buf) >= used + length:
                    payload = bytes(self._buf[used:used + length])
                    del self._buf[:used + length]
                    msg = pb.Message()
                    try:
                        msg.ParseFromString(payload)
                    except Exception as e:  # google.protobuf.message.DecodeError
                        self.close()
                        raise FrameError('unparseable frame of %d bytes: %s' % (length, e))
                    return msg
            self._recv_some(deadline)

    def _send(self, message):
        if self._sock is None:
            raise ConnectionError('cvbar: not connected')
        self._sock.sendall(encode_frame(message, self.max_frame_bytes))

    def _handle_push(self, msg):
        """Keeps what the server pushes unasked; returns True if it was a push."""
        kind = msg.WhichOneof('body')
        if kind == 'pose_frame':
            self._frames.append(msg.pose_frame)
            return True
        if kind == 'world':
            self.latest_world = msg.world
            return True
        if kind == 'error':
            self.close()
            raise CvbarError(_code_name(msg.error.code), msg.error.message)
        return kind != 'reply'  # bodies of newer servers are ignored

    # ------------------------------------------------------------ queries

    def _query(self, fill):
        """Sends a Query (fill(query) sets its kind) and returns its Reply."""
        msg = pb.Message()
        q = msg.query
        q.request_id = self._next_id
        self._next_id += 1
        fill(q)
        self._send(msg)
        deadline = time.monotonic() + self.timeout
        while True:
            got = self._read_message(deadline)
            if self._handle_push(got):
                continue
            if got.reply.request_id != q.request_id:
                continue  # a late reply to a query that timed out
            if got.reply.WhichOneof('result') == 'error':
                raise CvbarError(_code_name(got.reply.error.code), got.reply.error.message)
            return got.reply

    def get_pose(self, name, at_ns=None):
        """cvbar.v1.ObjectPose of `name`, latest or at daemon time at_ns (interpolated)."""
        def fill(q):
            q.get_pose.name = name
            if at_ns is not None:
                q.get_pose.at_ns = int(at_ns)
        return self._query(fill).pose

    def list_objects(self):
        """[cvbar.v1.ObjectInfo]: name, kind, dof of every tracked object."""
        return list(self._query(lambda q: q.list_objects.SetInParent()).objects.objects)

    def stats(self):
        """{name: value} of the daemon's figures (rates Hz, latencies ms, counters)."""
        return dict(self._query(lambda q: q.get_stats.SetInParent()).stats.values)

    def clock_offset(self, samples=8):
        """(offset_ns, uncertainty_ns): daemon_time ~= time.monotonic_ns() + offset_ns.

        NTP's four timestamps t1 (client send), t2 (server receive), t3
        (server send), t4 (client receive): offset ((t2 - t1) + (t3 - t4)) / 2,
        uncertainty half the round trip less the server's time; the sample with
        the shortest round trip wins. CvbarError('UNIMPLEMENTED', ...) when the
        server (or this build's proto) has no clock sync (Query.clock_sync).
        """
        if not _has_field(pb.Query, 'clock_sync'):
            raise CvbarError('UNIMPLEMENTED', 'clock sync: this build\'s proto/cvbar.proto has no '
                             'Query.clock_sync (field 8); rebuild with the clock sync addition')
        best = None
        for _ in range(samples):
            t1 = time.monotonic_ns()

            def fill(q):
                q.clock_sync.client_send_ns = t1
            try:
                reply = self._query(fill)
            except CvbarError as e:
                if e.code == 'UNIMPLEMENTED':
                    raise CvbarError('UNIMPLEMENTED', 'clock sync: the server does not answer '
                                     'Query.clock_sync: ' + e.message)
                raise
            t4 = time.monotonic_ns()
            c = reply.clock
            t2, t3 = c.server_receive_ns, c.server_send_ns
            delay = (t4 - t1) - (t3 - t2)
            offset = ((t2 - t1) + (t3 - t4)) // 2
            if best is None or delay < best[1]:
                best = (offset, delay)
        return best[0], best[1] // 2

    # ------------------------------------------------------------ stream

    def subscribe(self, objects=None, max_rate_hz=0):
        """Starts the PoseFrame stream; returns an iterator of cvbar.v1.PoseFrame.

        objects: names to keep (None: all); max_rate_hz: at most this many
        frames a second (0: every frame). Both are sent to the server (issue 9's
        Subscribe fields 2 and 3) when this build's proto has them, and applied
        here as well, so an older server gives the same result.
        """
        msg = pb.Message()
        msg.subscribe.client_name = self.client_name
        if objects is not None and _has_field(pb.Subscribe, 'objects'):
            msg.subscribe.objects.extend(objects)
        if max_rate_hz and _has_field(pb.Subscribe, 'max_rate_hz'):
            msg.subscribe.max_rate_hz = float(max_rate_hz)
        self._filter = set(objects) if objects is not None else None
        self._min_period_ns = int(1e9 / max_rate_hz) if max_rate_hz else 0
        self._send(msg)
        return self.frames()

    def next_frame(self):
        """The next PoseFrame of the stream, in order (filtered as subscribe() asked)."""
        deadline = time.monotonic() + self.timeout
        while True:
            while not self._frames:
                self._handle_push(self._read_message(deadline))
            f = self._frames.popleft()
            if self._min_period_ns and self._last_t is not None and \
                    f.t_capture_ns - self._last_t < self._min_period_ns:
                continue
            self._last_t = f.t_capture_ns
            if self._filter is not None:
                keep = [o for o in f.objects if o.name in self._filter]
                del f.objects[:]
                f.objects.extend(keep)
            return f

    def frames(self):
        """Iterator of next_frame() until the connection closes."""
        while True:
            yield self.next_frame()
