#!/usr/bin/env bash
# System libraries the Python wheels need. open3d's wheel links libusb-1.0 (Debian: libusb-1.0-0).
set -euo pipefail
if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
    if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null; then
        echo "installing libusb-1.0-0 (needed by open3d)"
        apt-get update -qq >/dev/null && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0 >/dev/null
    else
        echo "warning: libusb-1.0-0 is missing; 'import open3d' will fail. Install it with your package manager." >&2
    fi
fi
