#!/usr/bin/env bash
# Installs the Debian packages ddg needs; idempotent (does nothing when all are there).
# Needs root (or sudo) on a fresh machine. The names are the same on Debian 12 and Debian 13.
#   libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri  MuJoCo's offscreen rendering (MUJOCO_GL=egl)
#   libosmesa6                                    the software fallback (MUJOCO_GL=osmesa)
#   libusb-1.0-0                                  linked by open3d's wheel (RaycastingScene)
#   libgomp1                                      OpenMP, linked by open3d, coacd and torch
#   chromium                                      the browser tests and screenshots (playwright)
# After `pip install`, `make setup` runs `python -m ddg._native`, which imports the native stack
# and names any shared library still missing with the Debian package that provides it.
set -euo pipefail
pkgs=(libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri libosmesa6 libusb-1.0-0 libgomp1 chromium)
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0
echo "setup-system: installing ${missing[*]}"
SUDO=""
[ "$(id -u)" -ne 0 ] && SUDO="sudo"
$SUDO apt-get update -q >/dev/null
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}" \
  >/dev/null
