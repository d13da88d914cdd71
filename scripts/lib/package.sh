# Shared by scripts/package and scripts/deploy: one Debian package per target architecture.
# shellcheck shell=bash
# Needs scripts/lib/common.sh sourced first.
# shellcheck source=python-sysroot.sh
source "$AHRS_ROOT/scripts/lib/python-sysroot.sh"

AHRS_DIST=${AHRS_DIST:-$AHRS_ROOT/dist}
AHRS_PACKAGE_ARCHS=(amd64 arm64 armhf)

# package_build_dir ARCH: the build directory of ARCH, the same one scripts/test uses
# (overridable: AHRS_BUILD for amd64, AHRS_BUILD_ARM64, AHRS_BUILD_ARMHF).
package_build_dir() {
  case $1 in
    amd64) printf '%s\n' "$AHRS_BUILD" ;;
    arm64) printf '%s\n' "${AHRS_BUILD_ARM64:-$AHRS_ROOT/build-arm64}" ;;
    armhf) printf '%s\n' "${AHRS_BUILD_ARMHF:-$AHRS_ROOT/build-armhf}" ;;
    *) die "unknown package architecture '$1' (known: ${AHRS_PACKAGE_ARCHS[*]})" ;;
  esac
}

# package_toolchain ARCH: the toolchain file of ARCH (empty for the host build).
package_toolchain() {
  case $1 in
    amd64) printf '' ;;
    arm64) printf '%s\n' "$AHRS_ROOT/toolchain/aarch64-linux-gnu.cmake" ;;
    armhf) printf '%s\n' "$AHRS_ROOT/toolchain/arm-linux-gnueabihf.cmake" ;;
    *) die "unknown package architecture '$1' (known: ${AHRS_PACKAGE_ARCHS[*]})" ;;
  esac
}

# package_check_arch ARCH: amd64 is the host package and must be built on an amd64 host.
package_check_arch() {
  local host
  host=$(dpkg --print-architecture)
  case $1 in
    arm64|armhf) ;;
    amd64) [ "$host" = amd64 ] || die "the amd64 package is the host build; this host is $host" ;;
    *) die "unknown package architecture '$1' (known: ${AHRS_PACKAGE_ARCHS[*]})" ;;
  esac
}

# package_build ARCH: configures (once, with scripts/test's arguments) and builds `ahrs` for ARCH,
# runs CPack and copies the .deb into $AHRS_DIST. Prints the path of the package.
package_build() {
  local arch=$1 dir tc deb
  package_check_arch "$arch"
  dir=$(package_build_dir "$arch")
  tc=$(package_toolchain "$arch")
  ensure_host_deps
  [ -z "$tc" ] || ensure_cross_deps
  mkdir -p "$dir" "$AHRS_DIST"
  if [ -z "$tc" ]; then
    configure_build "$dir"
  else
    # the target's Python for the module (downloaded once, unpacked under the build directory)
    local py
    py=$(python_sysroot_cmake_arg "$arch" "$dir") || exit 1
    configure_build "$dir" -DCMAKE_TOOLCHAIN_FILE="$tc" "$py"
  fi
  # the program, libahrs-core (shared + static) and the Python module ahrsfw
  local targets=(ahrs ahrs-core-shared ahrs-core-static ahrsfw)
  say "building ${targets[*]} for $arch in $dir"
  # one target per call: make runs several --target goals in parallel, racing on shared libraries
  : >"$dir.package-build.log"
  local t
  for t in "${targets[@]}"; do
    cmake --build "$dir" --target "$t" -j "$AHRS_JOBS" >>"$dir.package-build.log" 2>&1 \
      || { tail -n 60 "$dir.package-build.log" >&2; die "building $t for $arch failed (log: $dir.package-build.log)"; }
  done
  [ -f "$dir/CPackConfig.cmake" ] || die "$dir/CPackConfig.cmake missing (firmware/packaging/packaging.cmake not included?)"
  rm -rf "$dir/packages"
  say "cpack -G DEB ($arch)"
  (cd "$dir" && cpack -G DEB --config "$dir/CPackConfig.cmake") >"$dir.cpack.log" 2>&1 \
    || { tail -n 40 "$dir.cpack.log" >&2; die "cpack for $arch failed (log: $dir.cpack.log)"; }
  deb=$(find "$dir/packages" -maxdepth 1 -name "ahrs_*_$arch.deb" | head -n 1)
  [ -n "$deb" ] || die "cpack made no ahrs_*_$arch.deb in $dir/packages (log: $dir.cpack.log)"
  local got
  got=$(dpkg-deb -f "$deb" Architecture)
  [ "$got" = "$arch" ] || die "$deb has Architecture '$got', expected '$arch'"
  rm -f "$AHRS_DIST"/ahrs_*_"$arch".deb "$AHRS_DIST"/libahrs-core*_"$arch".deb "$AHRS_DIST"/python3-ahrsfw_*_"$arch".deb
  cp "$deb" "$AHRS_DIST/"
  say "package: $AHRS_DIST/$(basename "$deb")"
  # the library packages beside it
  local lib want=(libahrs-core1 libahrs-core-dev python3-ahrsfw)
  for lib in "${want[@]}"; do
    local f
    f=$(find "$dir/packages" -maxdepth 1 -name "${lib}_*_$arch.deb" | head -n 1)
    [ -n "$f" ] || die "cpack made no ${lib}_*_$arch.deb in $dir/packages (log: $dir.cpack.log)"
    cp "$f" "$AHRS_DIST/"
    say "package: $AHRS_DIST/$(basename "$f")"
  done
  printf '%s\n' "$AHRS_DIST/$(basename "$deb")"
}

# package_version: the project version (CMakeLists.txt project()) and CPack's release, as in
# the package file name: 0.1.0-1.
package_version() {
  local v
  v=$(sed -n 's/^project(ahrs VERSION \([0-9][0-9.]*\).*/\1/p' "$AHRS_ROOT/CMakeLists.txt" | head -n 1)
  [ -n "$v" ] || die "no 'project(ahrs VERSION x.y.z' line in $AHRS_ROOT/CMakeLists.txt"
  printf '%s-1\n' "$v"
}

# package_file ARCH: where package_build ARCH puts the package.
package_file() { printf '%s/ahrs_%s_%s.deb\n' "$AHRS_DIST" "$(package_version)" "$1"; }
