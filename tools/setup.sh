#!/usr/bin/env bash
# Installs what the project needs on a fresh Debian 12 machine: apt packages
# (with a lock timeout, since other apt runs may hold the lock) and a .venv in
# the repo with the pinned Python dependencies of pyproject.toml.
# Idempotent: a stamp file skips work that is already done.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
cd "$here"

APT_PKGS="build-essential pkg-config clang libclang-rt-14-dev libfuzzer-14-dev \
 gcc-arm-none-eabi binutils-arm-none-eabi libnewlib-arm-none-eabi picolibc-arm-none-eabi \
 qemu-system-arm qemu-system-x86 busybox-static can-utils iproute2 \
 libmujoco-dev liblcm-dev liblcm-bin libglib2.0-dev \
 ffmpeg libosmesa6 libegl1 libgl1 libglx-mesa0 cpio kmod \
 libstdc++-arm-none-eabi-newlib cmake ninja-build"

need_apt=0
for p in $APT_PKGS; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || { need_apt=1; break; }
done
if [ "$need_apt" = 1 ]; then
  SUDO=""; [ "$(id -u)" = 0 ] || SUDO=sudo
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get -o DPkg::Lock::Timeout=600 update -q
  # shellcheck disable=SC2086
  $SUDO apt-get -o DPkg::Lock::Timeout=600 install -y -q --no-install-recommends $APT_PKGS
fi

PY=${PYTHON:-python3}
stamp=.venv/.stamp-$(sha256sum pyproject.toml | cut -c1-16)
if [ ! -f "$stamp" ]; then
  [ -x .venv/bin/python ] || "$PY" -m venv .venv
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q -e ".[dev]"
  # TinyMPC's code generator (embedded peers, tools/peers). Installed apart, without its
  # dependencies: it pins scipy < 1.12 on Python < 3.13, which conflicts with our pin, and
  # its code generator needs only numpy. Built from its source distribution (C++, ~2 min).
  .venv/bin/python -m pip install -q --no-deps tinympc==0.0.8
  rm -f .venv/.stamp-*
  touch "$stamp"
fi
