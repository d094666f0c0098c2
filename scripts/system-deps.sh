#!/usr/bin/env bash
# System packages (Debian names): the OpenGL libraries the simulator's offscreen rendering
# needs, libfreenect (the Kinect camera source, and fakenect, the playback library its tests
# play a recorded dump through), the Chromium the browser tests drive (Playwright with
# executable_path=/usr/bin/chromium; never a downloaded browser), and Node.js with npm for the
# checks that read recordings and the live Foxglove view with Foxglove's own libraries.
# Installed with apt-get when run as root; otherwise prints what to install. Idempotent.
# A browser that cannot be installed (another distribution's package name) is reported and
# does not stop the install: only the browser tests need it, and they say so when it is missing.
set -euo pipefail
required=(libegl1 libgl1-mesa-dri libosmesa6 libfreenect0.5)
# Optional packages and the command each provides: a command already on the PATH (Node.js
# from NodeSource ships npm inside its nodejs package) needs nothing installed.
optional=(chromium:chromium nodejs:node npm:npm)
missing() {
    for p in "$@"; do
        dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || echo "$p"
    done
}
missing_commands() {
    for entry in "$@"; do
        command -v "${entry#*:}" >/dev/null 2>&1 || missing "${entry%%:*}"
    done
}
need=($(missing "${required[@]}"))
want=($(missing_commands "${optional[@]}"))
[ ${#need[@]} -eq 0 ] && [ ${#want[@]} -eq 0 ] && exit 0
if ! command -v apt-get >/dev/null 2>&1; then
    echo "cobench: install the OpenGL libraries for offscreen rendering (EGL or OSMesa), libfreenect for the Kinect and Chromium for the browser tests: ${need[*]} ${want[*]}" >&2
    exit 0
fi
if [ "$(id -u)" -ne 0 ]; then
    echo "cobench: camera rendering, the Kinect and the browser tests need: sudo apt-get install -y ${need[*]} ${want[*]}" >&2
    exit 0
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
if [ ${#need[@]} -gt 0 ]; then
    apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
fi
if [ ${#want[@]} -gt 0 ]; then
    apt-get install -y -qq --no-install-recommends "${want[@]}" >/dev/null ||
        echo "cobench: could not install ${want[*]}; the browser tests need /usr/bin/chromium, the JavaScript checks node and npm" >&2
fi
