#!/usr/bin/env bash
# Install, on Debian 12 or 13, the system packages manylights needs that are missing: Embree's
# headers and library and libclang (bindgen reads the installed headers), npm where there is no
# `npm` (scenes/dragon/fetch.sh fetches the dragon with it), and the packages named as arguments.
# As root it runs apt-get itself, else through sudo. Refreshes the package list before installing;
# recommended packages are left out (Debian's npm would bring a terminal emulator).
set -euo pipefail
wanted=(libembree-dev libclang-dev "$@")
command -v npm >/dev/null || wanted+=(npm)
missing=()
for pkg in "${wanted[@]}"; do
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || missing+=("$pkg")
done
[ ${#missing[@]} -gt 0 ] || exit 0
sudo=()
[ "$(id -u)" -eq 0 ] || sudo=(sudo)
echo "setup: installing ${missing[*]}"
"${sudo[@]}" apt-get update -qq
"${sudo[@]}" env DEBIAN_FRONTEND=noninteractive \
  apt-get install -y -qq --no-install-recommends "${missing[@]}"
