#!/usr/bin/env bash
# ctest install/staged: `cmake --install` into a DESTDIR, then the installed
# tree is used as a deployed machine would use it: every binary's --help, a
# short offline daemon run and --check-config of the installed config, one
# rendered frame (the renderer finds its SPIR-V from PREFIX/bin), the console
# served from PREFIX/share/cvbar/console, the Python
# module with Debian's python3, and systemd-analyze verify on the units.
#
#   staged_install.sh BUILD_DIR PREFIX CONFIG_DIR PYTHON_DIR
# (PYTHON_DIR relative to PREFIX; scripts/cmake/CvbarInstall.cmake.)
set -euo pipefail
build=$1 prefix=$2 config_dir=$3 python_dir=$4
stage=$(mktemp -d /tmp/cvbar_install_XXXXXX)
trap 'rm -rf "$stage"' EXIT
fail() { echo "install/staged: $*" >&2; exit 1; }

DESTDIR=$stage cmake --install "$build" >"$stage.log" 2>&1 || { cat "$stage.log"; fail "cmake --install failed"; }
rm -f "$stage.log"
root=$stage$prefix

# What the install rules promise.
for f in bin/cvbar-trackd bin/cvbar-render bin/cvbar-brick bin/cvbar-pose bin/cvbar-calib \
         share/cvbar/shaders/dvr.comp.spv share/cvbar/shaders/dvr_paged.comp.spv \
         lib/systemd/system/cvbar-trackd.service lib/systemd/user/cvbar-render@.service \
         lib/sysusers.d/cvbar-trackd.conf "$python_dir/cvbar/__init__.py" \
         "$python_dir/cvbar_proto/cvbar_pb2.py" share/doc/cvbar/README.md \
         share/doc/cvbar/server/trackd/deploy.md share/doc/cvbar/server/trackd/examples/trackd.yaml \
         share/cvbar/console/index.html share/cvbar/console/js/common.js \
         share/cvbar/console/vendor/three.module.js share/cvbar/console/vendor/uPlot.iife.min.js; do
  [ -f "$root/$f" ] || fail "missing $prefix/$f"
done
[ -f "$stage$config_dir/trackd.yaml" ] || fail "missing $config_dir/trackd.yaml"

# Nothing of the build tree may help: no shader override, no proto path.
unset CVBAR_SHADER_DIR CVBAR_PROTO_PYTHONPATH PYTHONPATH
cd "$stage"
for b in trackd render brick pose calib; do
  "$root/bin/cvbar-$b" --help >out.txt 2>&1 || { cat out.txt; fail "cvbar-$b --help failed"; }
  grep -q "^usage: cvbar-$b" out.txt || fail "cvbar-$b --help: no usage line"
done
"$root/bin/cvbar-trackd" --offline --frames 5 >out.txt 2>&1 || { cat out.txt; fail "cvbar-trackd --offline --frames 5 failed"; }
grep -q "^cvbar-trackd: 5 frame sets" out.txt || { cat out.txt; fail "offline run: not 5 frame sets"; }
"$root/bin/cvbar-trackd" --check-config --config "$stage$config_dir/trackd.yaml" >out.txt 2>&1 ||
  { cat out.txt; fail "--check-config of the installed config failed"; }
grep -q ": ok: " out.txt || fail "--check-config: $(cat out.txt)"
"$root/bin/cvbar-render" --head 0,0,0.6 --width 64 --height 48 --frames 1 --out "$stage/frames" \
  >out.txt 2>&1 || { cat out.txt; fail "installed cvbar-render did not render"; }
for eye in left right; do
  head -c 8 "$stage/frames/frame_0000_$eye.png" | od -An -tx1 | grep -q "89 50 4e 47" ||
    fail "frame_0000_$eye.png is not a PNG"
done
# The installed daemon serves the console from PREFIX/share/cvbar/console.
"$root/bin/cvbar-trackd" --port 0 --console 0 --frames 600 --stats-interval 0 >console.txt 2>&1 &
daemon=$!
port=""
for _ in $(seq 100); do
  port=$(sed -n 's|.*console on http://127.0.0.1:\([0-9]*\)/.*|\1|p' console.txt)
  [ -n "$port" ] && break
  sleep 0.1
done
[ -n "$port" ] || { kill "$daemon"; cat console.txt; fail "installed cvbar-trackd --console: no console"; }
/usr/bin/python3 -c '
import sys, urllib.request
page = urllib.request.urlopen("http://127.0.0.1:%s/cameras.html" % sys.argv[1], timeout=10).read()
assert b"<html" in page.lower(), page[:200]
' "$port" || { kill "$daemon"; fail "the installed console does not serve its pages"; }
kill -INT "$daemon"; wait "$daemon" || true
PYTHONPATH=$root/$python_dir /usr/bin/python3 -c '
import sys, cvbar, cvbar_proto
for m in (cvbar, cvbar_proto):
    assert m.__file__.startswith(sys.argv[1]), m.__file__
' "$root/" || fail "python3 -c 'import cvbar' against $prefix/$python_dir failed"

# systemd-analyze verify checks that ExecStart's binary exists: point the
# units at the staged binaries. It warns (exit 0) on unknown keys and bad
# values, so any output at all fails.
mkdir -p verify run
for u in "$root/lib/systemd/system/cvbar-trackd.service" "$root/lib/systemd/user/cvbar-render@.service"; do
  sed "s|$prefix/bin/|$root/bin/|g" "$u" >"verify/$(basename "$u")"
done
cp verify/cvbar-render@.service verify/cvbar-render@left.service
systemd-analyze verify --man=no "$stage/verify/cvbar-trackd.service" >out.txt 2>&1 || true
[ ! -s out.txt ] || { cat out.txt; fail "systemd-analyze verify cvbar-trackd.service"; }
XDG_RUNTIME_DIR=$stage/run systemd-analyze --user verify --man=no \
  "$stage/verify/cvbar-render@left.service" >out.txt 2>&1 || true
[ ! -s out.txt ] || { cat out.txt; fail "systemd-analyze --user verify cvbar-render@.service"; }
echo "install/staged: ok ($stage$prefix)"
