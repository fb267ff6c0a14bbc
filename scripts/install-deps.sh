#!/usr/bin/env bash
# Installs the Debian 12 packages srs-track needs, if any is missing.
# Run as root (or with sudo available). Safe to run again: it installs nothing twice.
set -euo pipefail

PACKAGES=(
  libopencv-dev clang libclang-dev   # OpenCV 4.6 for the opencv crate (and its bindgen)
  pkg-config                         # how the opencv crate finds OpenCV
  libfontconfig1-dev fonts-dejavu-core  # fonts for the plots
  make
  ffmpeg                             # ffprobe, and checking clips by hand
)

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

if [ ${#missing[@]} -gt 0 ]; then
  echo "installing: ${missing[*]}" >&2
  SUDO=""
  if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# rustfmt and clippy for `make test`, where rustup manages the toolchain.
if command -v rustup >/dev/null 2>&1; then
  cargo fmt --version >/dev/null 2>&1 || rustup component add rustfmt
  cargo clippy --version >/dev/null 2>&1 || rustup component add clippy
fi
