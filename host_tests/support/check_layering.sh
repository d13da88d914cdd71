#!/bin/sh
# core/ and drivers/ must not include OS headers (they run against swapped HALs on a host).
# Prints each offending include with file:line and fails if there is any.
root=${1:?source dir}
bad=$(grep -rnE '^[[:space:]]*#[[:space:]]*include[[:space:]]*<(unistd|fcntl|termios|poll|pthread|gpiod|dirent|signal|errno)\.h>|#[[:space:]]*include[[:space:]]*<(sys|linux|asm)/|#[[:space:]]*include[[:space:]]*<(thread|fstream|iostream|filesystem|chrono|mutex)>' \
  "$root/core" "$root/drivers" 2>/dev/null)
cross=$(grep -rnE '#[[:space:]]*include[[:space:]]*"ahrs/(hal|drivers|firmware)/' "$root/core" 2>/dev/null)
cross2=$(grep -rnE '#[[:space:]]*include[[:space:]]*"ahrs/(firmware|hal/linux)/' "$root/drivers" 2>/dev/null)
# firmware/: io is used by run and tools; run (the program on the board) never uses the tools.
cross3=$(grep -rnE '#[[:space:]]*include[[:space:]]*"ahrs/firmware/(run|tools)/' "$root/firmware/io" \
  "$root/firmware/include/ahrs/firmware/io" 2>/dev/null)
cross4=$(grep -rnE '#[[:space:]]*include[[:space:]]*"ahrs/firmware/tools/' "$root/firmware/run" \
  "$root/firmware/include/ahrs/firmware/run" 2>/dev/null)
if [ -n "$bad$cross$cross2$cross3$cross4" ]; then
  echo "layering violations:"; printf '%s\n' "$bad" "$cross" "$cross2" "$cross3" "$cross4" | sed '/^$/d'
  exit 1
fi
echo "layering ok: core/ and drivers/ include no OS headers; core/ includes no hal/drivers/firmware headers; firmware/io includes no run/tools headers, firmware/run no tools headers"
