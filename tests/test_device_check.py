"""The prepared GPU device check: its bundle fits what a device run may carry, and it runs end to
end here with the LLVM variant (the dry run), its CPU cross-check agreeing within the measured
noise."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import zipfile

import pytest
from helpers import ROOT

spec = importlib.util.spec_from_file_location(
    "device_bundle", os.path.join(str(ROOT), "benchmarks", "device_bundle.py")
)
device_bundle = importlib.util.module_from_spec(spec)
spec.loader.exec_module(device_bundle)


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    """The bundle repacked from this environment's Mitsuba and Dr.Jit (the cp312 wheels of the
    device differ only in their Python tag)."""
    out = tmp_path_factory.mktemp("bundle")
    sizes = device_bundle.build(str(out), from_installed=True)
    return out, sizes


def test_the_bundle_fits_the_device_run_with_the_project(bundle):
    out, sizes = bundle
    total = sum(sizes.values()) + device_bundle.project_size(str(ROOT))
    assert total <= device_bundle.LIMIT, total / 2**20
    names = zipfile.ZipFile(out / "mitsuba.zip").namelist()
    modules = {
        n.split("/")[1].split(".cpython-")[0]
        for n in names
        if n.count("/") == 1 and ".cpython-" in n
    }
    assert set(device_bundle.VARIANTS) <= modules and "mitsuba_alias" in modules
    assert not modules & {"cuda_ad_spectral", "llvm_ad_mono", "scalar_spectral_polarized"}
    assert "mitsuba/plugins/path.so" in names and "mitsuba/plugins/multijitter.so" in names
    assert not any(n.endswith(".pyi") or n.startswith("mitsuba/include/") for n in names)


def test_the_device_check_dry_runs_on_the_cpu(bundle, tmp_path):
    out, _ = bundle
    env = {**os.environ, "PYTHON": sys.executable, "DEVICE_BUNDLE": str(out)}
    env.pop("PYTHONPATH", None)
    result = subprocess.run(
        [
            os.path.join(str(ROOT), "benchmarks", "device_check.sh"),
            "--variant", "llvm_ad_rgb", "--grid", "2x2", "--size", "32", "--target", "3",
            "--spp", "8", "--check-views", "2", "--check-window", "16", "--check-spp", "512",
            "--out", str(tmp_path),
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )  # fmt: skip
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    report = json.loads((tmp_path / "device_check.json").read_text())
    assert report["renderer"]["variant"] == "llvm_ad_rgb" and report["views_rendered"] == 4
    assert report["views_over_target"] == 0 and report["cpu_check"]["agrees"]
    assert 0.75 <= report["cpu_check"]["z_rms"] <= 1.33
    assert (tmp_path / "centre_view.png").stat().st_size > 0
    import mitsuba  # this environment's: the check must have used the bundle's instead

    assert report["mitsuba_from"] != os.path.dirname(mitsuba.__file__)


def test_the_check_says_what_is_missing(tmp_path):
    env = {**os.environ, "DEVICE_BUNDLE": str(tmp_path)}
    result = subprocess.run(
        [os.path.join(str(ROOT), "benchmarks", "device_check.sh")], env=env, capture_output=True,
        text=True,
    )  # fmt: skip
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        f"device_check: {tmp_path}/mitsuba.zip is missing; run benchmarks/device_bundle.py first"
    ]
