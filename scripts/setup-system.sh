#!/usr/bin/env bash
# Installs the Debian packages ddg needs (offscreen GL for MuJoCo, chromium for browser tests).
# Idempotent: does nothing when everything is already there. Needs root (or sudo) on a fresh machine.
set -euo pipefail
pkgs=(libosmesa6 libegl1 libgl1 chromium)
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0
echo "setup-system: installing ${missing[*]}"
SUDO=""
[ "$(id -u)" -ne 0 ] && SUDO="sudo"
$SUDO apt-get update -q >/dev/null
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}" >/dev/null
