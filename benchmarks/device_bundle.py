"""The files the GPU device check needs, small enough to travel: Mitsuba and Dr.Jit repacked.

The device machine runs Python 3.12 with numpy, scipy, h5py and OpenCV but no Mitsuba, reaches no
package index, and takes at most 64 MiB of files a run, the project's own files included. The
mitsuba wheel alone is 62.5 MB; this keeps what lfsynth's renders use (the ``cuda_ad_rgb``,
``llvm_ad_rgb`` and ``scalar_rgb`` variants, the plugins) and drops the other variants, the
spectral upsampling table, headers, CMake files, type stubs and the plugins no lfsynth scene
loads. The bundle is a folder of zip files (``benchmarks/.device/*.zip``) that
``benchmarks/device_check.sh`` unpacks on the device and puts on ``PYTHONPATH``.

Run: ``.venv/bin/python benchmarks/device_bundle.py`` (downloads the cp312 wheels of the installed
versions from PyPI and repacks them), or ``--from-installed`` (repacks this environment's own
packages: what the dry run on this machine uses). It prints every part's size and the total with
the project's files, and exits 1 when that is over the limit.
"""

from __future__ import annotations

import argparse
import fnmatch
import os
import subprocess
import sys
import tempfile
import zipfile
from importlib import metadata

#: What a device run may carry, the project's files included (bytes).
LIMIT = 64 * 2**20

#: Where the bundle is written (ignored by git; ``carry`` it to the device).
DEFAULT_OUT = os.path.join("benchmarks", ".device")

#: The Mitsuba variants kept.
VARIANTS = ("cuda_ad_rgb", "llvm_ad_rgb", "scalar_rgb")

#: Members dropped from the packages (fnmatch patterns on the path inside the wheel). Other
#: variants are dropped by :func:`kept`.
DROPPED = (
    "mitsuba/include/*",
    "mitsuba/cmake/*",
    "*.pyi",
    "*/__pycache__/*",
    "mitsuba/data/srgb.coeff",  # spectral upsampling: spectral variants only
    "mitsuba/data/ior/*",  # conductor tables: lfsynth's conductors are "none" (a perfect mirror)
    "mitsuba/plugins/ellipsoids*.so",
    "mitsuba/plugins/sdfgrid.so",
    "mitsuba/plugins/*curve.so",
    "mitsuba/plugins/*sunsky.so",
    "mitsuba/plugins/ptracer.so",
    "mitsuba/plugins/volpathmis.so",
    "mitsuba/plugins/prb*.so",
    "mitsuba/plugins/direct_projective.so",
    "drjit/include/*",
    "drjit/cmake/*",
)


def kept(name: str) -> bool:
    """Whether the member ``name`` (a path inside a wheel) goes into the bundle."""
    if any(fnmatch.fnmatch(name, pattern) for pattern in DROPPED):
        return False
    base = name.rsplit("/", 1)[-1]
    module = base.split(".cpython-")[0]
    if name.startswith("mitsuba/") and name.count("/") == 1 and ".cpython-" in base:
        return module in VARIANTS or not module.startswith(("scalar_", "llvm_", "cuda_"))
    return True


def repack(members, out_path: str) -> int:
    """Write the kept ``(name, read)`` members into a deflated zip; returns its size in bytes."""
    with zipfile.ZipFile(out_path, "w", zipfile.ZIP_DEFLATED, compresslevel=9) as out:
        for name, read in members:
            if kept(name):
                out.writestr(name, read())
    return os.path.getsize(out_path)


def wheel_members(path: str):
    """The ``(name, read)`` members of a wheel."""
    archive = zipfile.ZipFile(path)
    return [(info.filename, lambda i=info: archive.read(i)) for info in archive.infolist()]


def installed_members(package: str):
    """The ``(name, read)`` files of an installed package (its own folder only)."""
    import importlib.util

    spec = importlib.util.find_spec(package)
    root = os.path.dirname(spec.origin)
    top = os.path.dirname(root)
    out = []
    for folder, _, files in os.walk(root):
        for file in files:
            path = os.path.join(folder, file)
            name = os.path.relpath(path, top).replace(os.sep, "/")

            def read(path=path):
                with open(path, "rb") as f:
                    return f.read()

            out.append((name, read))
    return out


def download(python: str, folder: str) -> dict[str, str]:
    """The manylinux wheels of the installed mitsuba and drjit versions for ``python``."""
    specs = [f"{name}=={metadata.version(name)}" for name in ("mitsuba", "drjit")]
    subprocess.run(
        [sys.executable, "-m", "pip", "download", *specs, "--no-deps", "--only-binary=:all:",
         "--python-version", python, "--platform", "manylinux_2_28_x86_64", "-d", folder],
        check=True,
        stdout=subprocess.DEVNULL,
    )  # fmt: skip
    found = {}
    for file in os.listdir(folder):
        found[file.split("-")[0]] = os.path.join(folder, file)
    return found


def project_size(root: str = ".") -> int:
    """Bytes of the project's tracked files (what a device run copies besides the bundle)."""
    names = subprocess.run(
        ["git", "-C", root, "ls-files", "-z"], check=True, capture_output=True
    ).stdout.split(b"\0")
    return sum(
        os.path.getsize(os.path.join(root, n.decode()))
        for n in names
        if n and os.path.isfile(os.path.join(root, n.decode()))
    )


def build(out: str, from_installed: bool, python: str = "3.12") -> dict[str, int]:
    """Write the bundle into ``out``; returns each zip's size in bytes."""
    os.makedirs(out, exist_ok=True)
    for old in os.listdir(out):
        if old.endswith(".zip"):
            os.remove(os.path.join(out, old))
    sizes = {}
    with tempfile.TemporaryDirectory() as tmp:
        wheels = {} if from_installed else download(python, tmp)
        for package in ("mitsuba", "drjit"):
            members = (
                installed_members(package) if from_installed else wheel_members(wheels[package])
            )
            path = os.path.join(out, f"{package}.zip")
            sizes[path] = repack(members, path)
    return sizes


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=DEFAULT_OUT, help=f"bundle folder (default {DEFAULT_OUT})")
    parser.add_argument(
        "--from-installed",
        action="store_true",
        help="repack this environment's packages (the dry run) instead of the cp312 wheels",
    )
    parser.add_argument("--python", default="3.12", help="Python of the device (default 3.12)")
    args = parser.parse_args()
    sizes = build(args.out, args.from_installed, args.python)
    project = project_size()
    for path, size in sizes.items():
        print(f"{path}: {size / 2**20:.1f} MiB")
    total = project + sum(sizes.values())
    print(
        f"project files {project / 2**20:.1f} MiB; in all {total / 2**20:.1f} MiB of "
        f"{LIMIT / 2**20:.0f} MiB"
    )
    return 0 if total <= LIMIT else 1


if __name__ == "__main__":
    sys.exit(main())
