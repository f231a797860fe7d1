#!/bin/sh
# The GPU device check (benchmarks/device_check.py) on a machine without Mitsuba and without a
# package index: unpack the bundle of benchmarks/device_bundle.py (carried as benchmarks/.device)
# into a temporary folder, put it on PYTHONPATH, and render. Arguments go to device_check.py;
# the default renders `default` 9x9 x 512² with cuda_ad_rgb to 0.5 DN. Dry run on a CPU:
#   .venv/bin/python benchmarks/device_bundle.py --from-installed
#   PYTHON=.venv/bin/python benchmarks/device_check.sh --variant llvm_ad_rgb --grid 3x3 --size 64
set -eu
here=$(cd "$(dirname "$0")" && pwd)
bundle="${DEVICE_BUNDLE:-$here/.device}"
python=${PYTHON:-python3}
for part in mitsuba drjit; do
    if [ ! -f "$bundle/$part.zip" ]; then
        echo "device_check: $bundle/$part.zip is missing; run benchmarks/device_bundle.py first" >&2
        exit 2
    fi
done
site=$(mktemp -d)
trap 'rm -rf "$site"' EXIT
for part in mitsuba drjit; do
    "$python" -m zipfile -e "$bundle/$part.zip" "$site"
done
# the unpacked packages come first: they shadow any other Mitsuba or Dr.Jit
PYTHONPATH="$site:$here/..${PYTHONPATH:+:$PYTHONPATH}" "$python" "$here/device_check.py" "$@"
