#!/usr/bin/env bash
# Make sure the Mesa libraries for offscreen MuJoCo rendering are present.
# As root, installs the missing Debian packages; otherwise prints the exact command to run.
set -euo pipefail
missing=()
for pkg in "$@"; do
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || missing+=("$pkg")
done
((${#missing[@]} == 0)) && exit 0
if ! command -v apt-get >/dev/null 2>&1; then
  echo ">> offscreen rendering needs: ${missing[*]} (no apt-get here: install the equivalent Mesa/EGL/OSMesa libraries)" >&2
  exit 0
fi
if [[ $(id -u) -eq 0 ]]; then
  echo ">> installing Mesa packages for offscreen rendering: ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq >/dev/null && apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null \
    || echo ">> apt-get failed; rendering may not work. Try: apt-get install ${missing[*]}" >&2
else
  echo ">> offscreen rendering needs Mesa; run: sudo apt-get install -y ${missing[*]}" >&2
fi
