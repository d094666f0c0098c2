#!/usr/bin/env bash
# System libraries the simulator's offscreen rendering needs, and the Chromium the browser
# tests drive (Playwright with executable_path=/usr/bin/chromium; never a downloaded browser).
# Debian/Ubuntu package names.
# Installed with apt-get when run as root; otherwise prints what to install. Idempotent.
set -euo pipefail
packages=(libegl1 libgl1-mesa-dri libosmesa6 chromium)
missing=()
for p in "${packages[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0
if ! command -v apt-get >/dev/null 2>&1; then
    echo "cobench: install the OpenGL libraries for offscreen rendering (EGL or OSMesa) and Chromium for the browser tests: ${missing[*]}" >&2
    exit 0
fi
if [ "$(id -u)" -ne 0 ]; then
    echo "cobench: camera rendering and the browser tests need: sudo apt-get install -y ${missing[*]}" >&2
    exit 0
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
