#!/usr/bin/env bash
# check_packages.sh DIST_DIR HOST_BUILD_DIR
#   Checks the Debian packages in DIST_DIR (ahrs_*_{amd64,arm64,armhf}.deb, from scripts/package):
#   control data, file lists, conffiles, Depends against the binary's NEEDED libraries, maintainer
#   scripts, the systemd unit (systemd-analyze verify: empty output; hardening; device groups),
#   the udev rule, a real dpkg install/upgrade/remove/purge in a scratch root (conffile kept,
#   service user and groups), the ARM binaries from the packages under qemu-user (replay output
#   equal to the host build's HOST_BUILD_DIR/firmware/ahrs, bit for bit), and scripts/deploy
#   (--dry-run, and a run against ssh/scp stand-ins); then libahrs-core1, libahrs-core-dev and
#   python3-ahrsfw of each architecture: files, Depends, a bare-root install, a consumer built
#   against them, and the packaged module run (arm64, armhf: by the target's python3.11 under
#   qemu-user, from the tree scripts/package unpacked: build-ARCH/pysysroot).
# Prints one line per check (PASS/FAIL/SKIP) and last "N passed, N failed"; exits 1 on a failure.
# Needs: dpkg, dpkg-deb, readelf, systemd-analyze, qemu-user, the multiarch libraries of the targets.
# Environment: AHRS_BROAD_DIR (default ../shared/data/broad from the repository),
#              AHRS_CHECK_ARCHS (default "amd64 arm64 armhf"),
#              AHRS_PYSYSROOT_ARM64, AHRS_PYSYSROOT_ARMHF (default build-arm64/pysysroot, build-armhf/pysysroot).
set -uo pipefail

if [ $# != 2 ]; then
  echo "usage: $0 DIST_DIR HOST_BUILD_DIR" >&2
  exit 2
fi
DIST=$(cd "$1" 2>/dev/null && pwd) || { echo "$0: DIST_DIR '$1' does not exist" >&2; exit 2; }
HOSTB=$(cd "$2" 2>/dev/null && pwd) || { echo "$0: HOST_BUILD_DIR '$2' does not exist" >&2; exit 2; }
REPO=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
BROAD=${AHRS_BROAD_DIR:-$REPO/../shared/data/broad}
ARCHS=${AHRS_CHECK_ARCHS:-amd64 arm64 armhf}
PKGSRC=$REPO/firmware/packaging
WORK=$(mktemp -d /tmp/ahrs-check-packages.XXXXXX)
trap 'rm -rf "$WORK"' EXIT
LOG=$WORK/log

pass=0 fail=0
ok() { echo "PASS: $*"; pass=$((pass + 1)); }
bad() { echo "FAIL: $*"; fail=$((fail + 1)); }
skip() { echo "SKIP: $*"; }
# check DESCRIPTION CMD...: PASS when CMD succeeds; otherwise FAIL and the tail of its output.
check() {
  local d=$1; shift
  if "$@" >"$LOG" 2>&1; then ok "$d"; else bad "$d"; sed 's/^/    | /' "$LOG" | tail -n 15; fi
}
# check_v: the same, and on PASS also shows what the check measured (its output).
check_v() {
  local d=$1; shift
  if "$@" >"$LOG" 2>&1; then ok "$d"; sed 's/^/    /' "$LOG" | tail -n 8; else bad "$d"; sed 's/^/    | /' "$LOG" | tail -n 15; fi
}
say() { echo "$*" >&2; }  # a check's explanation (shown on failure)

version=$(sed -n 's/^project(ahrs VERSION \([0-9][0-9.]*\).*/\1/p' "$REPO/CMakeLists.txt" | head -n 1)-1

# ---- per architecture: control data, files, Depends, scripts ----------------------------------
declare -A DEB=()
elf_machine() {  # elf_machine ARCH: readelf's Machine line for ARCH
  case $1 in amd64) echo "Advanced Micro Devices X86-64" ;; arm64) echo "AArch64" ;; armhf) echo "ARM" ;; esac
}
# Debian package of each library the binary may need (bookworm names).
lib_package() {
  case $1 in
    libc.so.6|libm.so.6|ld-linux-*.so.*|libpthread.so.0|libdl.so.2|librt.so.1) echo libc6 ;;
    libstdc++.so.6) echo libstdc++6 ;;
    libgcc_s.so.1) echo libgcc-s1 ;;
    libz.so.1) echo zlib1g ;;
    libgpiod.so.2) echo libgpiod2 ;;
    libcpp-httplib.so.0.11) echo libcpp-httplib0.11 ;;
    *) echo "" ;;
  esac
}
check_control() {  # ARCH DEB
  local arch=$1 deb=$2 f
  for f in Package:ahrs "Architecture:$arch" "Version:$version"; do
    [ "$(dpkg-deb -f "$deb" "${f%%:*}")" = "${f#*:}" ] || { say "${f%%:*} is '$(dpkg-deb -f "$deb" "${f%%:*}")', expected '${f#*:}'"; return 1; }
  done
  for f in Maintainer Description Installed-Size Section Priority; do
    [ -n "$(dpkg-deb -f "$deb" "$f")" ] || { say "control field $f is empty"; return 1; }
  done
}
check_files() {  # DEB: exactly these files, owners and modes
  local deb=$1
  dpkg-deb -c "$deb" | awk '$1 !~ /^d/ {print $1, $2, $6}' | sort >"$WORK/files"
  sort >"$WORK/files.want" <<EOF
-rw-r--r-- root/root ./etc/ahrs/ahrs.toml
-rw-r--r-- root/root ./etc/ahrs/calibration.toml
-rw-r--r-- root/root ./usr/share/ahrs/web/index.html
-rw-r--r-- root/root ./usr/share/ahrs/web/app.js
-rw-r--r-- root/root ./usr/share/ahrs/web/style.css
-rw-r--r-- root/root ./usr/lib/modules-load.d/ahrs.conf
-rw-r--r-- root/root ./usr/lib/systemd/system/ahrs.service
-rw-r--r-- root/root ./usr/lib/udev/rules.d/60-ahrs.rules
-rwxr-xr-x root/root ./usr/bin/ahrs
-rwxr-xr-x root/root ./usr/share/ahrs/plot_attitude.py
-rw-r--r-- root/root ./usr/share/ahrs/broad_anchors.csv
EOF
  diff -u "$WORK/files.want" "$WORK/files"
}
check_elf() {  # ARCH ROOT: the packaged binary is for ARCH
  local arch=$1 root=$2 m
  m=$(readelf -h "$root/usr/bin/ahrs" | sed -n 's/^ *Machine: *//p')
  [ "$m" = "$(elf_machine "$arch")" ] || { say "usr/bin/ahrs is for '$m', expected '$(elf_machine "$arch")'"; return 1; }
  if [ "$arch" = armhf ]; then
    readelf -h "$root/usr/bin/ahrs" | grep -q 'hard-float ABI' || { say "armhf binary is not hard-float"; return 1; }
  fi
}
check_conffiles() {  # CTRL_DIR
  [ -f "$1/conffiles" ] || { say "no conffiles in the control archive"; return 1; }
  [ "$(cat "$1/conffiles")" = "$(printf '/etc/ahrs/ahrs.toml\n/etc/ahrs/calibration.toml')" ] \
    || { say "conffiles: '$(cat "$1/conffiles")'"; return 1; }
}
check_depends() {  # DEB ROOT: every NEEDED library's package is in Depends; libc6 new enough for bookworm
  local deb=$1 root=$2 deps lib pkg names min
  deps=$(dpkg-deb -f "$deb" Depends)
  echo "Depends: $deps"
  names=" $(echo "$deps" | tr ',' '\n' | sed 's/^ *//; s/[ (].*//' | tr '\n' ' ') "
  for pkg in libc6 libstdc++6 passwd libjs-three; do  # libjs-three: the live view's 3-D page
    case $names in *" $pkg "*) ;; *) say "Depends lacks $pkg"; return 1 ;; esac
  done
  for lib in $(readelf -d "$root/usr/bin/ahrs" | sed -n 's/.*(NEEDED).*\[\(.*\)\]/\1/p'); do
    pkg=$(lib_package "$lib")
    [ -n "$pkg" ] || { say "NEEDED $lib: no known Debian package (add it to lib_package)"; return 1; }
    case $names in *" $pkg "*) echo "NEEDED $lib -> $pkg: in Depends" ;;
      *) say "NEEDED $lib but Depends lacks $pkg"; return 1 ;; esac
  done
  min=$(echo "$deps" | tr ',' '\n' | sed -n 's/^ *libc6 (>= \(.*\))$/\1/p')
  [ -n "$min" ] || { say "libc6 has no version bound"; return 1; }
  dpkg --compare-versions 2.36 ge "$min" || { say "needs libc6 >= $min: not installable on bookworm (2.36)"; return 1; }
}
check_scripts() {  # CTRL_DIR: postinst prerm postrm present, executable, /bin/sh, sh -n clean
  local s
  for s in postinst prerm postrm; do
    [ -f "$1/$s" ] || { say "no $s"; return 1; }
    [ -x "$1/$s" ] || { say "$s is not executable"; return 1; }
    [ "$(head -n 1 "$1/$s")" = "#!/bin/sh" ] || { say "$s does not start with #!/bin/sh"; return 1; }
    sh -n "$1/$s" || { say "sh -n $s failed"; return 1; }
    if command -v dash >/dev/null; then dash -n "$1/$s" || { say "dash -n $s failed"; return 1; }; fi
    cmp -s "$1/$s" "$PKGSRC/$s" || { say "$s differs from firmware/packaging/$s"; return 1; }
  done
}

for arch in $ARCHS; do
  debs=("$DIST"/ahrs_*_"$arch".deb)
  if [ ${#debs[@]} != 1 ] || [ ! -f "${debs[0]}" ]; then
    bad "$arch: exactly one ahrs_*_$arch.deb in $DIST (found: ${debs[*]})"
    continue
  fi
  deb=${debs[0]}
  DEB[$arch]=$deb
  ok "$arch: package $(basename "$deb")"
  mkdir -p "$WORK/$arch/root" "$WORK/$arch/ctrl"
  dpkg-deb -x "$deb" "$WORK/$arch/root" && dpkg-deb -e "$deb" "$WORK/$arch/ctrl"
  check "$arch: control (Package, Architecture $arch, Version $version, Maintainer, Description)" check_control "$arch" "$deb"
  check "$arch: files, owners and modes (dpkg-deb -c)" check_files "$deb"
  check "$arch: usr/bin/ahrs is a $(elf_machine "$arch") executable" check_elf "$arch" "$WORK/$arch/root"
  check "$arch: conffiles lists /etc/ahrs/ahrs.toml and /etc/ahrs/calibration.toml" check_conffiles "$WORK/$arch/ctrl"
  check_v "$arch: Depends covers every NEEDED library; libc6 bound <= bookworm's 2.36" check_depends "$deb" "$WORK/$arch/root"
  check "$arch: maintainer scripts postinst/prerm/postrm present, executable, sh -n clean" check_scripts "$WORK/$arch/ctrl"
  for f in usr/lib/systemd/system/ahrs.service usr/lib/udev/rules.d/60-ahrs.rules etc/ahrs/ahrs.toml \
    etc/ahrs/calibration.toml usr/lib/modules-load.d/ahrs.conf; do
    src=$PKGSRC/$(basename "$f")
    [ "$(basename "$f")" = ahrs.conf ] && src=$PKGSRC/modules-load.conf
    check "$arch: $f is firmware/packaging's" cmp "$src" "$WORK/$arch/root/$f"
  done
  for f in index.html app.js style.css; do
    check "$arch: usr/share/ahrs/web/$f is firmware/web's (the live view)" cmp "$REPO/firmware/web/$f" \
      "$WORK/$arch/root/usr/share/ahrs/web/$f"
  done
done

# ---- the systemd unit ---------------------------------------------------------------------------
first=""
for arch in $ARCHS; do [ -n "${DEB[$arch]:-}" ] && { first=$arch; break; }; done
if [ -z "$first" ]; then
  bad "no package to check the unit, install and replay with"
else
  SDROOT=$WORK/sdroot
  mkdir -p "$SDROOT/lib/systemd" "$SDROOT/bin"
  cp -a /lib/systemd/system "$SDROOT/lib/systemd/"
  cp -L /bin/sh "$SDROOT/bin/sh"  # ExecReload (dash, Essential on the board)
  dpkg-deb -x "${DEB[$first]}" "$SDROOT"
  verify_empty() {  # UNIT: systemd-analyze verify exits 0 and prints nothing
    local out rc=0
    out=$(systemd-analyze verify --root="$SDROOT" "$1" 2>&1) || rc=$?
    if [ -n "$out" ] || [ $rc != 0 ]; then say "rc=$rc output: $out"; return 1; fi
  }
  check "unit: systemd-analyze verify --root ahrs.service: exit 0, empty output" verify_empty ahrs.service
  # The same verification must notice a bad key (so the empty output above means something).
  sed 's/^ProtectHome=yes$/ProtectHome=yes\nProtectHomeTypo=yes/' "$SDROOT/usr/lib/systemd/system/ahrs.service" \
    >"$SDROOT/usr/lib/systemd/system/ahrs-control.service"
  verify_notices() {
    local out
    out=$(systemd-analyze verify --root="$SDROOT" ahrs-control.service 2>&1)
    echo "$out"
    echo "$out" | grep -q "Unknown key 'ProtectHomeTypo'"
  }
  check "unit: (control) the same verify reports an unknown key in a copy of the unit" verify_notices
  rm -f "$SDROOT/usr/lib/systemd/system/ahrs-control.service"
  UNIT=$SDROOT/usr/lib/systemd/system/ahrs.service
  unit_has() {  # SECTION KEY=VALUE...: each line is in SECTION
    local sec=$1 l; shift
    for l in "$@"; do
      awk -v s="[$sec]" -v l="$l" '/^\[/ {in_s = ($0 == s)} in_s && $0 == l {found = 1} END {exit !found}' "$UNIT" \
        || { say "[$sec] lacks '$l'"; return 1; }
    done
  }
  # Every program the unit starts comes from the package itself, an Essential package or Depends
  # (ExecReload=/bin/kill came from procps, which nothing depended on).
  owner_package() {  # PATH: the package that owns it (through symlinks, diversions and usrmerge)
    local p=$1 c pkg
    for c in "$p" "$(dirname "$p")/$(readlink "$p")" "$(readlink -f "$p")" "${p#/usr}" "/usr$p"; do
      pkg=$(dpkg -S "$c" 2>/dev/null | grep -v '^diversion' | head -n1 | cut -d: -f1)
      [ -n "$pkg" ] && { echo "$pkg"; return 0; }
    done
  }
  unit_programs_installed() {
    local deps names prog pkg
    deps=$(dpkg-deb -f "${DEB[$first]}" Depends)
    names=" $(echo "$deps" | tr ',|' '\n\n' | sed 's/^ *//; s/[ (:].*//' | tr '\n' ' ') "
    for prog in $(sed -n 's/^Exec[A-Za-z]*=[-@:+!]*\([^ ]*\).*/\1/p' "$UNIT"); do
      if dpkg-deb -c "${DEB[$first]}" | awk '{print $6}' | grep -qx ".$prog"; then echo "$prog: in the package"; continue; fi
      pkg=$(owner_package "$prog")
      [ -n "$pkg" ] || { say "$prog: from no installed package"; return 1; }
      if [ "$(dpkg-query -W -f='${Essential}' "$pkg")" = yes ]; then echo "$prog: $pkg (Essential)"
      else case $names in *" $pkg "*) echo "$prog: $pkg (in Depends)" ;;
        *) say "$prog comes from $pkg, which is neither Essential nor in Depends"; return 1 ;; esac
      fi
    done
  }
  check "unit: every Exec program is in the package, an Essential package or Depends" unit_programs_installed
  check "unit: runs 'ahrs run --config /etc/ahrs/ahrs.toml' as user ahrs" unit_has Service \
    "ExecStart=/usr/bin/ahrs run --config /etc/ahrs/ahrs.toml" User=ahrs Group=ahrs
  check "unit: Restart=on-failure, rate limit in [Unit], WantedBy=multi-user.target" sh -c "
    awk '/^\\[/{s=\$0} s==\"[Service]\" && \$0==\"Restart=on-failure\"{a=1}
         s==\"[Unit]\" && /^StartLimitIntervalSec=[1-9]/{b=1} s==\"[Unit]\" && /^StartLimitBurst=[1-9]/{c=1}
         s==\"[Install]\" && \$0==\"WantedBy=multi-user.target\"{d=1} END{exit !(a&&b&&c&&d)}' '$UNIT'"
  check "unit: hardening (NoNewPrivileges, ProtectSystem=strict, ProtectHome, PrivateTmp, DevicePolicy=closed)" \
    unit_has Service NoNewPrivileges=yes ProtectSystem=strict ProtectHome=yes PrivateTmp=yes DevicePolicy=closed
  check "unit: real time (CAP_SYS_NICE bounded and ambient, LimitMEMLOCK), State/LogsDirectory" \
    unit_has Service CapabilityBoundingSet=CAP_SYS_NICE AmbientCapabilities=CAP_SYS_NICE LimitMEMLOCK=infinity \
    StateDirectory=ahrs LogsDirectory=ahrs
  # DeviceAllow=char-NAME: NAME must be a kernel device group as /proc/devices spells it.
  # Kernel sources: i2c (drivers/i2c/i2c-dev.c), spi (drivers/spi/spidev.c), gpiochip (gpiolib,
  # GPIOCHIP_NAME), ttyS (8250), ttyAMA (amba-pl011), ttyUSB (usb-serial), ttyACM (cdc-acm),
  # ttyGS (USB gadget serial), pts (Unix98 pty slaves).
  device_groups() {
    local known=" i2c spi gpiochip ttyS ttyAMA ttyUSB ttyACM ttyGS pts " g need have
    have=$(sed -n 's/^DeviceAllow=char-\([^ ]*\) rw$/\1/p' "$UNIT" | tr '\n' ' ')
    echo "DeviceAllow groups: $have"
    for g in $have; do
      case $known in *" $g "*) ;; *) say "DeviceAllow=char-$g: not a known /proc/devices name"; return 1 ;; esac
    done
    for need in i2c spi gpiochip ttyS ttyAMA ttyUSB ttyACM; do
      case " $have " in *" $need "*) ;; *) say "no DeviceAllow=char-$need rw"; return 1 ;; esac
    done
    # Names this machine's kernel has must be spelled exactly as in its /proc/devices.
    for g in $have; do
      if awk -v g="$g" '$2 == g {f = 1} END {exit !f}' /proc/devices; then echo "  $g: in this kernel's /proc/devices"; fi
    done
    if grep -vE '^(#|$|DeviceAllow=char-)' "$UNIT" | grep -q '^DeviceAllow='; then say "path DeviceAllow entries"; return 1; fi
  }
  check_v "unit: DeviceAllow uses kernel device groups (char-i2c, char-spi, char-gpiochip, ttys)" device_groups
  security_score() {
    local out
    out=$(systemd-analyze security --offline=yes --root="$SDROOT" --threshold=30 ahrs.service 2>&1) || { echo "$out" | tail -n 3; return 1; }
    echo "$out" | tail -n 1
  }
  if systemd-analyze security --help 2>/dev/null | grep -q -- --offline; then
    check_v "unit: systemd-analyze security --offline: exposure within --threshold=30 (3.0 of 10)" security_score
  else
    skip "unit: systemd-analyze security --offline not supported by this systemd"
  fi

  # ---- the udev rule and the groups the user gets -------------------------------------------
  RULES=$SDROOT/usr/lib/udev/rules.d/60-ahrs.rules
  udev_rule() {
    local line bad_lines
    bad_lines=$(grep -vE '^(#.*)?$' "$RULES" | grep -vE '^([A-Z]+(\{[^}]*\})?=="[^"]*", *)+GROUP="[a-z0-9_-]+", *MODE="0[0-7]{3}"$' || true)
    [ -z "$bad_lines" ] || { say "lines not of the form MATCH==\"..\", GROUP=\"..\", MODE=\"0NNN\": $bad_lines"; return 1; }
    for line in 'SUBSYSTEM=="i2c-dev"*GROUP="i2c"' 'SUBSYSTEM=="spidev"*GROUP="spi"' 'SUBSYSTEM=="gpio"*GROUP="gpio"'; do
      grep -qE "^${line//\*/.*}" "$RULES" || { say "no rule $line"; return 1; }
    done
    for g in $(sed -n 's/.*GROUP="\([a-z0-9_-]*\)".*/\1/p' "$RULES"); do
      grep -q "DEVICE_GROUPS=\".*\\b$g\\b.*\"" "$PKGSRC/postinst" || { say "group $g is not made by postinst"; return 1; }
    done
  }
  check "udev: 60-ahrs.rules gives i2c-dev/spidev/gpiochip to the groups postinst creates" udev_rule
fi

# ---- a real dpkg install into a scratch root ------------------------------------------------------
inst_arch=""
for a in arm64 $ARCHS; do [ -n "${DEB[$a]:-}" ] && { inst_arch=$a; break; }; done
if [ -n "$inst_arch" ]; then
  R=$WORK/dpkgroot
  mkdir -p "$R/var/lib/dpkg/info" "$R/var/lib/dpkg/updates" "$R/var/lib/dpkg/triggers" "$R/etc"
  touch "$R/var/lib/dpkg/status" "$R/var/lib/dpkg/available"
  printf 'root:x:0:0:root:/root:/bin/sh\n' >"$R/etc/passwd"
  printf 'root:*:19000:0:99999:7:::\n' >"$R/etc/shadow"
  # dialout exists (as on every Debian system); gpio, i2c, spi do not (plain Debian).
  printf 'root:x:0:\ndialout:x:20:\n' >"$R/etc/group"
  printf 'root:*::\ndialout:*::\n' >"$R/etc/gshadow"
  dpkg --root="$R" --add-architecture "$inst_arch" 2>/dev/null || true
  host_users=$(cat /etc/passwd /etc/group | md5sum)
  DPKG=(dpkg --root="$R" --force-not-root --force-script-chrootless --force-depends)
  dpkg_q() { dpkg-query --admindir="$R/var/lib/dpkg" -W -f='${Status} ${Version}' ahrs 2>/dev/null; }
  # repack VERSION [CONFLINE]: the package again as VERSION (optionally with a changed default config)
  repack() {
    local d=$WORK/repack-$1
    rm -rf "$d"; dpkg-deb -R "${DEB[$inst_arch]}" "$d" || return 1
    sed -i "s/^Version: .*/Version: $1/" "$d/DEBIAN/control"
    [ -z "${2:-}" ] || printf '%s\n' "$2" >>"$d/etc/ahrs/ahrs.toml"
    (cd "$d" && find . -type f ! -path './DEBIAN/*' -printf '%P\n' | sort | xargs md5sum >DEBIAN/md5sums)
    dpkg-deb --root-owner-group -b "$d" "$WORK/ahrs_$1.deb" >/dev/null
  }
  installed_ok() {
    "${DPKG[@]}" -i "${DEB[$inst_arch]}" </dev/null || return 1
    [ "$(dpkg_q)" = "install ok installed $version" ] || { say "status: $(dpkg_q)"; return 1; }
    for f in usr/bin/ahrs usr/lib/systemd/system/ahrs.service etc/ahrs/ahrs.toml usr/lib/udev/rules.d/60-ahrs.rules; do
      [ -f "$R/$f" ] || { say "$f not installed"; return 1; }
    done
  }
  check "dpkg: $inst_arch package installs into a scratch root (dpkg --root, chrootless scripts)" installed_ok
  user_ok() {
    grep -qx 'ahrs:x:[0-9]*:[0-9]*:[^:]*:/var/lib/ahrs:/usr/sbin/nologin' "$R/etc/passwd" \
      || { say "passwd: $(grep '^ahrs:' "$R/etc/passwd")"; return 1; }
    local uid g
    uid=$(awk -F: '$1 == "ahrs" {print $3}' "$R/etc/passwd")
    [ "$uid" -lt 1000 ] || { say "ahrs uid $uid is not a system uid"; return 1; }
    for g in gpio i2c spi dialout; do
      awk -F: -v g="$g" '$1 == g && ("," $4 ",") ~ /,ahrs,/ {f = 1} END {exit !f}' "$R/etc/group" \
        || { say "ahrs is not in group $g: $(grep "^$g:" "$R/etc/group")"; return 1; }
    done
    grep -qx 'dialout:x:20:ahrs' "$R/etc/group" || { say "existing dialout changed: $(grep '^dialout:' "$R/etc/group")"; return 1; }
    [ "$(cat /etc/passwd /etc/group | md5sum)" = "$host_users" ] || { say "the host's /etc/passwd or /etc/group changed"; return 1; }
  }
  check "postinst: system user ahrs (nologin, /var/lib/ahrs) in gpio,i2c,spi,dialout; missing groups created; host untouched" user_ok
  idempotent() {
    cp "$R/etc/passwd" "$WORK/passwd.1"; cp "$R/etc/group" "$WORK/group.1"
    "${DPKG[@]}" -i "${DEB[$inst_arch]}" </dev/null || return 1
    diff -u "$WORK/passwd.1" "$R/etc/passwd" && diff -u "$WORK/group.1" "$R/etc/group"
  }
  check "postinst: reinstalling changes no user or group (idempotent)" idempotent
  leftover_group() {  # a group "ahrs" without the user (e.g. removed by hand): the user joins it
    local R2=$WORK/dpkgroot2
    mkdir -p "$R2/var/lib/dpkg/info" "$R2/var/lib/dpkg/updates" "$R2/var/lib/dpkg/triggers" "$R2/etc"
    touch "$R2/var/lib/dpkg/status" "$R2/var/lib/dpkg/available"
    printf 'root:x:0:0:root:/root:/bin/sh\n' >"$R2/etc/passwd"
    printf 'root:*:19000:0:99999:7:::\n' >"$R2/etc/shadow"
    printf 'root:x:0:\nahrs:x:777:\n' >"$R2/etc/group"
    printf 'root:*::\nahrs:!::\n' >"$R2/etc/gshadow"
    dpkg --root="$R2" --add-architecture "$inst_arch" 2>/dev/null || true
    dpkg --root="$R2" --force-not-root --force-script-chrootless --force-depends -i "${DEB[$inst_arch]}" </dev/null || return 1
    grep '^ahrs:' "$R2/etc/passwd"
    [ "$(awk -F: '$1 == "ahrs" {print $4}' "$R2/etc/passwd")" = 777 ]
  }
  check "postinst: an existing group ahrs (no user) becomes the user's group" leftover_group
  echo '# edited on the board' >>"$R/etc/ahrs/ahrs.toml"
  upgrade_keeps() {
    repack "${version%-*}-2" || return 1
    "${DPKG[@]}" -i "$WORK/ahrs_${version%-*}-2.deb" </dev/null || return 1
    [ "$(dpkg_q)" = "install ok installed ${version%-*}-2" ] || { say "status: $(dpkg_q)"; return 1; }
    tail -n 1 "$R/etc/ahrs/ahrs.toml" | grep -qx '# edited on the board' || { say "edit lost"; return 1; }
  }
  check "dpkg: upgrade keeps the edited /etc/ahrs/ahrs.toml (unchanged default: no prompt)" upgrade_keeps
  upgrade_confold() {
    repack "${version%-*}-3" "# a new default line" || return 1
    "${DPKG[@]}" --force-confdef --force-confold -i "$WORK/ahrs_${version%-*}-3.deb" </dev/null || return 1
    tail -n 1 "$R/etc/ahrs/ahrs.toml" | grep -qx '# edited on the board' || { say "edit lost"; return 1; }
    grep -qx '# a new default line' "$R/etc/ahrs/ahrs.toml.dpkg-dist" || { say "no ahrs.toml.dpkg-dist with the new default"; return 1; }
  }
  check "dpkg: upgrade with a changed default + --force-confold (as scripts/deploy) keeps the edit, new default in .dpkg-dist" upgrade_confold
  removed_keeps() {
    "${DPKG[@]}" -r ahrs </dev/null || return 1
    [ "$(dpkg_q)" = "deinstall ok config-files ${version%-*}-3" ] || { say "status: $(dpkg_q)"; return 1; }
    [ ! -e "$R/usr/bin/ahrs" ] || { say "usr/bin/ahrs still there"; return 1; }
    tail -n 1 "$R/etc/ahrs/ahrs.toml" | grep -qx '# edited on the board' || { say "edited conffile gone"; return 1; }
    grep -q '^ahrs:' "$R/etc/passwd" || { say "remove deleted the user"; return 1; }
  }
  check "dpkg: remove (not purge) leaves the edited conffile and the user, removes the binary" removed_keeps
  purged() {
    "${DPKG[@]}" -P ahrs </dev/null || return 1
    [ -z "$(dpkg_q)" ] || [ "$(dpkg_q)" = "unknown ok not-installed " ] || { say "status: $(dpkg_q)"; return 1; }
    [ ! -e "$R/etc/ahrs/ahrs.toml" ] || { say "conffile left after purge"; return 1; }
    ! grep -q '^ahrs:' "$R/etc/passwd" "$R/etc/group" || { say "user or group ahrs left after purge"; return 1; }
    for g in gpio i2c spi dialout; do grep -q "^$g:" "$R/etc/group" || { say "purge removed group $g"; return 1; }; done
  }
  check "dpkg: purge removes the conffile, the user and its group; device groups stay" purged
fi

# compare_estimates HOST.csv TARGET.csv: the estimate CSVs of two builds. Header comments, t_s,
# the quaternion and the flags must be identical (the EKF is plain float C++, -ffp-contract=off).
# The Euler angles come through the target's libm (atan/asin differ by an ulp between glibc's
# x86-64 and ARM code): raw angles may differ by at most 1e-4 deg; the compensated ones, whose PI
# controller integrates the raw angles, by at most 1e-2 deg.
compare_estimates() {
  python3 - "$1" "$2" <<'PY'
import sys
def load(p):
    with open(p) as f:
        lines = f.read().splitlines()
    return [l for l in lines if l.startswith('#')], [l.split(',') for l in lines if not l.startswith('#')]
hc, h = load(sys.argv[1]); tc, t = load(sys.argv[2])
if hc != tc: sys.exit('header comments differ')
if len(h) != len(t) or len(h) < 2: sys.exit(f'row counts differ or empty: {len(h)} vs {len(t)}')
names = h[0]
if names != t[0]: sys.exit(f'columns differ: {names} vs {t[0]}')
tol = {i: (1e-2 if '_comp_' in n else 1e-4) for i, n in enumerate(names) if n.endswith('_deg')}
if not tol or 'qw' not in names: sys.exit(f'unexpected columns {names}')
worst, rows = {}, 0
for k, (a, b) in enumerate(zip(h[1:], t[1:]), start=2):
    if a == b: continue
    rows += 1
    for i, (x, y) in enumerate(zip(a, b)):
        if x == y: continue
        if i not in tol: sys.exit(f'row {k} column {names[i]}: {x} vs {y} (must be identical)')
        d = abs(float(x) - float(y))
        worst[names[i]] = max(worst.get(names[i], 0.0), d)
        if not d <= tol[i]: sys.exit(f'row {k} column {names[i]}: {x} vs {y}: |diff| {d} > {tol[i]} deg')
print(f'{len(h) - 1} rows; t, quaternion, flags identical; {rows} rows with Euler differences')
print('max |diff| [deg]: ' + (', '.join(f'{n} {v:.2g}' for n, v in worst.items()) or 'none'))
PY
}

# ---- ARM binaries from the packages under qemu-user: same results as the host build ----------------
HOSTBIN=$HOSTB/firmware/ahrs
broad_file=$(ls "$BROAD"/02_*.csv.gz 2>/dev/null | head -n 1)
replay_ready=0
if [ ! -x "$HOSTBIN" ]; then
  bad "host build program $HOSTBIN missing (build HOST_BUILD_DIR first)"
elif [ -z "$broad_file" ]; then
  bad "no BROAD file 02_*.csv.gz in $BROAD (set AHRS_BROAD_DIR)"
else
  host_err=$WORK/host-replay.err
  if "$HOSTBIN" replay "$broad_file" --out "$WORK/host.csv" >"$WORK/host-replay.out" 2>"$host_err"; then
    replay_ready=1
    rows=$(($(grep -vc "^#" "$WORK/host.csv") - 1))
    if [ "$rows" -gt 1000 ]; then ok "host: ahrs replay $(basename "$broad_file") wrote $rows estimate rows"
    else bad "host: ahrs replay wrote only $rows estimate rows"; fi
  elif grep -q 'not implemented yet' "$host_err"; then
    skip "replay comparison: the host's 'ahrs replay' says: $(head -n 1 "$host_err")"
  else
    bad "host: ahrs replay $(basename "$broad_file") --out FILE failed: $(head -n 3 "$host_err")"
  fi
fi
for arch in arm64 armhf; do
  case " $ARCHS " in *" $arch "*) ;; *) continue ;; esac
  [ -n "${DEB[$arch]:-}" ] || continue
  case $arch in arm64) emu=(qemu-aarch64 -L /usr/aarch64-linux-gnu) ;; armhf) emu=(qemu-arm -L /usr/arm-linux-gnueabihf) ;; esac
  bin=$WORK/$arch/root/usr/bin/ahrs
  same_version() {
    local a b
    a=$("${emu[@]}" "$bin" --version) || return 1
    b=$("$HOSTBIN" --version) || return 1
    echo "$arch: $a, host: $b"; [ "$a" = "$b" ]
  }
  check_v "$arch: packaged binary runs under ${emu[0]} (--version equals the host build's)" same_version
  same_help() {
    "${emu[@]}" "$bin" --help >"$WORK/$arch.help" || return 1
    "$HOSTBIN" --help >"$WORK/host.help" || return 1
    diff -u "$WORK/host.help" "$WORK/$arch.help"
  }
  check "$arch: packaged binary's --help under ${emu[0]} equals the host build's" same_help
  if [ $replay_ready = 1 ]; then
    same_replay() {
      "${emu[@]}" "$bin" replay "$broad_file" --out "$WORK/$arch.csv" >"$WORK/$arch-replay.out" 2>"$WORK/$arch-replay.err" \
        || { cat "$WORK/$arch-replay.err"; return 1; }
      compare_estimates "$WORK/host.csv" "$WORK/$arch.csv"
    }
    check_v "$arch: packaged binary's replay of $(basename "$broad_file") under qemu = host build's (t, quaternion, flags exact; Euler <= 1e-4 deg, compensated <= 1e-2 deg)" same_replay
  fi
  packaged_config_runs() {
    "${emu[@]}" "$bin" run --config "$WORK/$arch/root/etc/ahrs/ahrs.toml" --device sim-spi:synthetic \
      --protocol text --serial - --duration 1 >"$WORK/$arch-run.out" 2>"$WORK/$arch-run.err" \
      || { cat "$WORK/$arch-run.err"; return 1; }
    "$HOSTBIN" run --config "$WORK/$arch/root/etc/ahrs/ahrs.toml" --device sim-spi:synthetic \
      --protocol text --serial - --duration 1 >"$WORK/host-run.out" 2>/dev/null || return 1
    local n m
    n=$(grep -c '^t=' "$WORK/$arch-run.out"); m=$(grep -c '^t=' "$WORK/host-run.out")
    echo "$arch: $n text lines, host: $m"
    # the packaged calibration.toml beside it (no section yet): the identity, and said so
    grep -qF "calibration.toml: no [gyro], [accel] or [mag] section yet: the identity" "$WORK/$arch-run.err" \
      || { say "no identity calibration note: $(cat "$WORK/$arch-run.err")"; return 1; }
    [ "$n" -gt 0 ] && [ "$n" = "$m" ]
  }
  check_v "$arch: packaged binary + packaged /etc/ahrs/ahrs.toml run the simulated chip for 1 s (same line count as the host)" packaged_config_runs
done

# ---- libahrs-core1, libahrs-core-dev, python3-ahrsfw (issue #22) ---------------------------------
triplet() { case $1 in amd64) echo x86_64-linux-gnu ;; arm64) echo aarch64-linux-gnu ;; armhf) echo arm-linux-gnueabihf ;; esac; }
LIBSRC=$REPO/host_tests/packaging/lib_consumer
lib_files() {  # ARCH: the library packages hold exactly these files
  local arch=$1 t
  t=$(triplet "$arch")
  dpkg-deb -c "$DIST/libahrs-core1_${version}_$arch.deb" | awk '$1 !~ /^[dl]/ {print $6}' | sort >"$WORK/lib1.files"
  printf '%s\n' "./usr/lib/$t/libahrs-core.so.1.0.0" | diff -u - "$WORK/lib1.files" || return 1
  dpkg-deb -c "$DIST/libahrs-core-dev_${version}_$arch.deb" | awk '$1 !~ /^d/ {print $6}' | sort >"$WORK/dev.files"
  printf '%s\n' ./usr/include/ahrs/ahrs_core.hpp ./usr/include/ahrs/core/estimator.hpp ./usr/include/ahrs/core/param_table.hpp \
    ./usr/include/ahrs_core.h \
    "./usr/lib/$t/cmake/ahrs-core/ahrs-core-targets-release.cmake" "./usr/lib/$t/cmake/ahrs-core/ahrs-core-targets.cmake" \
    "./usr/lib/$t/cmake/ahrs-core/ahrs-coreConfig.cmake" "./usr/lib/$t/cmake/ahrs-core/ahrs-coreConfigVersion.cmake" \
    "./usr/lib/$t/libahrs-core.a" "./usr/lib/$t/libahrs-core.so" "./usr/lib/$t/pkgconfig/ahrs-core.pc" | sort | diff -u - "$WORK/dev.files"
}
python_files() {  # ARCH: python3-ahrsfw holds the module alone, named with ARCH's ABI tag, for ARCH's machine
  local arch=$1 t so m
  t=$(triplet "$arch")
  dpkg-deb -c "$DIST/python3-ahrsfw_${version}_$arch.deb" | awk '$1 !~ /^d/ {print $1, $2, $6}' >"$WORK/py.files"
  printf '%s\n' "-rw-r--r-- root/root ./usr/lib/python3/dist-packages/ahrsfw.cpython-311-$t.so" | diff -u - "$WORK/py.files" || return 1
  mkdir -p "$WORK/$arch/pyroot" && dpkg-deb -x "$DIST/python3-ahrsfw_${version}_$arch.deb" "$WORK/$arch/pyroot"
  so=$WORK/$arch/pyroot/usr/lib/python3/dist-packages/ahrsfw.cpython-311-$t.so
  m=$(readelf -h "$so" | sed -n 's/^ *Machine: *//p')
  [ "$m" = "$(elf_machine "$arch")" ] || { say "$(basename "$so") is for '$m', expected '$(elf_machine "$arch")'"; return 1; }
  nm -D --defined-only "$so" | awk '{print $3}' | grep -qx PyInit_ahrsfw || { say "PyInit_ahrsfw not exported"; return 1; }
  echo "$(basename "$so"): $m, exports PyInit_ahrsfw"
}
lib_soname() {  # ARCH ROOT: SONAME libahrs-core.so.1, the right machine, shlibs file, only the API exported
  local arch=$1 root=$2 so m
  so=$root/usr/lib/$(triplet "$arch")/libahrs-core.so.1.0.0
  readelf -d "$so" | grep -q 'SONAME.*\[libahrs-core.so.1\]' || { say "SONAME: $(readelf -d "$so" | grep SONAME)"; return 1; }
  m=$(readelf -h "$so" | sed -n 's/^ *Machine: *//p')
  [ "$m" = "$(elf_machine "$arch")" ] || { say "libahrs-core.so is for '$m'"; return 1; }
  mkdir -p "$WORK/$arch/lib1ctrl" && dpkg-deb -e "$DIST/libahrs-core1_${version}_$arch.deb" "$WORK/$arch/lib1ctrl"
  grep -qx "libahrs-core 1 libahrs-core1 (>= $version)" "$WORK/$arch/lib1ctrl/shlibs" || { say "shlibs: $(cat "$WORK/$arch/lib1ctrl/shlibs")"; return 1; }
  # exported: the C API, ahrs::lib and the standard library's template instances (vague linkage);
  # nothing of ahrs::core, ahrs::firmware or toml++
  local bad syms
  syms=$(nm -D --defined-only "$so" | awk '{print $3}')
  bad=$(echo "$syms" | grep -E '4ahrs4core|4ahrs8firmware|toml' | head -n 5)
  [ -z "$bad" ] || { say "exported beyond the API: $bad"; return 1; }
  echo "$syms" | grep -qx 'ahrs_core_create' || { say "ahrs_core_create not exported"; return 1; }
  echo "exported: $(echo "$syms" | grep -c '^ahrs_core_') C functions, $(echo "$syms" | grep -c '4ahrs3lib') ahrs::lib symbols"
}
lib_depends() {  # ARCH: Depends of each library package covers its ELF files' NEEDED libraries
  local arch=$1 p f lib pkg names deps
  for p in libahrs-core1 python3-ahrsfw; do
    f=$DIST/${p}_${version}_$arch.deb
    [ -f "$f" ] || continue
    deps=$(dpkg-deb -f "$f" Depends); echo "$p Depends: $deps"
    names=" $(echo "$deps" | tr ',' '\n' | sed 's/^ *//; s/[ (].*//' | tr '\n' ' ') "
    mkdir -p "$WORK/$arch/$p" && dpkg-deb -x "$f" "$WORK/$arch/$p"
    for so in $(find "$WORK/$arch/$p" -name '*.so*' -type f); do
      for lib in $(readelf -d "$so" | sed -n 's/.*(NEEDED).*\[\(.*\)\]/\1/p'); do
        case $lib in libpython*) say "$p links $lib (an extension module must not)"; return 1 ;; esac
        pkg=$(lib_package "$lib")
        [ -n "$pkg" ] || { say "$p: NEEDED $lib: no known Debian package"; return 1; }
        case $names in *" $pkg "*) ;; *) say "$p: NEEDED $lib but Depends lacks $pkg"; return 1 ;; esac
      done
    done
  done
  [ "$(dpkg-deb -f "$DIST/libahrs-core-dev_${version}_$arch.deb" Depends)" = "libahrs-core1 (= $version), zlib1g-dev" ] \
    || { say "libahrs-core-dev Depends: $(dpkg-deb -f "$DIST/libahrs-core-dev_${version}_$arch.deb" Depends)"; return 1; }
  if [ -f "$DIST/python3-ahrsfw_${version}_$arch.deb" ]; then
    case " $(dpkg-deb -f "$DIST/python3-ahrsfw_${version}_$arch.deb" Depends) " in
      *"python3 (>= 3.11), python3 (<< 3.12), python3-numpy"*) ;; *) say "python3-ahrsfw lacks the python3 ABI bounds or numpy"; return 1 ;; esac
  fi
}
# A bare root whose dpkg database has only the base packages the library packages may depend on
# (at this host's versions): dpkg itself then checks every Depends (no --force-depends).
bare_root() {  # ROOT ARCH PKG...: a dpkg database with stand-ins of PKG... (at this host's versions)
  local R=$1 arch=$2 p v; shift 2
  rm -rf "$R"; mkdir -p "$R/var/lib/dpkg/info" "$R/var/lib/dpkg/updates" "$R/var/lib/dpkg/triggers"
  touch "$R/var/lib/dpkg/available"
  dpkg --root="$R" --add-architecture "$arch" 2>/dev/null || true
  for p in "$@"; do
    v=$(dpkg-query -W -f='${Version}' "$p" 2>/dev/null | head -n 1) || true
    [ -n "$v" ] || { say "host has no $p to stand for it"; return 1; }
    printf 'Package: %s\nStatus: install ok installed\nPriority: optional\nMaintainer: x\nArchitecture: %s\nMulti-Arch: same\nVersion: %s\nDescription: stand-in\n\n' \
      "$p" "$arch" "$v" >>"$R/var/lib/dpkg/status"
  done
}
bare_root_deps() {  # ARCH
  local arch=$1 R=$WORK/libroot-$1 pkgs=(libc6 libgcc-s1 libstdc++6 zlib1g zlib1g-dev python3 python3-numpy)
  # python3-ahrsfw where python3-numpy is missing: refused (so the install below checks its Depends)
  local R0=$WORK/libroot-$1-nonumpy
  bare_root "$R0" "$arch" "${pkgs[@]:0:6}" || return 1
  if dpkg --root="$R0" --force-not-root --force-script-chrootless --force-architecture -i \
       "$DIST/libahrs-core1_${version}_$arch.deb" "$DIST/python3-ahrsfw_${version}_$arch.deb" </dev/null >"$WORK/py-alone.log" 2>&1; then
    say "python3-ahrsfw installed without python3-numpy"; return 1
  fi
  grep -q 'depends on python3-numpy' "$WORK/py-alone.log" || { say "unexpected failure: $(tail -n 3 "$WORK/py-alone.log")"; return 1; }
  echo "python3-ahrsfw without python3-numpy: refused (depends on python3-numpy)"
  rm -rf "$R0"
  bare_root "$R" "$arch" "${pkgs[@]}" || return 1
  local D=(dpkg --root="$R" --force-not-root --force-script-chrootless --force-architecture)
  if "${D[@]}" -i "$DIST/libahrs-core-dev_${version}_$arch.deb" </dev/null >"$WORK/dev-alone.log" 2>&1; then
    say "libahrs-core-dev installed without libahrs-core1"; return 1
  fi
  grep -q 'depends on libahrs-core1' "$WORK/dev-alone.log" || { say "unexpected failure: $(tail -n 3 "$WORK/dev-alone.log")"; return 1; }
  echo "libahrs-core-dev alone: refused (depends on libahrs-core1)"
  "${D[@]}" --configure -a </dev/null >/dev/null 2>&1; "${D[@]}" -r libahrs-core-dev </dev/null >/dev/null 2>&1
  local p debs=("$DIST/libahrs-core1_${version}_$arch.deb" "$DIST/libahrs-core-dev_${version}_$arch.deb"
                 "$DIST/python3-ahrsfw_${version}_$arch.deb")
  "${D[@]}" -i "${debs[@]}" </dev/null >"$WORK/lib-install.log" 2>&1 || { cat "$WORK/lib-install.log"; return 1; }
  for p in libahrs-core1 libahrs-core-dev python3-ahrsfw; do
    [ "$(dpkg-query --admindir="$R/var/lib/dpkg" -W -f='${Status}' "$p")" = "install ok installed" ] || { say "$p not installed"; return 1; }
  done
  echo "installed with only ${pkgs[*]} present: $(for d in "${debs[@]}"; do basename "$d"; done | tr '\n' ' ')"
}
consumer_builds() {  # ARCH: the out-of-tree CMake project and a pkg-config-built C program, run
  local arch=$1 R=$WORK/libroot-$1 B=$WORK/consumer-$1 t tc="" emu=() want
  t=$(triplet "$arch")
  case $arch in
    arm64) tc=$REPO/toolchain/aarch64-linux-gnu.cmake; emu=(qemu-aarch64 -L /usr/aarch64-linux-gnu) ;;
    armhf) tc=$REPO/toolchain/arm-linux-gnueabihf.cmake; emu=(qemu-arm -L /usr/arm-linux-gnueabihf) ;;
  esac
  cmake -S "$LIBSRC" -B "$B" -DCMAKE_PREFIX_PATH="$R/usr" -DCMAKE_FIND_ROOT_PATH="$R" ${tc:+-DCMAKE_TOOLCHAIN_FILE=$tc} \
    >"$B.log" 2>&1 && cmake --build "$B" >>"$B.log" 2>&1 || { tail -n 20 "$B.log"; return 1; }
  local cc=gcc; [ -z "$tc" ] || cc=$t-gcc
  # shellcheck disable=SC2046
  $cc -std=c11 -Wall -Wextra -Werror -o "$B/pc_c" "$LIBSRC/consumer.c" \
    $(PKG_CONFIG_SYSROOT_DIR="$R" PKG_CONFIG_PATH="$R/usr/lib/$t/pkgconfig" pkg-config --cflags --libs ahrs-core) \
    || { say "the C program does not build with pkg-config's flags"; return 1; }
  want="robust q=1.000000,0.000000,0.000000,0.000000 flags=64 valid=1"
  for x in consumer_cpp consumer_cpp_static consumer_c pc_c; do
    local got
    got=$(LD_LIBRARY_PATH="$R/usr/lib/$t" "${emu[@]}" "$B/$x") || { say "$x failed"; return 1; }
    [ "$got" = "$want" ] || { say "$x: '$got', expected '$want'"; return 1; }
  done
  readelf -d "$B/consumer_c" | grep -q 'NEEDED.*libahrs-core.so.1' || { say "consumer_c does not link libahrs-core.so.1"; return 1; }
  echo "consumer_cpp (ahrs::ahrs-core), consumer_cpp_static (ahrs::ahrs-core-static), consumer_c, pkg-config C: $want"
}
# The target's Python to run the packaged arm64/armhf module with under qemu-user: the tree
# scripts/package unpacked for the cross build (scripts/lib/python-sysroot.sh); AHRS_PYSYSROOT_ARM64 /
# AHRS_PYSYSROOT_ARMHF override it.
pysysroot() {  # ARCH
  case $1 in
    arm64) echo "${AHRS_PYSYSROOT_ARM64:-$REPO/build-arm64/pysysroot}" ;;
    armhf) echo "${AHRS_PYSYSROOT_ARMHF:-$REPO/build-armhf/pysysroot}" ;;
  esac
}
python_from_package() {  # ARCH: the packaged module: ahrsfw.run over a BROAD file = the host build's ahrs replay
  local arch=$1 R=$WORK/libroot-$1 py=(/usr/bin/python3) env=() sr
  [ $replay_ready = 1 ] || { say "no host replay to compare with"; return 1; }
  [ -d "$R/usr/lib/python3/dist-packages" ] || { say "python3-ahrsfw is not installed in $R (bare-root install above)"; return 1; }
  # the host's estimates as an array (parsing 50 000 CSV rows in an emulated Python takes long)
  [ -f "$WORK/host-q.npy" ] || /usr/bin/python3 - "$WORK/host.csv" "$WORK/host-q.npy" <<'PY' || return 1
import sys, numpy as np
lines = [l for l in open(sys.argv[1]) if not l.startswith("#")]
hdr = lines[0].strip().split(",")
d = np.array([[float(x) for x in l.split(",")] for l in lines[1:]])
np.save(sys.argv[2], d[:, [hdr.index(c) for c in ("qw", "qx", "qy", "qz")]])
PY
  if [ "$arch" != amd64 ]; then
    sr=$(pysysroot "$arch")
    [ -x "$sr/usr/bin/python3.11" ] || { say "no target Python in $sr (scripts/package $arch unpacks it)"; return 1; }
    case $arch in arm64) py=(qemu-aarch64) ;; armhf) py=(qemu-arm) ;; esac
    py+=(-L "$sr" "$sr/usr/bin/python3.11")
    env=(PYTHONHOME="$sr/usr" PYTHONNOUSERSITE=1)
  fi
  env "${env[@]}" PYTHONPATH="$R/usr/lib/python3/dist-packages" "${py[@]}" - "$broad_file" "$WORK/host-q.npy" <<'PY'
import platform, sys, numpy as np, ahrsfw
assert "/usr/lib/python3/dist-packages/" in ahrsfw.__file__, ahrsfw.__file__  # the package's, not the build's
rec = ahrsfw.read_replay(sys.argv[1])
res = ahrsfw.run(ahrsfw.default_estimator, rec.t_s, rec.gyr, rec.acc, rec.mag, mag_state=rec.mag_state, mag_hold=rec.mag_hold)
q = np.load(sys.argv[2])
diff = np.abs(q - res.quat).max() if q.shape == res.quat.shape else float("inf")
print(f"{platform.machine()}: {ahrsfw.__file__.split('/libroot-')[-1]}: {len(rec)} rows, max |dq| {diff:.2g}")
sys.exit(0 if diff <= 1e-6 else 1)
PY
}
for arch in $ARCHS; do
  if [ ! -f "$DIST/libahrs-core1_${version}_$arch.deb" ] || [ ! -f "$DIST/libahrs-core-dev_${version}_$arch.deb" ]; then
    bad "$arch: libahrs-core1_${version}_$arch.deb and libahrs-core-dev_${version}_$arch.deb in $DIST"
    continue
  fi
  ok "$arch: packages libahrs-core1, libahrs-core-dev"
  check "$arch: libahrs-core1 / libahrs-core-dev files (dpkg-deb -c)" lib_files "$arch"
  if [ -f "$DIST/python3-ahrsfw_${version}_$arch.deb" ]; then
    check_v "$arch: python3-ahrsfw holds ahrsfw.cpython-311-$(triplet "$arch").so alone, built for $(elf_machine "$arch")" python_files "$arch"
  else
    bad "$arch: python3-ahrsfw_${version}_$arch.deb in $DIST"
  fi
  mkdir -p "$WORK/$arch/libroot" && dpkg-deb -x "$DIST/libahrs-core1_${version}_$arch.deb" "$WORK/$arch/libroot"
  check_v "$arch: libahrs-core.so.1: SONAME, $(elf_machine "$arch"), shlibs file, only the API exported" lib_soname "$arch" "$WORK/$arch/libroot"
  check_v "$arch: library packages' Depends cover their NEEDED libraries; -dev = libahrs-core1 (= $version)" lib_depends "$arch"
  check_v "$arch: bare-root install: -dev alone and python3-ahrsfw without numpy refused; lib + dev + python3-ahrsfw install with only their Depends present" bare_root_deps "$arch"
  check_v "$arch: out-of-tree CMake project (find_package(ahrs-core)) and a pkg-config C program build against the packages and run$([ "$arch" = amd64 ] || echo " under qemu")" consumer_builds "$arch"
done
for arch in $ARCHS; do
  [ -f "$DIST/python3-ahrsfw_${version}_$arch.deb" ] || continue
  check_v "$arch: the packaged python3-ahrsfw$([ "$arch" = amd64 ] || echo " under qemu (the target's python3.11)"): ahrsfw.run over $(basename "${broad_file:-BROAD}") = host ahrs replay (1e-6)" python_from_package "$arch"
done

# ---- scripts/deploy ----------------------------------------------------------------------------------
SHIMS=$WORK/shims
mkdir -p "$SHIMS"
# ssh/scp stand-ins: record each call; answer the two questions deploy asks the board.
cat >"$SHIMS/ssh" <<'EOF'
#!/bin/sh
echo "ssh $*" >>"$DEPLOY_CALLS"
case "$*" in
  *"dpkg --print-architecture") echo "$DEPLOY_ARCH" ;;
  *"mktemp -d /tmp/ahrs-deploy.XXXXXX") echo /tmp/ahrs-deploy.abc123 ;;
  *"apt-get install"*) [ -z "${DEPLOY_FAIL_APT:-}" ] || { echo "E: simulated failure" >&2; exit 100; } ;;
esac
exit 0
EOF
printf '#!/bin/sh\necho "scp $*" >>"$DEPLOY_CALLS"\n' >"$SHIMS/scp"
chmod +x "$SHIMS/ssh" "$SHIMS/scp"
export DEPLOY_CALLS=$WORK/deploy.calls DEPLOY_ARCH=arm64
dry_run() {
  : >"$DEPLOY_CALLS"
  PATH="$SHIMS:$PATH" "$REPO/scripts/deploy" pi@board --arch arm64 --dry-run >"$WORK/dry.out" </dev/null || return 1
  cat "$WORK/dry.out"
  [ ! -s "$DEPLOY_CALLS" ] || { say "dry run called: $(cat "$DEPLOY_CALLS")"; return 1; }
  local want=(
    "\$ $REPO/scripts/package arm64"
    '$ REMOTE_DIR=$(ssh pi@board mktemp -d /tmp/ahrs-deploy.XXXXXX)'
    "\$ scp $REPO/dist/ahrs_${version}_arm64.deb pi@board:\"\$REMOTE_DIR\"/"
    "\$ ssh pi@board sudo apt-get install -y -o Dpkg::Options::=--force-confdef -o Dpkg::Options::=--force-confold \"\$REMOTE_DIR\"/ahrs_${version}_arm64.deb"
    '$ ssh pi@board sudo systemctl enable ahrs.service'
    '$ ssh pi@board sudo systemctl restart ahrs.service'
    '$ ssh pi@board systemctl --no-pager --lines=20 status ahrs.service'
    '$ ssh pi@board rm -rf "$REMOTE_DIR"')
  sed -n 's/^  \(\$ .*\)/\1/p' "$WORK/dry.out" >"$WORK/dry.cmds"
  printf '%s\n' "${want[@]}" | diff -u - "$WORK/dry.cmds"
}
check "deploy: scripts/deploy pi@board --arch arm64 --dry-run prints the 8 commands in order, runs none" dry_run
if [ -n "${DEB[arm64]:-}" ]; then
  deploy_run() {
    : >"$DEPLOY_CALLS"
    PATH="$SHIMS:$PATH" "$REPO/scripts/deploy" board --user pi --package "${DEB[arm64]}" \
      --config "$PKGSRC/ahrs.toml" >"$WORK/deploy.out" 2>&1 </dev/null || { cat "$WORK/deploy.out"; return 1; }
    local d=/tmp/ahrs-deploy.abc123 n=${DEB[arm64]##*/}
    printf '%s\n' \
      "ssh pi@board dpkg --print-architecture" \
      "ssh pi@board mktemp -d /tmp/ahrs-deploy.XXXXXX" \
      "scp ${DEB[arm64]} $PKGSRC/ahrs.toml pi@board:$d/" \
      "ssh pi@board sudo apt-get install -y -o Dpkg::Options::=--force-confdef -o Dpkg::Options::=--force-confold $d/$n" \
      "ssh pi@board sudo install -m 0644 -o root -g root $d/ahrs.toml /etc/ahrs/ahrs.toml" \
      "ssh pi@board sudo systemctl enable ahrs.service" \
      "ssh pi@board sudo systemctl restart ahrs.service" \
      "ssh pi@board systemctl --no-pager --lines=20 status ahrs.service" \
      "ssh pi@board rm -rf $d" | diff -u - "$DEPLOY_CALLS"
  }
  check "deploy: a run against ssh/scp stand-ins asks the arch, copies, installs, configures, enables, restarts, shows status" deploy_run
  deploy_stops() {
    : >"$DEPLOY_CALLS"
    if DEPLOY_FAIL_APT=1 PATH="$SHIMS:$PATH" "$REPO/scripts/deploy" pi@board --package "${DEB[arm64]}" >"$WORK/deploy.out" 2>&1 </dev/null; then
      say "deploy succeeded although apt-get failed"; return 1
    fi
    ! grep -q systemctl "$DEPLOY_CALLS" || { say "went on after the failed install: $(cat "$DEPLOY_CALLS")"; return 1; }
  }
  check "deploy: stops (non-zero) when the install fails; no systemctl after it" deploy_stops
  wrong_arch() {
    ! DEPLOY_ARCH=armhf PATH="$SHIMS:$PATH" "$REPO/scripts/deploy" pi@board --package "${DEB[arm64]}" >"$WORK/deploy.out" 2>&1 </dev/null \
      && grep -q 'is for arm64, pi@board is armhf' "$WORK/deploy.out"
  }
  check "deploy: refuses an arm64 package for a board that reports armhf" wrong_arch
fi

echo "$pass passed, $fail failed"
[ $fail = 0 ]
