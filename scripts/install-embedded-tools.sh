#!/usr/bin/env bash
# Install the Cortex-M4F cross-compiler, newlib and QEMU from Debian's packages when they are
# missing and we may (root with apt-get). Never fails the build: the embedded tests skip with a
# clear reason when the tools are absent.
set -u
need=()
command -v arm-none-eabi-gcc >/dev/null 2>&1 || need+=(gcc-arm-none-eabi libnewlib-arm-none-eabi)
command -v qemu-system-arm >/dev/null 2>&1 || need+=(qemu-system-arm)
[ ${#need[@]} -eq 0 ] && exit 0
if [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null 2>&1; then
  echo "note: ${need[*]} missing and cannot be installed here (needs root and apt-get); embedded tests will skip"
  exit 0
fi
echo "installing ${need[*]} (for the embedded C tests)"
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq >/dev/null 2>&1 || true
apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null 2>&1 \
  || echo "note: apt-get install ${need[*]} failed; embedded tests will skip"
exit 0
