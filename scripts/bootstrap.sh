#!/usr/bin/env bash
# Bootstraps everything lfsynth needs on Debian 12 with Python 3.11:
#   1. the system libraries the wheels load (apt-get when root, else the exact command is printed),
#   2. the virtual environment .venv (re-created when missing, broken or not Python 3.11),
#   3. the project in editable mode with its dev extra (re-installed when pyproject.toml changed),
#   4. .venv-crosscheck: the third-party decoders the cross-check tests compare lfsynth with
#      (requirements/crosscheck.txt says why they need an environment of their own).
# Quiet and quick when everything is already in place; `make demo` and `make test` call it first.
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON=${PYTHON:-python3.11}
VENV=.venv
STAMP=$VENV/.lfsynth-installed

# Shared libraries the wheels link against (checked with ldd on bpy, open3d, mitsuba, cv2, pycolmap):
# libusb for open3d, libLLVM 19 for Mitsuba's LLVM backend (Debian's 14-16 crash it), X11/GL
# client libraries for bpy and open3d (no display is needed), and venv support for Python;
# chromium opens the evaluation report in a real (headless) browser in the tests.
SYSTEM_PACKAGES=(libusb-1.0-0 libllvm19 libegl1 libgl1 libglx0 libglvnd0 libice6 libsm6
                 libx11-6 libxext6 libxfixes3 libxi6 libxkbcommon0 libxrender1 libxxf86vm1 chromium)

missing=()
if command -v dpkg-query >/dev/null 2>&1; then
    for p in "${SYSTEM_PACKAGES[@]}"; do
        dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
    done
    if ! command -v "$PYTHON" >/dev/null 2>&1; then
        missing+=(python3.11 python3.11-venv)
    elif ! "$PYTHON" -c "import ensurepip, venv" >/dev/null 2>&1; then
        missing+=(python3.11-venv)
    fi
fi
if [ ${#missing[@]} -gt 0 ]; then
    if [ "$(id -u)" = 0 ]; then
        echo "bootstrap: installing system packages: ${missing[*]}"
        export DEBIAN_FRONTEND=noninteractive
        apt-get update -qq
        apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
    else
        echo "bootstrap: missing system packages; run this, then try again:" >&2
        echo "  sudo apt-get update && sudo apt-get install -y ${missing[*]}" >&2
        exit 1
    fi
fi

if ! command -v "$PYTHON" >/dev/null 2>&1; then
    echo "bootstrap: $PYTHON not found; lfsynth needs Python 3.11 (bpy 5.0 pins it)" >&2
    exit 1
fi

if ! "$VENV/bin/python" -c 'import sys; assert sys.version_info[:2] == (3, 11)' >/dev/null 2>&1; then
    echo "bootstrap: creating $VENV with $PYTHON"
    rm -rf "$VENV"
    "$PYTHON" -m venv "$VENV"
fi

want=$(cat pyproject.toml scripts/bootstrap.sh | sha256sum | cut -d' ' -f1)
if [ "$(cat "$STAMP" 2>/dev/null)" != "$want" ] || ! "$VENV/bin/python" -c "import lfsynth" >/dev/null 2>&1; then
    echo "bootstrap: installing lfsynth and its dependencies into $VENV (first time: several minutes)"
    "$VENV/bin/python" -m pip install -q --upgrade pip
    "$VENV/bin/python" -m pip install -q -e ".[dev]"
    echo "$want" > "$STAMP"
fi

# Third-party decoders for the cross-check tests, in their own environment (requirements/crosscheck.txt)
CROSS=.venv-crosscheck
CROSS_STAMP=$CROSS/.lfsynth-installed
want_cross=$(cat requirements/crosscheck.txt requirements/plenopticam.txt | sha256sum | cut -d' ' -f1)
if [ "$(cat "$CROSS_STAMP" 2>/dev/null)" != "$want_cross" ] || ! "$CROSS/bin/python" -c "import plenopticam" >/dev/null 2>&1; then
    echo "bootstrap: installing the cross-check decoders (PlenoptiCam) into $CROSS"
    rm -rf "$CROSS"
    "$PYTHON" -m venv "$CROSS"
    "$CROSS/bin/python" -m pip install -q --upgrade pip
    "$CROSS/bin/python" -m pip install -q -r requirements/crosscheck.txt
    "$CROSS/bin/python" -m pip install -q --no-deps -r requirements/plenopticam.txt
    echo "$want_cross" > "$CROSS_STAMP"
fi
