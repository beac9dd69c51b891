#!/usr/bin/env bash
# Prepare a fresh machine for building and testing gbec:
#  1. the Debian packages of the C++ core (Eigen, Ceres, GoogleTest), installed if missing;
#  2. a virtual environment (default .venv, ignored by git) with the PyPI packages of
#     requirements-dev.txt.
set -euo pipefail
venv=${1:-.venv}
cd "$(dirname "$0")/.."

debs=(build-essential libeigen3-dev libceres-dev libgtest-dev)
missing=()
for p in "${debs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing Debian packages: ${missing[*]}"
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo apt-get update
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y --no-install-recommends "${missing[@]}"
fi

if [ ! -x "$venv/bin/python" ]; then
  echo "setup: creating virtual environment $venv"
  python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --upgrade pip
"$venv/bin/python" -m pip install --quiet -r requirements-dev.txt
echo "setup: done ($venv)"
