#!/usr/bin/env bash
# ctest install/package: cpack builds the Debian packages; together they hold
# exactly the files `cmake --install` stages, each arch-dependent package has
# dpkg-shlibdeps' Depends, and each role's package only its role's libraries.
#
#   package.sh BUILD_DIR CONFIG_DIR
set -euo pipefail
build=$1 config_dir=$2
work=$(mktemp -d /tmp/cvbar_package_XXXXXX)
trap 'rm -rf "$work"' EXIT
fail() { echo "install/package: $*" >&2; exit 1; }

cpack --config "$build/CPackConfig.cmake" -G DEB -B "$work/debs" >"$work/cpack.log" 2>&1 ||
  { cat "$work/cpack.log"; fail "cpack failed"; }
DESTDIR=$work/stage cmake --install "$build" >/dev/null
(cd "$work/stage" && find . -type f | sed 's|^\./|/|' | sort) >"$work/promised.txt"
for p in cvbar-trackd cvbar-render cvbar-tools python3-cvbar; do
  deb=$(ls "$work/debs/${p}_"*.deb 2>/dev/null) || fail "no package $p"
  dpkg-deb --contents "$deb" | awk '$1 !~ /^d/ {print $6}' | sed 's|^\./|/|' >>"$work/packaged.txt"
  dpkg-deb -f "$deb" Depends >"$work/$p.depends"
  echo "$p: $(stat -c %s "$deb") bytes, Installed-Size $(dpkg-deb -f "$deb" Installed-Size) KiB"
done
sort -o "$work/packaged.txt" "$work/packaged.txt"
diff -u "$work/promised.txt" "$work/packaged.txt" || fail "the packages differ from the install tree"
for p in cvbar-trackd cvbar-render cvbar-tools; do
  grep -q "libc6 (>=" "$work/$p.depends" || fail "$p: no shlibdeps Depends: $(cat "$work/$p.depends")"
done
grep -q "libvulkan1" "$work/cvbar-render.depends" || fail "cvbar-render does not depend on libvulkan1"
grep -q "libv4l-0" "$work/cvbar-trackd.depends" || fail "cvbar-trackd does not depend on libv4l-0"
! grep -q "libvulkan1" "$work/cvbar-trackd.depends" || fail "cvbar-trackd depends on Vulkan"
grep -q "python3-protobuf" "$work/python3-cvbar.depends" || fail "python3-cvbar lacks python3-protobuf"
dpkg-deb --ctrl-tarfile "$work/debs/cvbar-trackd_"*.deb | tar -xO ./conffiles |
  grep -qx "$config_dir/trackd.yaml" || fail "cvbar-trackd: $config_dir/trackd.yaml is not a conffile"
echo "install/package: ok"
