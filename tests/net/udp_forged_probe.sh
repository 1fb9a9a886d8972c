#!/bin/bash
# Issue 16 item 4, measured (not a test): one forged pose datagram against
# `cvbar-pose watch --udp`. Usage: tests/net/udp_forged_probe.sh BIN_DIR
# (build/bin, or an older build's). Needs ss and pgrep.
# BIN_DIR: Starts a daemon (200 Hz), `cvbar-pose watch --udp --count 340`
# (1.7 s), after 0.5 s sends one forged datagram (stream_seq 2^64-1, seq 999999)
# from another port on loopback to the watcher's UDP port; prints the summary.
BIN=$1
P=$(python3 -c "import socket;s=socket.socket();s.bind(('127.0.0.1',0));print(s.getsockname()[1])")
printf 'source: {kind: poses, objects: 2, fps: 200, realtime: true}\nnetwork: {port: %s}\nstats_interval_s: 0\n' $P > /tmp/net2_forge.yaml
$BIN/cvbar-trackd --config /tmp/net2_forge.yaml --log-level warn > /tmp/net2_forge_d.log 2>&1 & D=$!
sleep 1.5
timeout 8 $BIN/cvbar-pose --connect 127.0.0.1:$P watch --udp --count 340 > /tmp/net2_forge_w.log 2>&1 & W=$!
sleep 0.5
C=$(pgrep -P $W); UP=$(ss -unap 2>/dev/null | grep "pid=$C," | grep -oE '127\.0\.0\.1:[0-9]+' | head -1 | cut -d: -f2)
python3 - "$UP" <<'PY'
import sys, socket
def varint(n):
    out = bytearray()
    while n >= 0x80:
        out.append((n & 0x7F) | 0x80); n >>= 7
    out.append(n); return bytes(out)
port = int(sys.argv[1])
# ObjectPose{name: "head", position_in_world{x:9,y:9,z:9}, tracked}
import struct
pos = b'\x09' + struct.pack('<d', 9.0) + b'\x11' + struct.pack('<d', 9.0) + b'\x19' + struct.pack('<d', 9.0)
op = b'\x0a\x04head' + b'\x12' + varint(len(pos)) + pos + b'\x30\x01'
pf = b'\x08' + varint(999999) + b'\x22' + varint(len(op)) + op + b'\x28' + varint((1 << 64) - 1)
msg = b'\x1a' + varint(len(pf)) + pf
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.sendto(msg, ('127.0.0.1', port))
print('forged datagram (%d bytes) sent to UDP port %d' % (len(msg), port))
PY
wait $W; echo "watch exit: $?"
echo "frames shown: $(grep -c '^seq' /tmp/net2_forge_w.log), forged shown: $(grep -c '^seq 999999' /tmp/net2_forge_w.log)"
tail -1 /tmp/net2_forge_w.log
kill $D; wait $D 2>/dev/null
