#!/usr/bin/env bash
# System libraries the Python wheels need on a fresh Debian machine:
# Open3D needs libusb-1.0-0 (and GL/X11 libraries on slim images); VTK/pyvista
# off-screen rendering needs EGL or OSMesa; gmsh needs the X/GL client libraries.
set -euo pipefail
pkgs=(libusb-1.0-0 libgl1 libglu1-mesa libegl1 libosmesa6 libxrender1 libxcursor1 libxft2 libxinerama1 libxext6 libsm6 libice6 libgomp1)
missing=()
for p in "${pkgs[@]}"; do
  dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  exit 0
fi
if [ "$(id -u)" -ne 0 ]; then
  echo "missing system packages: ${missing[*]} (run as root, or: sudo apt-get install -y ${missing[*]})" >&2
  exit 1
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq "${missing[@]}"
