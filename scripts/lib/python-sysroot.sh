# The target's Python for the cross-built module ahrsfw (issue #22): the Debian packages of
# scripts/lib/python-sysroot.list for ARCH, downloaded (apt-get download, cached as .debs) and
# unpacked with dpkg-deb -x into a private tree: never installed, so the host's own python3.11 and
# its multiarch state stay as they are (why: docs/library.md, "The Python module on arm64 and armhf").
# shellcheck shell=bash
# Needs scripts/lib/common.sh sourced first.

AHRS_PYSYSROOT_LIST=$AHRS_ROOT/scripts/lib/python-sysroot.list

# python_sysroot_triplet ARCH: the multiarch triplet of a target architecture.
python_sysroot_triplet() {
  case $1 in
    arm64) echo aarch64-linux-gnu ;;
    armhf) echo arm-linux-gnueabihf ;;
    *) die "python sysroot: unknown target architecture '$1' (known: arm64 armhf)" ;;
  esac
}

# python_sysroot_names: the package names of the list (comments and blank lines left out).
python_sysroot_names() {
  sed 's/#.*//; s/[[:space:]]//g; /^$/d' "$AHRS_PYSYSROOT_LIST"
}

# python_sysroot_download ARCH DEBS: every listed package of ARCH not yet in DEBS downloaded there.
# A download goes to DEBS/partial first, so an interrupted one leaves nothing half-written behind.
python_sysroot_download() {
  local arch=$1 debs=$2 name miss=() log
  mkdir -p "$debs"
  for name in $(python_sysroot_names); do
    compgen -G "$debs/${name}_*_$arch.deb" >/dev/null || miss+=("$name:$arch")
  done
  [ ${#miss[@]} = 0 ] && return 0
  dpkg --print-foreign-architectures | grep -qx "$arch" \
    || die "python sysroot: dpkg does not know the architecture $arch (run: sudo dpkg --add-architecture $arch && sudo apt-get update)"
  log=$debs/download.log
  rm -rf "$debs/partial"; mkdir -p "$debs/partial"
  step "downloading ${#miss[@]} Debian package(s) of the $arch Python into $debs (log: $log)"
  local try
  for try in 1 2; do
    # as root, apt's _apt sandbox user cannot write here: download as root, without the warning
    if (cd "$debs/partial" && apt-get download -q -o APT::Sandbox::User="$(id -un)" "${miss[@]}") >"$log" 2>&1; then
      mv "$debs/partial"/*.deb "$debs/" && rmdir "$debs/partial"
      return 0
    fi
    # stale package lists (a version gone from the mirror: 404): update once when we may
    if [ "$try" != 1 ] || [ "$(id -u)" != 0 ] || ! grep -qE '404 +Not Found' "$log"; then break; fi
    say "apt-get download failed; running apt-get update once and trying again"
    DEBIAN_FRONTEND=noninteractive apt-get update -qq >>"$log" 2>&1 || break
  done
  rm -rf "$debs/partial"
  say "apt-get download: $(grep -E '^E: ' "$log" | head -n 1)"
  [ "$(grep -c '^E: ' "$log")" -le 1 ] || say "(and $(($(grep -c '^E: ' "$log") - 1)) more errors like it)"
  die "python sysroot: could not download ${#miss[@]} of the ${arch} packages of scripts/lib/python-sysroot.list (the target's Python for the module ahrsfw) from the Debian mirror (log: $log). Is the mirror of /etc/apt/sources.list* reachable, and 'apt-get update' run since 'dpkg --add-architecture $arch'? Downloaded .debs are kept in $debs: a rerun fetches only what is missing."
}

# python_sysroot_ensure ARCH BUILD_DIR: the tree BUILD_DIR/pysysroot (packages cached in
# BUILD_DIR/pysysroot-debs), unpacked again only when the set of .debs changed. Prints its path.
python_sysroot_ensure() {
  local arch=$1 dir=$2 t root debs want name f
  t=$(python_sysroot_triplet "$arch")
  root=$dir/pysysroot
  debs=$dir/pysysroot-debs
  python_sysroot_download "$arch" "$debs"
  want=""
  for name in $(python_sysroot_names); do
    f=$(compgen -G "$debs/${name}_*_$arch.deb" | sort | tail -n 1)
    [ -n "$f" ] || die "python sysroot: $name:$arch missing in $debs after the download"
    want+="$(basename "$f") "
  done
  if [ "$(cat "$root/.ahrs-pysysroot" 2>/dev/null)" != "$want" ]; then
    step "unpacking the $arch Python ($(wc -w <<<"$want") packages) into $root"
    rm -rf "$root"; mkdir -p "$root/etc"
    for f in $want; do
      dpkg-deb -x "$debs/$f" "$root" || die "python sysroot: dpkg-deb -x $debs/$f failed"
      dpkg-deb -f "$debs/$f" Package Version | paste -sd ' ' >>"$root/.ahrs-packages"
    done
    # what the maintainer scripts would have done: the BLAS/LAPACK alternatives NumPy links
    ln -sf blas/libblas.so.3 "$root/usr/lib/$t/libblas.so.3"
    ln -sf lapack/liblapack.so.3 "$root/usr/lib/$t/liblapack.so.3"
    # an empty loader cache: qemu-user -L would otherwise let the target's loader read the host's
    : >"$root/etc/ld.so.cache"
    local need
    for need in usr/bin/python3.11 usr/include/python3.11/Python.h "usr/include/$t/python3.11/pyconfig.h" \
                usr/lib/python3/dist-packages/numpy/__init__.py "usr/lib/$t/libblas.so.3"; do
      [ -e "$root/$need" ] || die "python sysroot: $root/$need missing after unpacking $want"
    done
    # Bytecode compiled by the host's python3 when it is the same 3.X (bytecode does not depend on
    # the machine): the interpreter under qemu then loads .pyc files instead of compiling its
    # standard library and NumPy at every start (seconds of emulated CPU per process).
    if [ "$(/usr/bin/python3 -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null)" = 3.11 ]; then
      /usr/bin/python3 -m compileall -q -j "$AHRS_JOBS" "$root/usr/lib/python3.11" "$root/usr/lib/python3/dist-packages" \
        >"$root/.ahrs-compileall.log" 2>&1 || say "python sysroot: some modules not precompiled (they compile when imported; log: $root/.ahrs-compileall.log)"
    fi
    printf '%s' "$want" >"$root/.ahrs-pysysroot"
  fi
  printf '%s\n' "$root"
}

# python_sysroot_cmake_arg ARCH BUILD_DIR: the CMake argument of a cross build of ARCH in BUILD_DIR
# (the same for scripts/test and scripts/package, so the build is configured once).
python_sysroot_cmake_arg() {
  local root
  root=$(python_sysroot_ensure "$1" "$2") || exit 1
  printf '%s\n' "-DAHRS_PYTHON_SYSROOT=$root"
}
