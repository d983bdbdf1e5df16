#!/usr/bin/env bash
# Set up what `make run` and `make test` need on a fresh Debian machine with Python 3.11:
# the Debian packages systemd-python builds against, and the virtual environments.
#   scripts/bootstrap.sh latest     -> .venv           (newest releases from PyPI)
#   scripts/bootstrap.sh bookworm   -> .venv-bookworm  (Debian bookworm's versions, pinned)
# Idempotent: a second run only checks.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
flavour=${1:-latest}

sudo_cmd=""
if [ "$(id -u)" != 0 ]; then sudo_cmd="sudo"; fi

need_pkgs=()
dpkg -s libsystemd-dev >/dev/null 2>&1 || need_pkgs+=(libsystemd-dev)
dpkg -s pkg-config >/dev/null 2>&1 || need_pkgs+=(pkg-config)
command -v gcc >/dev/null 2>&1 || need_pkgs+=(gcc)
"$PYTHON" - <<'PY' || need_pkgs+=(python3-dev)
import os, sys, sysconfig
sys.exit(0 if os.path.exists(os.path.join(sysconfig.get_paths()["include"], "Python.h")) else 1)
PY
"$PYTHON" -c "import ensurepip, venv" >/dev/null 2>&1 || need_pkgs+=(python3-venv)
if [ ${#need_pkgs[@]} -gt 0 ]; then
  echo "bootstrap: installing Debian packages: ${need_pkgs[*]}"
  export DEBIAN_FRONTEND=noninteractive
  $sudo_cmd apt-get install -y --no-install-recommends "${need_pkgs[@]}" \
    || { $sudo_cmd apt-get update && $sudo_cmd apt-get install -y --no-install-recommends "${need_pkgs[@]}"; }
fi

case "$flavour" in
  latest) venv=.venv; pins=() ;;
  bookworm) venv=.venv-bookworm; pins=(-r requirements/bookworm.txt) ;;
  *) echo "bootstrap: unknown flavour $flavour (latest|bookworm)" >&2; exit 2 ;;
esac

stamp="$venv/.bootstrap-$(cat pyproject.toml requirements/bookworm.txt | cksum | cut -d' ' -f1)"
if [ -f "$stamp" ]; then exit 0; fi
[ -x "$venv/bin/python" ] || "$PYTHON" -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --upgrade pip
# Pins first, so the editable install below cannot upgrade them.
if [ ${#pins[@]} -gt 0 ]; then "$venv/bin/python" -m pip install --quiet "${pins[@]}"; fi
"$venv/bin/python" -m pip install --quiet "${pins[@]}" -e ".[dev,systemd,gym,plot]"
rm -f "$venv"/.bootstrap-*
touch "$stamp"
