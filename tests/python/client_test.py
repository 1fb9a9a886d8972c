#!/usr/bin/python3
"""ctest python/client: the Python module against a real cvbar-trackd.

The daemon runs `source.kind: poses`, whose paths are a pure function of
(object, time) (server/sources/pose_generator.h), so every received pose is
checked against the truth computed here from the same formula.

    /usr/bin/python3 tests/python/client_test.py --trackd build/bin/cvbar-trackd
"""
import argparse
import math
import os
import re
import socket
import subprocess
import sys
import tempfile
import threading
import time
import unittest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..',
                                'client', 'python'))
from cvbar import CvbarError, FrameError, PoseClient  # noqa: E402
from cvbar.client import encode_varint  # noqa: E402

TRACKD = None
OBJECTS = 4
FPS = 500


def truth(i, n, t_ns):
    """Position (m) of generator object i of n at t_ns: pose_generator.h's formula."""
    t, p = t_ns * 1e-9, 2 * math.pi * i / n
    return (0.20 * math.sin(2 * math.pi * 0.25 * t + p),
            0.15 * math.sin(2 * math.pi * 0.40 * t + 2 * p),
            0.60 + 0.10 * math.sin(2 * math.pi * 0.15 * t + p))


def truth_yaw(i, n, t_ns):
    return 0.5 * math.sin(2 * math.pi * 0.20 * t_ns * 1e-9 + 2 * math.pi * i / n)


def name(i):
    return {0: 'head', 1: 'wand'}.get(i, 'object%d' % i)


def near(a, b, tol=1e-9):
    return all(abs(x - y) <= tol for x, y in zip(a, b))


class Daemon:
    def __init__(self, tokens=None):
        self.dir = tempfile.TemporaryDirectory(prefix='cvbar_py_')
        cfg = os.path.join(self.dir.name, 'poses.yaml')
        network = 'port: 0'
        if tokens:  # a token file, mode 0600 as the daemon demands
            path = os.path.join(self.dir.name, 'tokens')
            fd = os.open(path, os.O_WRONLY | os.O_CREAT, 0o600)
            os.write(fd, ''.join('%s %s\n' % (role, t) for role, t in tokens).encode())
            os.close(fd)
            network += ', token_file: ' + path
        with open(cfg, 'w') as f:
            f.write('source: {kind: poses, objects: %d, fps: %d, realtime: true}\n'
                    'network: {%s}\nstats_interval_s: 0\n' % (OBJECTS, FPS, network))
        self.log_path = os.path.join(self.dir.name, 'trackd.log')
        self.log = open(self.log_path, 'w')
        self.proc = subprocess.Popen([TRACKD, '--config', cfg], stdout=self.log,
                                     stderr=subprocess.STDOUT)
        self.port = None
        for _ in range(200):  # the daemon logs the port it bound (port 0: any)
            with open(self.log_path) as f:
                m = re.search(r'serving cvbar\.v1 on [^\s]+:(\d+)', f.read())
            if m:
                self.port = int(m.group(1))
                break
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        if self.port is None:
            self.stop()
            with open(self.log_path) as f:
                raise RuntimeError('cvbar-trackd did not start: ' + f.read())

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.log.close()
        return self.proc.returncode


class ClientAgainstDaemon(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.daemon = Daemon()

    @classmethod
    def tearDownClass(cls):
        cls.daemon.stop()

    def client(self):
        c = PoseClient('127.0.0.1', self.daemon.port, timeout=5.0)
        c.connect()
        self.addCleanup(c.close)
        return c

    def test_hello(self):
        c = self.client()
        self.assertEqual(c.hello.protocol_version, 1)
        self.assertIn('pose-stream', list(c.hello.capabilities))

    def test_list_objects(self):
        objs = self.client().list_objects()
        self.assertEqual([o.name for o in objs], [name(i) for i in range(OBJECTS)])
        self.assertEqual([o.dof for o in objs], [6, 3, 6, 3])
        self.assertEqual(objs[0].kind, 'head')

    def test_stream_matches_the_known_paths(self):
        c = self.client()
        frames = c.subscribe()
        last_seq = None
        for _ in range(50):
            f = next(frames)
            self.assertEqual(len(f.objects), OBJECTS)
            if last_seq is not None:
                self.assertGreater(f.seq, last_seq)
            last_seq = f.seq
            self.assertGreaterEqual(f.t_publish_ns, f.t_capture_ns)
            for i, o in enumerate(f.objects):
                self.assertEqual(o.name, name(i))
                self.assertTrue(o.tracked)
                p = o.position_in_world
                self.assertTrue(near((p.x, p.y, p.z), truth(i, OBJECTS, f.t_capture_ns)),
                                (i, p, truth(i, OBJECTS, f.t_capture_ns)))
                if o.dof == 6:  # a turn about world y: q = (cos a/2, 0, sin a/2, 0)
                    q, a = o.world_from_object, truth_yaw(i, OBJECTS, f.t_capture_ns)
                    self.assertTrue(near((q.w, q.x, q.y, q.z),
                                         (math.cos(a / 2), 0, math.sin(a / 2), 0)))

    def test_subscribe_filter_and_rate(self):
        c = self.client()
        frames = c.subscribe(objects=['wand'], max_rate_hz=50)
        got = [next(frames) for _ in range(5)]
        for f in got:
            self.assertEqual([o.name for o in f.objects], ['wand'])
        gaps = [b.t_capture_ns - a.t_capture_ns for a, b in zip(got, got[1:])]
        self.assertTrue(all(g >= 20_000_000 for g in gaps), gaps)  # stream times, not wall

    def test_get_pose_at_a_streamed_time_is_the_truth(self):
        c = self.client()
        f = next(c.subscribe())
        for i in range(OBJECTS):
            pose = c.get_pose(name(i), at_ns=f.t_capture_ns)
            p = pose.position_in_world
            self.assertTrue(near((p.x, p.y, p.z), truth(i, OBJECTS, f.t_capture_ns), 1e-6),
                            (i, p))
        latest = c.get_pose('head')
        self.assertTrue(latest.tracked)
        self.assertEqual(latest.dof, 6)

    def test_get_pose_of_an_unknown_object(self):
        with self.assertRaises(CvbarError) as e:
            self.client().get_pose('nobody')
        self.assertEqual(e.exception.code, 'NOT_FOUND')
        self.assertIn('nobody', str(e.exception))

    def test_stats(self):
        c = self.client()
        s = c.stats()
        self.assertGreater(s['tracker.frames'], 0)
        self.assertGreaterEqual(s['server.clients'], 1)

    def test_clock_offset(self):
        c = self.client()
        offset, uncertainty = c.clock_offset()
        # Loopback, one CLOCK_MONOTONIC: the offset is within the round trip.
        self.assertLess(abs(offset), max(uncertainty, 1) + 200_000)
        self.assertGreater(uncertainty, 0)


READ_TOKEN = 'read-token-0123456789abcdef'


class ClientWithTokens(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.daemon = Daemon(tokens=[('read', READ_TOKEN)])

    @classmethod
    def tearDownClass(cls):
        cls.daemon.stop()

    def test_read_token_authenticates(self):
        c = PoseClient('127.0.0.1', self.daemon.port, timeout=5.0, token=READ_TOKEN)
        c.connect()
        self.addCleanup(c.close)
        self.assertTrue(c.hello.auth_required)
        self.assertEqual(c.role, 'read')
        self.assertEqual(c.get_pose('head').name, 'head')

    def test_no_token_and_a_wrong_token_are_refused(self):
        for token in ('', 'wrong-token-0123456789abcdef'):
            c = PoseClient('127.0.0.1', self.daemon.port, timeout=5.0, token=token)
            with self.assertRaises(CvbarError) as e:
                c.connect()
            self.assertEqual(e.exception.code, 'UNAUTHENTICATED', token)
            c.close()


class BadServer(unittest.TestCase):
    """A fake server whose second frame claims more than 1 MiB."""

    def serve(self, payload):
        srv = socket.socket()
        srv.bind(('127.0.0.1', 0))
        srv.listen(1)
        self.addCleanup(srv.close)

        def run():
            conn, _ = srv.accept()
            with conn:
                conn.sendall(payload)
                try:
                    conn.recv(1)  # hold the connection until the client closes it
                except OSError:
                    pass
        t = threading.Thread(target=run, daemon=True)
        t.start()
        return srv.getsockname()[1]

    def test_oversize_length_prefix_is_refused_before_the_payload(self):
        port = self.serve(encode_varint(2 << 20))  # 2 MiB announced, nothing sent
        c = PoseClient('127.0.0.1', port, timeout=5.0)
        with self.assertRaises(FrameError) as e:
            c.connect()
        self.assertIn('2097152 bytes exceeds the 1048576-byte limit', str(e.exception))

    def test_overlong_varint_is_refused(self):
        port = self.serve(b'\xff' * 11)
        with self.assertRaises(FrameError) as e:
            PoseClient('127.0.0.1', port, timeout=5.0).connect()
        self.assertIn('length prefix', str(e.exception))

    def test_garbage_payload_is_refused(self):
        port = self.serve(encode_varint(3) + b'\xff\xff\xff')
        with self.assertRaises(FrameError) as e:
            PoseClient('127.0.0.1', port, timeout=5.0).connect()
        self.assertIn('unparseable frame of 3 bytes', str(e.exception))


if __name__ == '__main__':
    ap = argparse.ArgumentParser()
    ap.add_argument('--trackd', required=True)
    args, rest = ap.parse_known_args()
    TRACKD = args.trackd
    unittest.main(argv=[sys.argv[0]] + rest, verbosity=2)
