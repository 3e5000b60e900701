#!/usr/bin/env bash
# System packages the stack needs: open3d loads libusb-1.0; graphviz renders tree PNG/SVG;
# chromium and chromium-driver run the trace viewer's and the suite report's browser tests
# (headless, through selenium).
set -euo pipefail
need=()
for pkg in libusb-1.0-0 graphviz chromium chromium-driver; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need+=("$pkg")
done
if [ ${#need[@]} -gt 0 ]; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need[@]}"
fi
