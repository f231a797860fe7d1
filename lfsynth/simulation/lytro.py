"""Synthetic plenoptic 1.0 (Lytro-style) raws with known truth.

Model: a hexagonal lenslet grid (pitch, rotation, offset known) over a Bayer sensor. The pixel
at offset ``δ`` (grid frame, px) from the centre of lenslet ``(i, j)`` records the light field
at the lenslet's position and the aperture sample ``(h, v) = (ch + δx, cv + δy)``: a dense
rendered light field (Mitsuba, with ray-cast GT) of ``n × n`` views at the decoder's output
lattice is sampled there (cubic splines in v, h, y, x). Vignetting: each micro-image falls off
as ``1 - (2r/pitch)⁴`` and the sensor as ``1 - 0.3 ρ²`` (ρ = distance from the centre over the
half diagonal); colour filters have gains (R 0.8, G 1, B 0.7). Shot noise (full well 4000 e⁻)
and 2 DN read noise; 12-bit (F01, BGGR) or 10-bit (Illum, GRBG) levels with black 168 (64) and
white 4095 (1023), packed into an LFP container. The white image is the same sensor under a
uniform white field, with a quarter of the noise (real white images are averages).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import replace
from enum import StrEnum

import numpy as np

from lfsynth.capture.lattice import SQRT3_2, LensLattice, Tiling
from lfsynth.capture.lfp import pack_raw, write_lfp
from lfsynth.capture.lytro import rect_columns
from lfsynth.core.color import srgb_from_linear
from lfsynth.core.images import write_image
from lfsynth.core.lightfield import LightField
from lfsynth.simulation.contract import Simulator, write_truth
from lfsynth.simulation.source import SOURCE_NAME, depth_range, linear_views, render_source


class Sensor(StrEnum):
    """The simulated cameras: Lytro F01 (12-bit BGGR ``.lfp``), Lytro Illum (10-bit GRBG
    ``.lfr``) and a lab camera behind a square micro-lens array (16-bit RGGB PNGs)."""

    F01 = "f01"
    ILLUM = "illum"
    LAB = "lab"


SENSORS = {
    "f01": {
        "bits": 12,
        "bayer": "bggr",
        "upper_left": "b",
        "black": 168,
        "white": 4095,
        "pixel_pitch": 1.4e-6,
    },
    "illum": {
        "bits": 10,
        "bayer": "grbg",
        "upper_left": "gr",
        "black": 64,
        "white": 1023,
        "pixel_pitch": 1.4e-6,
    },
    # a lab camera behind a square micro-lens array (e.g. 300 µm lenses on 6.45 µm pixels):
    # 16-bit PNGs
    "lab": {
        "bits": 16,
        "bayer": "rggb",
        "upper_left": "r",
        "black": 1024,
        "white": 65535,
        "pixel_pitch": 6.45e-6,
    },
}
GAINS = {"r": 0.8, "g": 1.0, "b": 0.7}
#: Sensor RGB -> linear sRGB, as the cameras' metadata gives it (rows sum to 1: white stays white);
#: the simulated sensor sees ``inverse(CCM) · rgb``.
CCM = ((1.60, -0.42, -0.18), (-0.28, 1.48, -0.20), (0.02, -0.52, 1.50))
#: ``camera/model`` as each camera writes it, and the serial number's first letter (private
#: metadata).
CAMERA_MODELS = {"f01": "F01", "illum": "ILLUM", "lab": "lab"}
SERIAL_PREFIXES = {"f01": "A", "illum": "B"}
#: The container each camera writes.
SENSOR_EXTENSIONS = {"f01": ".lfp", "illum": ".lfr", "lab": ".png"}


def lenslet_grid_for(
    height: int,
    width: int,
    pitch_px: float,
    rotation_deg: float,
    seed: int = 0,
    tiling: str = "hex",
) -> LensLattice:
    """A grid (``"hex"`` or ``"square"``) whose lenslets lie on the sensor with half a pitch to
    spare (for rotations of a few degrees at most: the rotation is not accounted for)."""
    rng = np.random.default_rng(seed)
    hexagonal = tiling == Tiling.HEX
    rows = int((height - 1.5 * pitch_px) // (pitch_px * (SQRT3_2 if hexagonal else 1.0)))
    cols = int((width - 2.0 * pitch_px) // pitch_px)
    offset = (pitch_px * (0.75 + 0.2 * rng.random()), pitch_px * (0.75 + 0.2 * rng.random()))
    shift = int(rng.integers(2))
    return LensLattice(
        pitch_px,
        math.radians(rotation_deg),
        offset,
        rows,
        cols,
        shift if hexagonal else 0,
        height,
        width,
        tiling,
    )


def output_columns(grid: LensLattice) -> int:
    """Columns of the decoded views: the rectangular resampling of a hexagonal grid, one per
    lenslet of a square one."""
    return len(rect_columns(grid)) if grid.tiling == Tiling.HEX else grid.cols


def dark_frame(
    height: int, width: int, black: float, white: float, rng: np.random.Generator
) -> np.ndarray:
    """float64 [H, W] dark-frame codes of a sensor: the black level, a fixed pattern of dark
    current (up to 1% of the range) and 0.2% hot pixels (20-40% of the range)."""
    span = white - black
    dark = black + span * 0.01 * rng.random((height, width)) ** 2
    hot = rng.random((height, width)) < 0.002
    dark[hot] += span * rng.uniform(0.2, 0.4, int(hot.sum()))
    return dark


def bayer_channels(height: int, width: int, pattern: str) -> np.ndarray:
    """int [H, W] channel (0 R, 1 G, 2 B) of every pixel of a Bayer pattern like ``bggr``."""
    names = {"r": 0, "g": 1, "b": 2}
    tile = np.array(
        [[names[pattern[0]], names[pattern[1]]], [names[pattern[2]], names[pattern[3]]]]
    )
    return np.tile(tile, (height // 2 + 1, width // 2 + 1))[:height, :width]


def synthesize(
    linear_views: np.ndarray,
    grid: LensLattice,
    sensor: str = "f01",
    seed: int = 0,
    noise: bool = True,
    order: int = 3,
    dark: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """uint16 [H, W] raw and white-image codes from float [n, n, Y, X, 3] linear views on the
    decoder's rectangular lattice (Y = grid rows, X = :func:`output_columns`), sampled by
    splines of ``order`` (3; 1 is faster for large sensors). ``dark``: float [H, W] dark-frame
    codes (:func:`dark_frame`) that replace the black level in both."""
    from scipy.ndimage import map_coordinates

    spec = SENSORS[sensor]
    H, W = grid.height, grid.width
    n = linear_views.shape[0]
    c = (n - 1) / 2
    rng = np.random.default_rng(seed)
    ys, xs = np.mgrid[0:H, 0:W]
    i, j, off = grid.nearest(np.stack([xs.ravel(), ys.ravel()], 1).astype(np.float64))
    if grid.tiling == Tiling.SQUARE:
        column = j.astype(np.float64)
    else:
        parity = np.mod(i + grid.row_shift, 2)
        column = (grid.pitch_px * (j + 0.5 * parity) - 0.5 * grid.pitch_px) / (
            grid.pitch_px * SQRT3_2
        )
    coords = [
        np.clip(c + off[:, 1], 0, n - 1),
        np.clip(c + off[:, 0], 0, n - 1),
        np.clip(i, 0, grid.rows - 1).astype(np.float64),
        column,
    ]
    channel = bayer_channels(H, W, spec["bayer"]).ravel()
    value = np.zeros(H * W)
    for k in range(3):
        on = channel == k
        value[on] = map_coordinates(
            linear_views[..., k], [a[on] for a in coords], order=order, mode="nearest"
        )
    r = np.linalg.norm(off, axis=1) / (0.5 * grid.pitch_px)
    inside = (i >= 0) & (i < grid.rows) & (j >= 0) & (j < grid.cols)
    rho2 = ((xs.ravel() - W / 2) ** 2 + (ys.ravel() - H / 2) ** 2) / ((W / 2) ** 2 + (H / 2) ** 2)
    vignette = np.where(inside, np.clip(1 - r**4, 0, 1), 0.0) * (1 - 0.3 * rho2)
    gain = np.array([GAINS["r"], GAINS["g"], GAINS["b"]])[channel]
    black, white = spec["black"], spec["white"]
    floor = black if dark is None else np.asarray(dark, np.float64).ravel()
    levels = (floor, black, white)
    rng = rng if noise else None
    raw = _codes(value * vignette * gain, 1.0, levels, rng).reshape(H, W)
    white_image = _codes(0.9 * vignette * gain, 0.25, levels, rng).reshape(H, W)
    return raw, white_image


def _codes(
    signal: np.ndarray, noise_scale: float, levels: tuple, rng: np.random.Generator | None
) -> np.ndarray:
    """uint16 codes of a float signal (1 = white): with ``rng``, shot noise (full well 4000 e⁻)
    and 2 DN read noise scaled by ``noise_scale``; ``levels``: (floor: the black level or
    float [N] dark-frame codes, black, white)."""
    floor, black, white = levels
    x = np.clip(signal, 0, None)
    if rng is not None:
        electrons = rng.poisson(x * 4000.0) / 4000.0
        x = (
            x
            + noise_scale * (electrons - x)
            + noise_scale * rng.normal(0, 2.0 / (white - black), x.shape)
        )
    return np.clip(np.round(floor + x * (white - black)), 0, white).astype(np.uint16)


#: The (zoomStep, focusStep) of simulated raws (a white-image set holds others too).
LENS_STEPS = (520, 310)


def metadata(grid: LensLattice, sensor: str, camera=None, steps: tuple = LENS_STEPS) -> dict:
    """Frame metadata in the key layout of each camera's own files (no truth: that is in
    ``truth.json``); with ``camera``, the main lens's focal length and f-number.

    F01 files keep packing, levels and mosaic under ``image/rawDetails``, the colour matrix as
    ``image/color/ccmRgbToSrgbArray`` and the gains as ``image/color/whiteBalanceGain``; Illum
    files keep them directly under ``image``, the matrix as ``image/color/ccm`` and the gains the
    camera computed as ``algorithms/awb/computed/gain``. ``camera/model`` names the camera."""
    spec = SENSORS[sensor]
    channels = {"r": spec["black"], "gr": spec["black"], "gb": spec["black"], "b": spec["black"]}
    raw_details = {
        "pixelPacking": {
            "bitsPerPixel": spec["bits"],
            "endianness": "big" if spec["bits"] == 12 else "little",
        },
        "pixelFormat": {"black": channels, "white": {k: spec["white"] for k in channels}},
        "mosaic": {"tile": "r,gr:gb,b", "upperLeftPixel": spec["upper_left"]},
    }
    matrix = [float(v) for row in CCM for v in row]
    gains = {"r": 1.25, "gr": 1.0, "gb": 1.0, "b": 1.43}
    doc = {
        "camera": {"make": "Lytro, Inc.", "model": CAMERA_MODELS[sensor]},
        "image": {"width": grid.width, "height": grid.height, "representation": "rawPacked"},
        "devices": {
            "sensor": {"pixelPitch": spec["pixel_pitch"]},
            "mla": {
                "tiling": "hexUniformRowMajor" if grid.tiling == Tiling.HEX else "squareUniform",
                "lensPitch": grid.pitch_px * spec["pixel_pitch"],
                "rotation": grid.rotation_rad,
            },
        },
    }
    if sensor == Sensor.ILLUM:
        doc["image"].update(raw_details)
        doc["image"]["color"] = {"ccm": matrix, "gamma": 0.416}
        doc["image"]["modulationExposureBias"] = 0.0
        doc["algorithms"] = {"awb": {"computed": {"gain": gains}}}
    else:
        doc["image"]["rawDetails"] = raw_details
        doc["image"]["color"] = {
            "ccmRgbToSrgbArray": matrix,
            "whiteBalanceGain": gains,
            "gamma": 0.416,
        }
    doc["devices"]["lens"] = {"zoomStep": steps[0], "focusStep": steps[1]}
    if camera is not None:
        # the main lens as a camera records it: focal length (m) and f-number, here those of the
        # source light field (a view pixel spans one lenslet row on the sensor; the aperture spans
        # one micro-image of ``pitch`` views' worth of baseline)
        sample = grid.row_spacing * spec["pixel_pitch"]
        focal = camera.focal_length_px * sample
        doc["devices"]["lens"].update(
            {"focalLength": focal, "fNumber": focal / (camera.baseline_m[0] * grid.pitch_px)}
        )
    return doc


def simulate_lytro(
    scene,
    out_dir: str,
    *,
    sensor: str = "f01",
    size: tuple[int, int] = (480, 480),
    pitch_px: float = 10.0,
    rotation_deg: float = 0.4,
    views: int = 9,
    spp: int = 16,
    disparity_px: float = 1.0,
    seed: int = 0,
    tiling: str = "hex",
    dark: bool = False,
    white_set: int = 0,
    on_view=None,
) -> dict:
    """Render ``scene`` as the dense source light field and write ``raw.lfp``, ``white.lfp`` (F01;
    ``raw.lfr``, ``white.lfr`` for the Illum; 16-bit one-channel ``raw.png``, ``white.png`` for
    the ``lab`` sensor), with ``dark`` also a dark frame ``dark.*`` whose offsets and hot pixels
    the raw and the white image carry, ``source.h5`` (the rendered views with GT) and
    ``truth.json`` into ``out_dir``. ``sensor``: a :class:`Sensor`; ``tiling``: ``"hex"`` or
    ``"square"`` lenslets (:class:`Tiling`). ``white_set`` > 1 also writes a camera's
    white-image set (:func:`write_white_set`) into ``whites/``.

    ``disparity_px``: the source camera's baseline is fitted so that the scene's nearest and
    farthest surfaces get ±``disparity_px`` per view step (lenslet cameras see about ±1 px).
    """
    sensor, tiling = Sensor(sensor), Tiling(tiling)
    os.makedirs(out_dir, exist_ok=True)
    H, W = size
    grid = lenslet_grid_for(H, W, pitch_px, rotation_deg, seed, tiling)
    resolution = (grid.rows, output_columns(grid))
    camera = scene.camera.replace(grid=(views, views), resolution=resolution)
    camera = camera.fit_disparity(*depth_range(scene, camera), disparity_px, -disparity_px)
    source = render_source(scene, out_dir, camera, spp, seed, on_view)
    with LightField(source) as lf:
        linear = linear_views(lf, views)
    frames = sensor_frames(linear, grid, sensor, seed, dark)
    files = write_frames(out_dir, frames, grid, sensor, camera, linear, seed)
    truth = {
        "sensor": sensor,
        "grid": grid.to_dict(),
        "views": views,
        "resolution": list(resolution),
        "disparity_px": disparity_px,
        "source": SOURCE_NAME,
        **files,
    }
    if white_set > 1:
        truth["white_set"] = write_white_set(
            os.path.join(out_dir, "whites"), grid, sensor, white_set, seed
        )
    write_truth(out_dir, truth)
    return truth


def sensor_frames(
    linear: np.ndarray, grid: LensLattice, sensor: str, seed: int, dark: bool
) -> dict[str, np.ndarray]:
    """uint16 [H, W] frames of the sensor behind ``grid`` from float64 [n, n, Y, X, 3] linear
    source views: ``raw`` and ``white``, with ``dark`` also ``dark`` (a dark frame whose offsets
    and hot pixels the other two carry)."""
    spec = SENSORS[sensor]
    rng = np.random.default_rng(seed + 1)
    floor = dark_frame(grid.height, grid.width, spec["black"], spec["white"], rng) if dark else None
    # what the colour filters see; a lab camera's PNGs carry no colour matrix to undo it with
    sensor_rgb = (
        linear
        if sensor == Sensor.LAB
        else np.clip(np.einsum("ij,...j->...i", np.linalg.inv(np.array(CCM)), linear), 0.0, None)
    )
    raw, white = synthesize(sensor_rgb, grid, sensor, seed, dark=floor)
    frames = {"raw": raw, "white": white}
    if dark:
        frames["dark"] = np.clip(
            np.round(floor + rng.normal(0, 2.0, floor.shape)), 0, spec["white"]
        ).astype(np.uint16)
    return frames


def write_frames(
    out_dir: str,
    frames: dict[str, np.ndarray],
    grid: LensLattice,
    sensor: str,
    camera,
    linear: np.ndarray,
    seed: int,
) -> dict[str, str]:
    """Write the sensor's frames (:func:`sensor_frames`) into ``out_dir`` in its camera's
    container (F01 ``.lfp``, Illum ``.lfr``: another layout, a JPEG thumbnail of the centre
    view; ``lab``: PNG); returns ``{frame: file name}``."""
    ext = SENSOR_EXTENSIONS[sensor]
    files = {name: f"{name}{ext}" for name in frames}
    if sensor == Sensor.LAB:
        for name, frame in frames.items():
            write_image(os.path.join(out_dir, files[name]), frame)
        return files
    views = linear.shape[0]
    thumbnail = srgb_from_linear(np.clip(linear[views // 2, views // 2], 0, 1))
    for name, frame in frames.items():
        raw = name == "raw"
        write_lfp(
            os.path.join(out_dir, files[name]),
            pack_raw(frame, SENSORS[sensor]["bits"]),
            metadata(grid, sensor, camera if raw else None),
            {"camera": {"serialNumber": f"{SERIAL_PREFIXES[sensor]}{seed:09d}"}} if raw else None,
            layout=sensor,
            thumbnail=thumbnail if raw else None,
        )
    return files


def write_white_set(folder: str, grid: LensLattice, sensor: str, count: int, seed: int = 0) -> dict:
    """A camera's white-image set: ``count`` packed ``MOD_000k.RAW`` frames with their ``.TXT``
    metadata (JSON, the frame wrapped as in the cameras' files), at different zoom and focus steps;
    the one at :data:`LENS_STEPS` has the raw's grid, the others a grid moved as a zoom moves the
    micro-images (0.4 px and 0.1% of the pitch per 50 zoom steps). Returns ``{file: steps}``."""
    os.makedirs(folder, exist_ok=True)
    spec = SENSORS[sensor]
    out = {}
    for k in range(count):
        steps = (LENS_STEPS[0] + 50 * (k - 1), LENS_STEPS[1] + 20 * (k - 1))
        moved = k - 1
        this = replace(
            grid,
            pitch_px=grid.pitch_px * (1 + 0.001 * moved),
            offset_xy=(grid.offset_xy[0] + 0.4 * moved, grid.offset_xy[1] + 0.3 * moved),
        )
        views = np.ones((3, 3, grid.rows, output_columns(grid), 3))
        _, white = synthesize(views, this, sensor, seed + 10 + k, order=1)
        name = f"MOD_{k:04d}"
        with open(os.path.join(folder, name + ".RAW"), "wb") as fh:
            fh.write(pack_raw(white, spec["bits"]))
        frame = {"frame": {"metadata": metadata(grid, sensor, steps=steps)}}
        with open(os.path.join(folder, name + ".TXT"), "w") as fh:
            json.dump({"master": {"picture": {"frameArray": [frame]}}}, fh, indent=1)
        out[name + ".RAW"] = list(steps)
    return out


SIMULATOR = Simulator(
    "lytro",
    "a plenoptic 1.0 (Lytro-style) lenslet raw and its white image",
    (
        "raw.lfp|raw.lfr|raw.png",
        "white.*",
        "dark.* (dark)",
        "whites/ (white_set)",
        SOURCE_NAME,
        "truth.json",
    ),
    simulate_lytro,
)
