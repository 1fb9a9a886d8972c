#!/usr/bin/python3
"""Writes the seed corpora of the libFuzzer targets (tests/fuzz/corpus/<target>/).

Each seed is a small, real cvbar.v1 stream: frames (varint length + Message)
encoded here by hand from the field numbers of proto/cvbar.proto, including
the issue-9 additions (Hello 6-8, Subscribe 2-5, ObjectPose.id, PoseFrame 5-6,
descriptions, the Authenticate/ClockSync/SetParameter/ListParameters queries
and their replies; SwapBarrier, 11, of issue 18), so a server that does not know a kind yet sees "unknown"
ones. Run from anywhere; rewrites the corpus folders:

    tests/fuzz/make_corpus.py
"""
import os
import shutil
import struct

HERE = os.path.dirname(os.path.abspath(__file__))


def varint(n):
    n &= (1 << 64) - 1  # negative int64 -> two's complement, as protobuf does
    out = bytearray()
    while n >= 0x80:
        out.append((n & 0x7F) | 0x80)
        n >>= 7
    out.append(n)
    return bytes(out)


def vint(field, n):
    return varint(field << 3) + varint(n)


def dbl(field, x):
    return varint(field << 3 | 1) + struct.pack("<d", x)


def sub(field, payload):
    if isinstance(payload, str):
        payload = payload.encode()
    return varint(field << 3 | 2) + varint(len(payload)) + payload


def frame(message):
    return varint(len(message)) + message


def vec3(field, x, y, z):
    return sub(field, dbl(1, x) + dbl(2, y) + dbl(3, z))


def quat(field, w, x, y, z):
    return sub(field, dbl(1, w) + dbl(2, x) + dbl(3, y) + dbl(4, z))


# Message bodies.
def hello():
    return sub(1, vint(1, 1) + sub(2, "trackd") + sub(3, "pose-stream") + sub(3, "teach") +
               dbl(4, 2.4) + dbl(5, 1.8) + vint(6, 123456789) + vint(7, 1) + vint(8, 1))


def subscribe(by_id=False):
    return sub(2, sub(1, "render") + dbl(2, 120.0) + sub(3, "head") + sub(3, "wand") +
               vint(4, 0) + vint(5, 1 if by_id else 0))


def object_pose(i):
    return (sub(1, "obj%d" % i) + vec3(2, 0.1 * i, -0.05, 0.8) + quat(3, 0.9, 0.1, 0.2, 0.3) +
            vec3(4, 0.25, -0.125, 0.5) + vec3(5, 0.1 * i, -0.05, 0.799) + vint(6, 1) +
            dbl(7, 0.0) + vint(8, 6) + quat(9, 0.9, 0.1, 0.2, 0.31) + vec3(10, 0.0, 0.5, 0.0) +
            vint(11, i + 1))


def pose_frame(n=8, seq=7):
    return sub(3, vint(1, seq) + vint(2, 1_000_000_000) + vint(3, 1_003_000_000) +
               b"".join(sub(4, object_pose(i)) for i in range(n)) + vint(5, seq) +
               vint(6, 1_001_000_000))


def query(request_id, kind_field, body=b""):
    return sub(4, vint(1, request_id) + sub(kind_field, body))


QUERIES = [
    (2, sub(1, "head")),                     # GetPose, latest
    (2, sub(1, "head") + vint(2, 2_000_000_000)),  # GetPose at a time
    (2, sub(1, "slow")),                     # the fake service sleeps
    (2, sub(1, "throw")),                    # the fake service throws
    (3, b""),                                # ListObjects
    (4, b""),                                # GetStats
    (5, b""),                                # GetWorld
    (6, vint(1, 0) + vint(2, 10) + vint(3, 20) + vint(4, 30) + vint(5, 40) + sub(6, "red")),
    (6, vint(1, 5) + sub(6, "red")),         # Teach, camera out of range
    (7, sub(1, "secret-token")),             # Authenticate
    (8, vint(1, 42_000_000)),                # ClockSync
    (9, sub(1, "filter.kind") + sub(2, "none")),  # SetParameter
    (10, b""),                               # ListParameters
    (11, sub(1, "cave") + vint(2, 7) + vint(3, 1)),  # SwapBarrier, one member: at once
    (11, sub(1, "pair") + vint(2, 7) + vint(3, 2)),  # SwapBarrier, held (deadline 0: 1 s)
    (11, sub(1, "") + vint(3, 65) + vint(4, -1)),    # SwapBarrier, every field refused
    (14, b""),                               # a kind no server knows
]


def reply(request_id, result_field, body):
    return sub(5, vint(1, request_id) + sub(result_field, body))


def world():
    node = (sub(1, "head_node") + sub(2, "real") + sub(4, "head") + vec3(7, 0.1, 0, 0.8) +
            quat(8, 1, 0, 0, 0))
    return sub(1, vint(1, 3) + sub(2, node) + sub(2, sub(1, "skull") + sub(2, "virtual") +
                                                 sub(3, "head_node") + sub(5, "ch2.nii.gz")))


def error(code, text):
    return sub(7, vint(1, code) + sub(2, text))


def descriptions():
    obj = vint(1, 1) + sub(2, "wand") + sub(3, "rigid") + vint(4, 6) + vec3(5, 0, 0, 0.05)
    return sub(8, sub(1, obj) + vint(2, 1))


def stats():
    entry = lambda k, v: sub(1, sub(1, k) + dbl(2, v))
    return entry("tracker.rate_hz", 59.94) + entry("server.clients", 1)


REPLIES = [  # request id 1: the first call of fuzz_client_decoder
    (2, object_pose(0)),
    (3, sub(1, sub(1, "head") + sub(2, "head") + vint(3, 6))),
    (4, stats()),
    (5, world()[2:]),
    (6, sub(1, "red") + dbl(2, 10) + dbl(3, 40) + dbl(4, 20) + dbl(5, 40)),
    (7, sub(1, "control")),
    (8, vint(1, 42) + vint(2, 50) + vint(3, 60)),
    (9, sub(1, "filter.kind") + sub(2, "kalman") + sub(3, "pose filter")),
    (10, sub(1, sub(1, "filter.kind") + sub(2, "kalman"))),
    (11, vint(1, 7) + vint(2, 2) + vint(3, 1) + vint(4, 5_000_000_000)),
    (15, vint(1, 5) + sub(2, "no object named 'x'")),
]

OVERSIZE = varint(1 << 30) + b"\x0a"  # declares 1 GiB: refused before buffering
LONG_VARINT = b"\xff" * 11             # a length varint longer than 10 bytes


def client_streams():
    """Client-to-server streams (what the daemon reads)."""
    seeds = {"subscribe": frame(subscribe()), "subscribe_by_id": frame(subscribe(True))}
    for i, (kind, body) in enumerate(QUERIES):
        seeds["query_%02d_kind%d" % (i, kind)] = frame(query(i + 1, kind, body))
    seeds["session"] = frame(subscribe()) + b"".join(
        frame(query(i + 1, k, b)) for i, (k, b) in enumerate(QUERIES) if b != sub(1, "slow"))
    seeds["truncated"] = frame(query(1, 5))[:-1]
    seeds["oversize"] = frame(subscribe()) + OVERSIZE
    seeds["long_varint"] = LONG_VARINT
    seeds["garbage_payload"] = frame(b"\xff\xff\xff")
    seeds["client_error"] = frame(error(1, "bye"))
    return seeds


def server_streams():
    """Server-to-client streams (what a client reads)."""
    seeds = {"hello": frame(hello()),
             "hello_frame8": frame(hello()) + frame(pose_frame()),
             "hello_world_descriptions": frame(hello()) + frame(sub(6, world()[2:])) +
             frame(descriptions()),
             "hello_error": frame(hello()) + frame(error(8, "server is full (64 clients)")),
             "error_only": frame(error(8, "server is full (64 clients)")),
             "truncated": frame(hello()) + frame(pose_frame())[:-3],
             "oversize": frame(hello()) + OVERSIZE}
    for kind, body in REPLIES:
        seeds["reply_kind%d" % kind] = frame(hello()) + frame(reply(1, kind, body))
    return seeds


UDP_NONCE = bytes(range(16))  # fuzz_udp_datagram's session nonce


def udp_datagrams():
    """Datagram sequences (fuzz_udp_datagram): each datagram a 2-byte
    little-endian length, then its bytes. Message.udp_nonce is field 15,
    the UdpHandshake body field 9 (proto/cvbar.proto)."""
    nonce = sub(15, UDP_NONCE)
    other = sub(15, bytes([UDP_NONCE[0] ^ 1]) + UDP_NONCE[1:])
    handshake = sub(9, b"") + nonce

    def frame_dgram(stream_seq, seq, tail=nonce):
        body = pose_frame(n=2, seq=seq)  # its stream_seq is seq; the tail's wins
        return body + sub(3, vint(5, stream_seq)) + tail

    def seq_of(*dgrams):
        return b"".join(struct.pack("<H", len(d)) + d for d in dgrams)

    return {
        "handshake": seq_of(handshake),
        "handshake_other_nonce": seq_of(sub(9, b"") + other),
        "handshake_short_nonce": seq_of(sub(9, b"") + sub(15, UDP_NONCE[:8])),
        "frames_in_order": seq_of(*(frame_dgram(i, 100 + i) for i in range(1, 6))),
        "late_and_duplicate": seq_of(frame_dgram(5, 105), frame_dgram(3, 103),
                                     frame_dgram(5, 205), frame_dgram(6, 106)),
        "forged_max_seq": seq_of(frame_dgram(1, 1), frame_dgram((1 << 64) - 1, 999),
                                 frame_dgram(2, 2), frame_dgram(3, 3)),
        "wrong_nonce": seq_of(frame_dgram(1, 1, other), frame_dgram(2, 2)),
        "no_nonce": seq_of(frame_dgram(1, 1, b"")),
        "stream_seq_zero": seq_of(frame_dgram(0, 1)),
        "resync_jump": seq_of(frame_dgram(1, 1), *(frame_dgram(10**9 + i, 10 + i)
                                                   for i in range(4))),
        "garbage": seq_of(b"\xff\xff\xff", b"", handshake[:-3]),
    }


def write(target, seeds, prefix=b""):
    folder = os.path.join(HERE, "corpus", target)
    shutil.rmtree(folder, ignore_errors=True)
    os.makedirs(folder)
    for name, data in sorted(seeds.items()):
        with open(os.path.join(folder, name), "wb") as f:
            f.write(prefix + data)


def main():
    client = client_streams()
    server = server_streams()
    write("fuzz_request_handler", client)
    # fuzz_client_decoder: byte 0 picks the first call (0 GetPose ... 4 Teach,
    # 8 SwapBarrier, 9 NextFrame).
    first_call = {2: 0, 3: 1, 4: 2, 5: 3, 6: 4, 9: 5, 10: 6, 8: 7, 11: 8}
    client_seeds = {}
    for name, data in server.items():
        kind = int(name[len("reply_kind"):]) if name.startswith("reply_kind") else 0
        call = 9 if name == "hello_frame8" else first_call.get(kind, 0)
        client_seeds[name] = bytes([call]) + data
    write("fuzz_client_decoder", client_seeds)
    # fuzz_frame_decoder: both directions; byte 0 = 0 feeds in one piece, and
    # one session fed in 1-, 3- and 7-byte pieces.
    both = {"c_" + k: v for k, v in client.items()}
    both.update({"s_" + k: v for k, v in server.items()})
    decoder = {k: b"\x00" + v for k, v in both.items()}
    decoder["chunked_session"] = b"\x03\x00\x02\x06" + client["session"]
    decoder["small_limit_frame8"] = b"\x08" + server["hello_frame8"]
    write("fuzz_frame_decoder", decoder)
    write("fuzz_udp_datagram", udp_datagrams())


def brick_stores():
    """Tiny brick stores (fuzz_brick_store), written by build/bin/cvbar-brick
    (or $CVBAR_BIN_DIR/cvbar-brick) from raw volumes made here: 4^3 voxels
    and N = 4 make one brick, so a store is its 4 KiB of header and index
    plus one 4 KiB-aligned payload; every codec, u8 and u16, two levels, and
    a black store without payloads."""
    import subprocess
    import tempfile
    root = os.path.dirname(os.path.dirname(HERE))
    tool = os.path.join(os.environ.get("CVBAR_BIN_DIR", os.path.join(root, "build", "bin")),
                        "cvbar-brick")
    volumes = {  # name: (dims, voxel type, voxels)
        "u8": ((4, 4, 4), "u8", bytes((40 + 13 * i) % 200 + 20 for i in range(64))),
        "u16": ((4, 4, 4), "u16", b"".join(struct.pack("<H", 1000 + 997 * i) for i in range(64))),
        "two_levels": ((5, 4, 4), "u8", bytes((40 + 7 * i) % 200 + 20 for i in range(80))),
        "black": ((4, 4, 4), "u8", bytes(64)),
    }
    runs = [("u8", c) for c in ("lz4", "zstd", "png", "none")] + [
        ("u16", "zstd"), ("u16", "png"), ("two_levels", "lz4"), ("black", "lz4")]
    seeds = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, codec in runs:
            dims, vtype, voxels = volumes[name]
            raw, out = os.path.join(tmp, name + ".raw"), os.path.join(tmp, "out.cvbs")
            with open(raw, "wb") as f:
                f.write(voxels)
            subprocess.run([tool, raw, out, "--raw-dims", "%d,%d,%d" % dims, "--raw-type", vtype,
                            "--brick", "4", "--codec", codec, "--quiet"], check=True,
                           stdout=subprocess.DEVNULL)
            with open(out, "rb") as f:
                seeds["%s_%s" % (name, codec)] = f.read()
    return seeds


if __name__ == "__main__":
    main()
    write("fuzz_brick_store", brick_stores())
