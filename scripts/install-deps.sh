#!/usr/bin/env bash
# System libraries Lodestar builds and draws with: HDF5 (snapshots), fontconfig/freetype and
# a font (pictures). Installs them with apt-get when they are missing (needs root or sudo).
set -euo pipefail
need=()
pkg-config --exists hdf5 2>/dev/null || dpkg -s libhdf5-dev >/dev/null 2>&1 || need+=(libhdf5-dev)
command -v pkg-config >/dev/null || need+=(pkg-config)
dpkg -s libfontconfig1-dev >/dev/null 2>&1 || need+=(libfontconfig1-dev)
dpkg -s libfreetype-dev >/dev/null 2>&1 || dpkg -s libfreetype6-dev >/dev/null 2>&1 || need+=(libfreetype-dev)
dpkg -s fonts-dejavu-core >/dev/null 2>&1 || need+=(fonts-dejavu-core)
if [ ${#need[@]} -gt 0 ]; then
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  echo "installing: ${need[*]}"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${need[@]}" >/dev/null
fi
