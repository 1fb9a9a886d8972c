#!/usr/bin/python3
"""Prints the head pose ten times a second.

    client/python/examples/print_head.py [--host 127.0.0.1] [--port 7700] [--object head]
"""
import argparse
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))
from cvbar import PoseClient  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--host', default='127.0.0.1')
    ap.add_argument('--port', type=int, default=7700)
    ap.add_argument('--object', default='head')
    ap.add_argument('--count', type=int, default=0, help='stop after this many lines (0: never)')
    args = ap.parse_args()
    with PoseClient(args.host, args.port) as client:
        printed = 0
        for frame in client.subscribe(objects=[args.object], max_rate_hz=10):
            for o in frame.objects:
                p, q = o.position_in_world, o.world_from_object
                print('%.3f s  %s  position %+.4f %+.4f %+.4f m  quat %+.3f %+.3f %+.3f %+.3f  %s' %
                      (frame.t_capture_ns * 1e-9, o.name, p.x, p.y, p.z, q.w, q.x, q.y, q.z,
                       'tracked' if o.tracked else 'stale %.2f s' % o.stale_age_s), flush=True)
            printed += 1
            if args.count and printed >= args.count:
                return 0
    return 0


if __name__ == '__main__':
    try:
        sys.exit(main())
    except KeyboardInterrupt:
        sys.exit(130)
    except Exception as e:  # one clear line, not a traceback
        print('print_head: %s' % e, file=sys.stderr)
        sys.exit(1)
