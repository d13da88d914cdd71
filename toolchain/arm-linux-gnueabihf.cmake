# Cross build for 32-bit ARM boards (ARMv7 hard-float: Raspberry Pi 2/3/4 with a 32-bit OS).
#   cmake -S . -B build-armhf -DCMAKE_TOOLCHAIN_FILE=toolchain/arm-linux-gnueabihf.cmake
# Needs: crossbuild-essential-armhf, qemu-user (tests), zlib1g-dev:armhf, libgpiod-dev:armhf.
# Debian armhf is ARMv7 (not Pi Zero / Pi 1, which are ARMv6).
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR armv7l)
set(CMAKE_C_COMPILER arm-linux-gnueabihf-gcc)
set(CMAKE_CXX_COMPILER arm-linux-gnueabihf-g++)
set(CMAKE_LIBRARY_ARCHITECTURE arm-linux-gnueabihf)
set(AHRS_DEB_ARCH armhf)
set(CMAKE_FIND_ROOT_PATH /usr/arm-linux-gnueabihf)
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY BOTH)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE BOTH)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE BOTH)
set(CMAKE_CROSSCOMPILING_EMULATOR "qemu-arm;-L;/usr/arm-linux-gnueabihf")
# 64-bit file offsets (glibc's stat64/getdents64 behind the usual names): without them readdir()
# fails with EOVERFLOW on ext4 directories (64-bit hash d_off), which broke reading the BROAD folder
# under qemu-arm, and a board would fail the same way. time_t stays 32-bit: libgpiod's
# gpiod_line_event carries a struct timespec, and Debian 12's armhf libgpiod is built with it.
set(CMAKE_C_FLAGS_INIT "-D_FILE_OFFSET_BITS=64")
set(CMAKE_CXX_FLAGS_INIT "-D_FILE_OFFSET_BITS=64")
