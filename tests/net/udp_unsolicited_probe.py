#!/usr/bin/python3
"""Issue 16 item 3, measured: what a daemon sends to a UDP port that never asked.

Starts cvbar-trackd with a poses source (as tests/net/fanout_bench.cc does),
binds a loopback UDP port that never sends anything, sends one raw minimal
Subscribe with that udp_port over TCP, and counts for SECONDS the datagrams
and bytes that arrive on the silent port. Then closes the port (ICMP port
unreachable from then on) and reports how many more datagrams the daemon
says it sent (server.udp_datagrams) in another SECONDS. Prints one line per
figure; exits 0. Not a test (it measures, asserts nothing):

    tests/net/udp_unsolicited_probe.py --trackd build/bin/cvbar-trackd [--seconds 3] [--fps 500]
"""
import argparse
import os
import socket
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, '..', '..', 'client', 'python'))
from cvbar import PoseClient  # noqa: E402


def varint(n):
    out = bytearray()
    while n >= 0x80:
        out.append((n & 0x7F) | 0x80)
        n >>= 7
    out.append(n)
    return bytes(out)


def free_port():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def udp_datagrams(port):
    with PoseClient('127.0.0.1', port, timeout=5.0) as c:
        return int(c.stats().get('server.udp_datagrams', 0))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--trackd', required=True)
    ap.add_argument('--seconds', type=float, default=3.0)
    ap.add_argument('--fps', type=float, default=500)
    a = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix='udp_probe_')
    port = free_port()
    cfg = os.path.join(tmp, 'probe.yaml')
    with open(cfg, 'w') as f:
        f.write('source: {kind: poses, objects: 8, fps: %g, realtime: true}\n' % a.fps)
        f.write('network: {port: %d}\nstats_interval_s: 0\n' % port)
    log = open(os.path.join(tmp, 'trackd.log'), 'w')
    daemon = subprocess.Popen([a.trackd, '--config', cfg, '--log-level', 'warn'],
                              stdout=log, stderr=log)
    try:
        tcp = None
        for _ in range(200):
            try:
                tcp = socket.create_connection(('127.0.0.1', port), timeout=5)
                break
            except OSError:
                time.sleep(0.05)
        if tcp is None:
            print('probe: daemon did not listen', file=sys.stderr)
            return 1
        silent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        silent.bind(('127.0.0.1', 0))
        silent.settimeout(0.05)
        udp_port = silent.getsockname()[1]
        # Message{subscribe{udp_port}}: field 2 (subscribe), inside it field 4.
        subscribe = b'\x20' + varint(udp_port)
        message = b'\x12' + varint(len(subscribe)) + subscribe
        frame = varint(len(message)) + message
        tcp.sendall(frame)  # and never read the TCP side either
        t_end = time.monotonic() + a.seconds
        n = nbytes = 0
        while time.monotonic() < t_end:
            try:
                d = silent.recv(65536)
            except socket.timeout:
                continue
            n += 1
            nbytes += len(d)
        print('subscribe bytes: %d' % len(frame))
        print('received on the silent port in %.1f s: %d datagrams, %d bytes (x%.0f)' %
              (a.seconds, n, nbytes, nbytes / len(frame)))
        before = udp_datagrams(port)
        silent.close()
        time.sleep(a.seconds)
        after = udp_datagrams(port)
        print('server.udp_datagrams: %d when the port closed, %d after %.1f s more '
              '(%d sent to the closed port)' % (before, after, a.seconds, after - before))
        tcp.close()
    finally:
        daemon.terminate()
        daemon.wait(timeout=10)
    return 0


if __name__ == '__main__':
    sys.exit(main())
