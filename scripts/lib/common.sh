# Shared by scripts/*: locations, Debian package set-up, host build.
# shellcheck shell=bash

AHRS_ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
AHRS_BUILD=${AHRS_BUILD:-$AHRS_ROOT/build}
AHRS_JOBS=${AHRS_JOBS:-$(nproc 2>/dev/null || echo 2)}
export AHRS_BROAD_DIR=${AHRS_BROAD_DIR:-$AHRS_ROOT/../shared/data/broad}

say() { printf '[%s] %s\n' "$(basename "$0")" "$*" >&2; }
die() { say "error: $*"; exit 1; }

# Debian packages for the host build and its tests.
AHRS_HOST_PKGS=(cmake g++ make pkg-config file libeigen3-dev googletest libgtest-dev libgmock-dev
  libbenchmark-dev zlib1g-dev libgpiod-dev libcli11-dev libtomlplusplus-dev
  python3 python3-numpy python3-matplotlib python3-dev python3-pybind11  # + the module ahrsfw (lib/python)
  valgrind socat gpsd gpsd-clients clang-format clang-tidy cppcheck dpkg-dev systemd fakeroot
  clang libclang-rt-14-dev  # clang + libFuzzer (scripts/fuzz)
  libcpp-httplib-dev libjs-three chromium)  # the live view (--web): server, 3-D page, browser test
# Cross builds and target tests under qemu-user.
AHRS_CROSS_PKGS=(crossbuild-essential-arm64 crossbuild-essential-armhf qemu-user)
# Target libraries through multiarch (libc6 pinned to the host version, see PLATFORM_NOTES).
AHRS_TARGET_ARCHS=(arm64 armhf)
AHRS_TARGET_LIBS=(zlib1g-dev libgpiod-dev libcpp-httplib-dev)  # cpp-httplib: a compiled library (+ libssl, brotli)

missing_pkgs() {  # prints the packages of "$@" that are not installed
  local p
  for p in "$@"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || printf '%s ' "$p"
  done
}

apt_install() {  # apt_install PKG... : installs the missing ones, or tells how and stops
  local miss
  miss=$(missing_pkgs "$@")
  [ -z "$miss" ] && return 0
  if [ "$(id -u)" != 0 ]; then
    say "missing Debian packages: $miss"
    say "install them with:  sudo apt-get install -y --no-install-recommends $miss"
    exit 2
  fi
  say "installing: $miss"
  if [ -z "${AHRS_APT_UPDATED:-}" ]; then
    DEBIAN_FRONTEND=noninteractive apt-get update -qq || die "apt-get update failed"
    AHRS_APT_UPDATED=1
  fi
  # shellcheck disable=SC2086
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $miss >/dev/null \
    || die "apt-get install $miss failed"
}

ensure_host_deps() {
  apt_install "${AHRS_HOST_PKGS[@]}"
  # Node.js + npm for the MAVLink interop test (node-mavlink). Machines that already have a
  # Node.js from elsewhere keep it (Debian's npm package conflicts with other nodejs builds).
  command -v node >/dev/null 2>&1 && command -v npm >/dev/null 2>&1 || apt_install nodejs npm
}

ensure_cross_deps() {
  apt_install "${AHRS_CROSS_PKGS[@]}"
  local arch want=() libc_ver p
  libc_ver=$(dpkg-query -W -f='${Version}' "libc6:$(dpkg --print-architecture)")
  for arch in "${AHRS_TARGET_ARCHS[@]}"; do
    for p in "${AHRS_TARGET_LIBS[@]}"; do want+=("$p:$arch"); done
  done
  local miss
  miss=$(missing_pkgs "${want[@]}")
  [ -z "$miss" ] && return 0
  if [ "$(id -u)" != 0 ]; then
    say "missing target libraries: $miss"
    say "install them with:  sudo sh -c 'for a in ${AHRS_TARGET_ARCHS[*]}; do dpkg --add-architecture \$a; done; apt-get update; apt-get install -y --no-install-recommends $miss libc6:arm64=$libc_ver libc6-dev:arm64=$libc_ver libc6:armhf=$libc_ver libc6-dev:armhf=$libc_ver'"
    exit 2
  fi
  for arch in "${AHRS_TARGET_ARCHS[@]}"; do
    dpkg --print-foreign-architectures | grep -qx "$arch" || { dpkg --add-architecture "$arch"; AHRS_APT_UPDATED=; }
  done
  say "installing target libraries: $miss"
  DEBIAN_FRONTEND=noninteractive apt-get update -qq || die "apt-get update failed"
  # shellcheck disable=SC2086
  local pins=() a
  for a in "${AHRS_TARGET_ARCHS[@]}"; do pins+=("libc6:$a=$libc_ver" "libc6-dev:$a=$libc_ver"); done
  # shellcheck disable=SC2086
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $miss "${pins[@]}" \
    >/dev/null || die "apt-get install $miss failed"
}

# configure_build DIR [cmake args...]: configures DIR once (again if the args changed).
configure_build() {
  local dir=$1; shift
  if [ "${AHRS_CCACHE:-0}" = 1 ]; then  # opt-in for development: shares objects between worktrees
    apt_install ccache
    local launch="env;CCACHE_BASEDIR=$(dirname "$AHRS_ROOT");CCACHE_NOHASHDIR=1;ccache"
    set -- "$@" "-DCMAKE_CXX_COMPILER_LAUNCHER=$launch" "-DCMAKE_C_COMPILER_LAUNCHER=$launch"
  fi
  local stamp="$dir/.ahrs-configure-args" args="$*"
  if [ ! -f "$dir/CMakeCache.txt" ] || [ "$(cat "$stamp" 2>/dev/null)" != "$args" ]; then
    cmake -S "$AHRS_ROOT" -B "$dir" -DCMAKE_BUILD_TYPE=Release "$@" >"$dir.configure.log" 2>&1 \
      || { cat "$dir.configure.log" >&2; die "cmake configure of $dir failed"; }
    printf '%s' "$args" >"$stamp"
  fi
}

# ensure_host_program: the host build of `ahrs`, built if needed. Prints its path.
ensure_host_program() {
  ensure_host_deps
  mkdir -p "$AHRS_BUILD"
  configure_build "$AHRS_BUILD"
  cmake --build "$AHRS_BUILD" --target ahrs -j "$AHRS_JOBS" >"$AHRS_BUILD.build.log" 2>&1 \
    || { tail -n 60 "$AHRS_BUILD.build.log" >&2; die "building ahrs failed (full log: $AHRS_BUILD.build.log)"; }
  printf '%s\n' "$AHRS_BUILD/firmware/ahrs"
}

# ensure_host_python_module: the host build of the Python module ahrsfw, built if needed. Prints
# the folder to put on PYTHONPATH.
ensure_host_python_module() {
  ensure_host_deps
  mkdir -p "$AHRS_BUILD"
  configure_build "$AHRS_BUILD"
  cmake --build "$AHRS_BUILD" --target ahrsfw -j "$AHRS_JOBS" >"$AHRS_BUILD.build.log" 2>&1 \
    || { tail -n 60 "$AHRS_BUILD.build.log" >&2; die "building the Python module ahrsfw failed (full log: $AHRS_BUILD.build.log)"; }
  printf '%s\n' "$AHRS_BUILD/lib/python"
}
