"""Lenslet decoding against an independent decoder: PlenoptiCam (``plenopticam`` 0.9.3 on PyPI,
in its own environment ``.venv-crosscheck``, which ``make test`` bootstraps) decodes the same
simulated Illum raw with its own LFP reader, micro-lens calibration, alignment and viewpoint
extraction. Its centre view and lfsynth's agree to ≥ 30 dB once aligned (a sub-pixel shift and
a gain and offset per channel: the two decoders put the view lattice's origin and the
normalisation in different places)."""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import numpy as np
import pytest

from lfsynth.capture.lytro import ingest_lytro
from lfsynth.core.lightfield import LightField
from lfsynth.simulation.lytro import simulate_lytro
from lfsynth.synthesis.scene.scripts import build_scene

ROOT = Path(__file__).resolve().parents[1]
CROSS_PYTHON = ROOT / ".venv-crosscheck" / "bin" / "python"
DRIVER = Path(__file__).resolve().parent / "tools" / "plenopticam_decode.py"


def aligned_psnr(
    theirs: np.ndarray, ours: np.ndarray, border: int = 4
) -> tuple[float, tuple[float, float]]:
    """PSNR (peak 1, dB) of ``ours`` [Y, X, 3] against ``theirs`` after aligning theirs to it: the
    sub-pixel shift by phase correlation, then a least-squares gain and offset per channel.
    Returns (PSNR, (dx, dy) shift in px)."""
    import cv2

    h, w = min(theirs.shape[0], ours.shape[0]), min(theirs.shape[1], ours.shape[1])
    a, b = theirs[:h, :w].astype(np.float64), ours[:h, :w].astype(np.float64)
    (dx, dy), _ = cv2.phaseCorrelate(a.mean(2).astype(np.float32), b.mean(2).astype(np.float32))
    a = cv2.warpAffine(
        a.astype(np.float32),
        np.float32([[1, 0, dx], [0, 1, dy]]),
        (w, h),
        flags=cv2.INTER_CUBIC,
        borderMode=cv2.BORDER_REFLECT,
    ).astype(np.float64)
    inner = (slice(border, h - border), slice(border, w - border))
    a, b = a[inner], b[inner]
    fitted = np.empty_like(a)
    for k in range(3):
        design = np.stack([a[..., k].ravel(), np.ones(a[..., k].size)], 1)
        coef, *_ = np.linalg.lstsq(design, b[..., k].ravel(), rcond=None)
        fitted[..., k] = (design @ coef).reshape(a.shape[:2])
    mse = np.mean((np.clip(fitted, 0, 1) - np.clip(b, 0, 1)) ** 2)
    return 10 * math.log10(1.0 / mse), (dx, dy)


@pytest.fixture(scope="module")
def decoded(tmp_path_factory):
    if not CROSS_PYTHON.exists():
        pytest.skip(
            ".venv-crosscheck is missing: `make test` (scripts/bootstrap.sh) installs "
            "PlenoptiCam there"
        )
    root = tmp_path_factory.mktemp("plenopticam")
    simulate_lytro(
        build_scene("lambertian_large"), str(root), sensor="illum", size=(480, 480), spp=64, seed=3
    )
    ours, provenance = ingest_lytro(
        str(root / "raw.lfr"), str(root / "white.lfr"), str(root / "lfsynth.h5")
    )
    theirs = root / "plenopticam.npy"
    run = subprocess.run(
        [
            str(CROSS_PYTHON),
            str(DRIVER),
            str(root / "raw.lfr"),
            str(root / "white.lfr"),
            "9",
            str(theirs),
        ],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=root,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    with LightField(ours) as lf, LightField(str(root / "source.h5")) as source:
        return (
            np.load(theirs),
            lf.view_linear(4, 4).astype(np.float64),
            source.view_linear(4, 4).astype(np.float64),
            provenance,
        )


def test_plenopticam_and_lfsynth_decode_the_same_centre_view(decoded):
    theirs, ours, truth, provenance = decoded
    assert theirs.shape[:2] == (9, 9) and theirs.shape[-1] == 3
    assert (
        abs(theirs.shape[2] - ours.shape[0]) <= 2 and abs(theirs.shape[3] - ours.shape[1]) <= 2
    )  # the same lenslet lattice
    psnr, shift = aligned_psnr(theirs[4, 4], ours)
    assert psnr >= 30.0, (psnr, shift)
    assert max(abs(s) for s in shift) < 1.5  # at most a lenslet's worth of lattice origin
    # both are decodings of the rendered centre view: lfsynth's the closer one
    assert aligned_psnr(ours, truth)[0] >= aligned_psnr(theirs[4, 4], truth)[0] - 0.5


def test_the_comparison_sees_the_viewpoint(decoded):
    """The aligned PSNR is not blind: PlenoptiCam's centre view against lfsynth's outermost view
    in the same row (4 px of parallax on near surfaces) scores clearly lower."""
    theirs, ours, truth, _ = decoded
    assert aligned_psnr(theirs[4, 4], ours)[0] > aligned_psnr(theirs[4, 0], ours)[0] + 3.0
