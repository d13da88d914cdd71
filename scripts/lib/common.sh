# Shared by scripts/*: locations, Debian package set-up, host build.
# shellcheck shell=bash

AHRS_ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
AHRS_BUILD=${AHRS_BUILD:-$AHRS_ROOT/build}
AHRS_JOBS=${AHRS_JOBS:-$(nproc 2>/dev/null || echo 2)}
export AHRS_BROAD_DIR=${AHRS_BROAD_DIR:-$AHRS_ROOT/../shared/data/broad}

say() { printf '[%s] %s\n' "$(basename "$0")" "$*" >&2; }
# step: `say` with the time since the script started, for the steps of a set-up that can take minutes.
step() { printf '[%s +%ds] %s\n' "$(basename "$0")" "$SECONDS" "$*" >&2; }

# build_progress WHAT LOG: reads a CMake/make build's output on stdin, keeps all of it in LOG and shows
# its percentage: one updating line on a terminal, a line per 10 % otherwise.
build_progress() {
  local what=$1 log=$2 line pct last=-1 tty=0
  [ -t 2 ] && tty=1
  : >"$log"
  while IFS= read -r line; do
    printf '%s\n' "$line" >>"$log"
    [[ $line =~ ^\[\ *([0-9]+)%\] ]] || continue
    pct=${BASH_REMATCH[1]}
    if [ $tty = 1 ]; then
      [ "$pct" != "$last" ] && printf '\r[%s +%ds] building %s: %3d %%' "$(basename "$0")" "$SECONDS" "$what" "$pct" >&2
      last=$pct
    elif [ "$last" = -1 ] || [ $((pct / 10)) -gt $((last / 10)) ]; then
      step "building $what: $pct %"
      last=$pct
    fi
  done
  if [ $tty = 1 ] && [ "$last" != -1 ]; then printf '\n' >&2; fi
  return 0
}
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

missing_pkgs() {  # prints the packages of "$@" that are not installed (one dpkg-query for all)
  local p installed native
  native=$(dpkg --print-architecture)
  installed=" $(dpkg-query -W -f='${db:Status-Abbrev}|${binary:Package}\n' "$@" 2>/dev/null \
               | sed -n 's/^ii *|//p' | tr '\n' ' ') "
  for p in "$@"; do
    case $installed in *" $p "* | *" $p:$native "* | *" ${p%:"$native"} "*) ;; *) printf '%s ' "$p" ;; esac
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
  step "installing $(wc -w <<<"$miss") Debian package(s): $miss"
  if [ -z "${AHRS_APT_UPDATED:-}" ]; then
    DEBIAN_FRONTEND=noninteractive apt-get update -qq || die "apt-get update failed"
    AHRS_APT_UPDATED=1
  fi
  # shellcheck disable=SC2086
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $miss >/dev/null \
    || die "apt-get install $miss failed"
}

ensure_host_deps() {
  # Fast path: a stamp of the package list, newer than dpkg's database (any install or removal
  # since makes it stale and the packages are checked again).
  local stamp="$AHRS_BUILD/.ahrs-host-deps" want="${AHRS_HOST_PKGS[*]}"
  if [ -f "$stamp" ] && [ "$stamp" -nt /var/lib/dpkg/status ] && [ "$(cat "$stamp")" = "$want" ] \
     && command -v node >/dev/null 2>&1; then
    return 0
  fi
  step "checking ${#AHRS_HOST_PKGS[@]} Debian packages (once; again after any package change)"
  apt_install "${AHRS_HOST_PKGS[@]}"
  # Node.js + npm for the MAVLink interop test (node-mavlink). Machines that already have a
  # Node.js from elsewhere keep it (Debian's npm package conflicts with other nodejs builds).
  command -v node >/dev/null 2>&1 && command -v npm >/dev/null 2>&1 || apt_install nodejs npm
  mkdir -p "$AHRS_BUILD" && printf '%s' "$want" >"$stamp"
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
    step "configuring $(basename "$dir") (cmake, log: $dir.configure.log)"
    cmake -S "$AHRS_ROOT" -B "$dir" -DCMAKE_BUILD_TYPE=Release "$@" >"$dir.configure.log" 2>&1 \
      || { cat "$dir.configure.log" >&2; die "cmake configure of $dir failed"; }
    printf '%s' "$args" >"$stamp"
  fi
}

# sanitizer_configure DIR: the ASan + UBSan build, clang, shared by scripts/test's asan stage and
# scripts/fuzz (one build serves both: the unit tests under the sanitizers and the libFuzzer
# targets). Build type "Fuzz": -O1 with line tables (about half the compile time of gcc -O2 with the
# sanitizers; ASan reports name lines); -fsanitize=fuzzer-no-link gives the libraries libFuzzer's
# coverage. gcc's host build stays the warning gate (clang's extra warnings are not errors here).
sanitizer_configure() {
  configure_build "$1" -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ -DAHRS_FUZZ=ON -DAHRS_SANITIZE=ON \
    -DCMAKE_BUILD_TYPE=Fuzz "-DCMAKE_C_FLAGS_FUZZ=-O1 -gline-tables-only" \
    "-DCMAKE_CXX_FLAGS_FUZZ=-O1 -gline-tables-only" -DCMAKE_C_FLAGS=-fsanitize=fuzzer-no-link \
    "-DCMAKE_CXX_FLAGS=-fsanitize=fuzzer-no-link ${AHRS_FUZZ_CXXFLAGS:-}"
}

# host_program_current: true when the last build of `ahrs` succeeded and no project source, CMake
# file or installed package changed since it started (the build is then not asked: ~1.5 s saved).
host_program_current() {
  local built="$AHRS_BUILD/.ahrs-built"
  [ -x "$AHRS_BUILD/firmware/ahrs" ] && [ -f "$built" ] && [ "$built" -nt /var/lib/dpkg/status ] \
    || return 1
  [ -z "$(cd "$AHRS_ROOT" && find CMakeLists.txt core drivers hal firmware toolchain -newer "$built" \
            -type f -print -quit 2>/dev/null)" ]
}

# ensure_host_program: the host build of `ahrs`, built if needed. Prints its path.
ensure_host_program() {
  ensure_host_deps
  if host_program_current; then
    printf '%s\n' "$AHRS_BUILD/firmware/ahrs"
    return 0
  fi
  mkdir -p "$AHRS_BUILD"
  configure_build "$AHRS_BUILD"
  touch "$AHRS_BUILD/.ahrs-building"  # its time = the build's start: edits made during it count
  step "checking the build of ahrs (-j$AHRS_JOBS, log: $AHRS_BUILD.build.log)"
  if ! (set -o pipefail
         cmake --build "$AHRS_BUILD" --target ahrs -j "$AHRS_JOBS" 2>&1 | build_progress ahrs "$AHRS_BUILD.build.log"); then
    tail -n 60 "$AHRS_BUILD.build.log" >&2; die "building ahrs failed (full log: $AHRS_BUILD.build.log)"
  fi
  mv -f "$AHRS_BUILD/.ahrs-building" "$AHRS_BUILD/.ahrs-built"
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
