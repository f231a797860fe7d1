"""Focused plenoptic (2.0, Raytrix-style) raws: calibration XML, micro-lens addressing and
all-in-focus view rendering without pixel-wise depth.

Calibration XML (Raytrix-style ``RayCalibData``): ``diameter`` (micro-lens pitch, px),
``rotation`` (rad), ``offset`` (x, y: the centre of lens (0, 0) from the image centre
``((W - 1)/2, (H - 1)/2)``, px, pixel centres at integers),
``lens_base_x``/``lens_base_y`` (lattice bases in units of the diameter) and one ``lens_type``
per micro-lens type with its lattice ``offset`` and ``depth_range`` (min, max virtual depth).
Lens ``(a, b)`` sits at ``centre + offset + R·D·(a·base_x + b·base_y)``; on the hexagonal
lattice with three types, lens ``(a, b)`` has the type ``t`` with ``(a - b) - (a_t - b_t) ≡ 0
(mod 3)``, so each lens's six neighbours are of the other two types.

Rendering (after Lumsdaine & Georgiev's patch rendering): a micro-lens images the main lens's
virtual image at virtual depth ν demagnified by 1/ν and inverted, so a patch of ``P = D/ν``
pixels from each micro-image, flipped and laid side by side, tiles the virtual image. Without
pixel-wise depth the patch size is chosen per micro-image: for every candidate ``P`` the image
of all patches (each scaled down to the smallest size, which also band-limits them) is
assembled, and a lens takes the ``P`` that minimises the grey-level jumps across its patch's
borders; micro-images without texture take the largest patch; a median over each lens and its
six neighbours cleans the map. Views come from patches displaced inside the micro-images. Each
lens type renders its own image from its sub-lattice; the type images are aligned by
normalised cross-correlation (sub-pixel) and merged, each weighted where
the chosen virtual depth lies in that type's focal range.
"""
from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from lfsynth import limits
from lfsynth.errors import InputError

#: Largest calibration XML read (bytes): a real one is a few kB.
MAX_XML_BYTES = 16 * 2**20
#: Most micro-lens types (Raytrix cameras have one or three).
MAX_LENS_TYPES = 3


@dataclass(frozen=True)
class LensType:
    offset: tuple  # lattice (a, b) of one lens of this type
    depth_min: float
    depth_max: float


@dataclass(frozen=True)
class RaytrixCalibration:
    """Micro-lens layout of a focused plenoptic camera (see the module docstring)."""

    diameter_px: float
    rotation_rad: float
    offset_xy: tuple
    base_x: tuple
    base_y: tuple
    types: tuple

    def to_dict(self) -> dict:
        return {"diameter_px": self.diameter_px, "rotation_rad": self.rotation_rad, "offset_xy": list(self.offset_xy), "base_x": list(self.base_x), "base_y": list(self.base_y),
                "types": [{"offset": list(t.offset), "depth_range": [t.depth_min, t.depth_max]} for t in self.types]}

    def lenses(self, height: int, width: int, margin: float = 0.5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Lenses whose micro-image lies on the ``height × width`` image (``margin`` diameters
        inside): float64 [K, 2] centres (x, y), int64 [K, 2] lattice (a, b), int64 [K] type."""
        c, s = math.cos(self.rotation_rad), math.sin(self.rotation_rad)
        R = np.array([[c, -s], [s, c]])
        basis = R @ (self.diameter_px * np.array([self.base_x, self.base_y]).T)  # columns: sensor vectors of a, b
        origin = np.array([(width - 1) / 2.0, (height - 1) / 2.0]) + np.asarray(self.offset_xy)  # pixel centres at integers
        corners = np.array([[0, 0], [width, 0], [0, height], [width, height]], float) - origin
        ab = np.linalg.solve(basis, corners.T).T
        lo, hi = np.floor(ab.min(axis=0)) - 1, np.ceil(ab.max(axis=0)) + 1
        a, b = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1), indexing="ij")
        lattice = np.stack([a.ravel(), b.ravel()], 1).astype(np.int64)
        centres = origin + lattice @ basis.T
        m = margin * self.diameter_px
        keep = (centres[:, 0] >= m) & (centres[:, 1] >= m) & (centres[:, 0] <= width - 1 - m) & (centres[:, 1] <= height - 1 - m)
        lattice, centres = lattice[keep], centres[keep]
        return centres, lattice, self.type_of(lattice)

    def type_of(self, lattice: np.ndarray) -> np.ndarray:
        """int64 [K] type index of lenses at lattice (a, b) [K, 2]."""
        if len(self.types) == 1:
            return np.zeros(len(lattice), np.int64)
        key = np.mod(lattice[:, 0] - lattice[:, 1], len(self.types))
        out = np.zeros(len(lattice), np.int64)
        for t, lens_type in enumerate(self.types):
            out[key == (lens_type.offset[0] - lens_type.offset[1]) % len(self.types)] = t
        return out


def _number(node, path: str, xml_path: str, field: str) -> float:
    """The finite number in element ``path`` below ``node``; InputError naming ``field`` in
    ``xml_path`` where it is missing, not a number, infinite or NaN."""
    found = node.find(path)
    if found is None or found.text is None:
        raise InputError(xml_path, f"calibration lacks <{field}>")
    text = found.text.strip()
    shown = repr(text) if len(text) <= 40 else repr(text[:37] + "...")
    try:
        value = float(text)
    except ValueError:
        raise InputError(xml_path, f"<{field}> is not a number: {shown}") from None
    if not math.isfinite(value):
        raise InputError(xml_path, f"<{field}> is {shown} (a finite number expected)")
    return value


def _integer(node, path: str, xml_path: str, field: str) -> int:
    """The integer in element ``path`` below ``node`` (an integer-valued number)."""
    value = _number(node, path, xml_path, field)
    if not value.is_integer():
        raise InputError(xml_path, f"<{field}> is {value:g} (an integer lattice index expected)")
    return int(value)


def _parse_xml(path: str) -> ET.Element:
    """The root element of an XML file of at most :data:`MAX_XML_BYTES`, nested at most
    :data:`lfsynth.limits.MAX_NESTING` levels (checked while parsing). Entities declared in the
    file are expanded by expat within its amplification limits; external entities never are."""
    data = limits.read_bounded(path, MAX_XML_BYTES, "calibration file")
    parser = ET.XMLPullParser(events=("start", "end"))
    root, depth = None, 0
    try:
        for offset in range(0, max(len(data), 1), 2**16):
            parser.feed(data[offset:offset + 2**16])
            for event, element in parser.read_events():
                depth += 1 if event == "start" else -1
                root = element if root is None else root
                if depth > limits.MAX_NESTING:
                    raise InputError(path, f"XML nested deeper than {limits.MAX_NESTING} levels")
        parser.close()
    except ET.ParseError as exc:
        raise InputError(path, f"not an XML file ({str(exc).splitlines()[0][:120]})") from None
    return root


def read_calibration(path: str | os.PathLike) -> RaytrixCalibration:
    """Read a Raytrix-style calibration XML.

    Raises:
        InputError: missing or too large a file, not XML, a required field missing, not a
            finite number (or not an integer lattice offset), depth ranges not ``0 < min < max``,
            lens bases that are not a hexagonal pair.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputError(path, "calibration file not found")
    root = _parse_xml(path)
    diameter = _number(root, "diameter", path, "diameter")
    rotation = _number(root, "rotation", path, "rotation")
    offset = (_number(root, "offset/x", path, "offset/x"), _number(root, "offset/y", path, "offset/y"))
    base_x = (_number(root, "lens_base_x/x", path, "lens_base_x/x"), _number(root, "lens_base_x/y", path, "lens_base_x/y"))
    base_y = (_number(root, "lens_base_y/x", path, "lens_base_y/x"), _number(root, "lens_base_y/y", path, "lens_base_y/y"))
    nodes = root.findall("lens_type")
    if not nodes:
        raise InputError(path, "calibration lacks <lens_type> entries")
    if len(nodes) > MAX_LENS_TYPES:
        raise InputError(path, f"calibration has {len(nodes)} <lens_type> entries (1 to {MAX_LENS_TYPES} expected)")
    if diameter <= 2:
        raise InputError(path, f"<diameter> {diameter} px is too small")
    if diameter > math.sqrt(limits.MAX_PIXELS):
        raise InputError(path, f"<diameter> {diameter:g} px is too large (one micro-image would exceed the pixel limit of {limits.MAX_PIXELS / 1e6:.0f} MP)")
    types = tuple(_lens_type(node, diameter, path) for node in nodes)
    with np.errstate(over="ignore"):  # bases of 1e200 overflow to inf: refused as not hexagonal below
        determinant = np.linalg.det(np.array([base_x, base_y]))
    if abs(determinant) < 1e-6:
        raise InputError(path, "<lens_base_x> and <lens_base_y> are parallel")
    spacing = diameter * min(math.hypot(*base_x), math.hypot(*base_y))
    if spacing < 2:
        raise InputError(path, f"lens bases of {spacing:.3g} px are too short (micro-lenses at least 2 px apart expected)")
    # the type rule and the six neighbour steps assume a hexagonal basis with base_y at +60°
    angle = math.degrees(math.atan2(base_x[0] * base_y[1] - base_x[1] * base_y[0], base_x[0] * base_y[0] + base_x[1] * base_y[1]))
    if abs(angle - 60.0) > 1.0 or abs(math.hypot(*base_x) - math.hypot(*base_y)) > 0.01 * math.hypot(*base_x):
        raise InputError(path, f"lens bases must be a hexagonal pair (equal length, base_y at +60° from base_x); they are {angle:.1f}° apart")
    return RaytrixCalibration(diameter, rotation, offset, base_x, base_y, types)


def _lens_type(node: ET.Element, diameter: float, path: str) -> LensType:
    """One ``<lens_type>``: integer lattice offset, virtual depth range ``0 < min < max`` (with
    ``diameter / min`` finite: the largest patch size)."""
    offset = (_integer(node, "offset/x", path, "lens_type/offset/x"), _integer(node, "offset/y", path, "lens_type/offset/y"))
    low = _number(node, "depth_range/min", path, "lens_type/depth_range/min")
    high = _number(node, "depth_range/max", path, "lens_type/depth_range/max")
    if not (0 < low < high) or not math.isfinite(diameter / low):
        raise InputError(path, f"<lens_type/depth_range> is {low:g}..{high:g} (virtual depths 0 < min < max expected)")
    return LensType(offset, low, high)


def write_calibration(path: str | os.PathLike, calib: RaytrixCalibration) -> str:
    """Write the calibration XML (the fields :func:`read_calibration` needs)."""
    root = ET.Element("RayCalibData", version="1.0")

    def pair(parent, name, xy):
        node = ET.SubElement(parent, name)
        ET.SubElement(node, "x").text = repr(float(xy[0]))
        ET.SubElement(node, "y").text = repr(float(xy[1]))

    ET.SubElement(root, "diameter").text = repr(calib.diameter_px)
    ET.SubElement(root, "rotation").text = repr(calib.rotation_rad)
    pair(root, "offset", calib.offset_xy)
    pair(root, "lens_base_x", calib.base_x)
    pair(root, "lens_base_y", calib.base_y)
    for i, t in enumerate(calib.types):
        node = ET.SubElement(root, "lens_type", id=str(i))
        pair(node, "offset", t.offset)
        rng = ET.SubElement(node, "depth_range")
        ET.SubElement(rng, "min").text = repr(t.depth_min)
        ET.SubElement(rng, "max").text = repr(t.depth_max)
    ET.indent(root)
    path = os.fspath(path)
    ET.ElementTree(root).write(path, encoding="utf-8", xml_declaration=True)
    return path


@dataclass
class Rendering:
    """All-in-focus views of a focused plenoptic raw.

    Attributes:
        views: float32 [V, H, Y, X, C] (V = H = len(offsets)).
        patch_size: float64 [K] chosen patch size per lens (px); virtual depth = D / patch_size.
        centres: float64 [K, 2] lens centres (x, y); types: int64 [K].
        virtual_depth_map: float32 [Y, X] virtual depth of the lens each output pixel comes from.
        shifts: per type the (dx, dy) cross-correlation shift applied before merging (px).
        p_min: the output scale: ``D / p_min`` raw pixels per output pixel at the lens plane.
    """

    views: np.ndarray
    patch_size: np.ndarray
    centres: np.ndarray
    types: np.ndarray
    virtual_depth_map: np.ndarray
    shifts: list
    p_min: int


def _neighbours(lattice: np.ndarray) -> np.ndarray:
    """int64 [K, 6] indices of each lens's six lattice neighbours (-1 where absent)."""
    index = {tuple(ab): k for k, ab in enumerate(lattice.tolist())}
    steps = ((1, 0), (-1, 0), (0, 1), (0, -1), (1, -1), (-1, 1))
    return np.array([[index.get((a + da, b + db), -1) for da, db in steps] for a, b in lattice.tolist()], np.int64)


def _blur_level(scale: float) -> float:
    """Anti-alias σ (raw px, rounded to 0.4 px so few copies are kept) for sampling at
    ``scale`` raw pixels per output pixel."""
    return round(2.5 * 0.5 * math.sqrt(max(scale**2 - 1.0, 0.0))) / 2.5


def _prefiltered(gray_or_rgb: np.ndarray, sigma: float) -> np.ndarray:
    import cv2

    return gray_or_rgb if sigma < 0.05 else cv2.GaussianBlur(gray_or_rgb, (0, 0), sigma)


class _Sampler:
    """Output pixel → raw position for a lens, patch size and patch offset (flipped patches)."""

    def __init__(self, centres: np.ndarray, diameter: float, p_min: int, shape_yx: tuple, out_shape: tuple):
        self.centres, self.D, self.p_min = centres, diameter, p_min
        H, W = shape_yx
        Y, X = out_shape
        self.scale = p_min / diameter
        self.positions = (centres - [(W - 1) / 2.0, (H - 1) / 2.0]) * self.scale + [(X - 1) / 2.0, (Y - 1) / 2.0]  # lens centres in output px
        ys, xs = np.mgrid[0:Y, 0:X]
        self.pixels = np.stack([xs.ravel(), ys.ravel()], 1).astype(np.float64)

    def raw_xy(self, lens: np.ndarray, patch: np.ndarray, offset, pixels: np.ndarray) -> np.ndarray:
        return self.centres[lens] + np.asarray(offset) - (pixels - self.positions[lens]) * (patch / self.p_min)[:, None]


def _sample(image: np.ndarray, xy: np.ndarray) -> np.ndarray:
    from scipy.ndimage import map_coordinates

    if image.ndim == 2:
        return map_coordinates(image, [xy[:, 1], xy[:, 0]], order=1, mode="nearest")
    return np.stack([map_coordinates(image[..., k], [xy[:, 1], xy[:, 0]], order=1, mode="nearest") for k in range(image.shape[2])], -1)


def ncc_shift(reference: np.ndarray, image: np.ndarray, search: int = 2, min_peak: float = 0.9) -> tuple[float, float]:
    """Sub-pixel shift (dx, dy) that maps ``image`` onto ``reference``: the peak of their
    normalised cross-correlation over ±``search`` px, refined by a parabola through its
    neighbours; (0, 0) unless the peak is above ``min_peak`` and inside the search window."""
    import cv2

    s = search
    template = np.ascontiguousarray(reference[s:-s, s:-s], np.float32)
    scores = cv2.matchTemplate(np.ascontiguousarray(image, np.float32), template, cv2.TM_CCOEFF_NORMED)  # [2s+1, 2s+1]
    iy, ix = np.unravel_index(np.argmax(scores), scores.shape)
    if scores[iy, ix] < min_peak or not (0 < ix < 2 * s and 0 < iy < 2 * s):
        return 0.0, 0.0

    def vertex(a, b, c):
        denominator = a - 2 * b + c
        return 0.0 if denominator == 0 else 0.5 * (a - c) / denominator

    dx = ix - s + vertex(scores[iy, ix - 1], scores[iy, ix], scores[iy, ix + 1])
    dy = iy - s + vertex(scores[iy - 1, ix], scores[iy, ix], scores[iy + 1, ix])
    return float(dx), float(dy)


def choose_patch_sizes(gray: np.ndarray, calib: RaytrixCalibration, centres: np.ndarray, lattice: np.ndarray, candidates: list[float], p_min: int, out_shape: tuple, texture_threshold: float = 0.003) -> np.ndarray:
    """float64 [K] patch size per lens (one of ``candidates``).

    For each candidate the image is assembled from all patches (scaled down to the smallest
    size, with one band limit for all); along every border between two lenses' cells the grey
    value of a pixel as its own patch shows it is compared with the neighbour's patch extended
    over it — the same point of the virtual image when the size is right, so the jump across
    the border vanishes. A lens takes the candidate with the smallest mean jump along its
    borders; textureless micro-images take the largest; then the median over the lens and its
    six neighbours."""
    from scipy.spatial import cKDTree

    import cv2

    sampler = _Sampler(centres, calib.diameter_px, p_min, gray.shape, out_shape)
    _, owner = cKDTree(sampler.positions).query(sampler.pixels, workers=-1)
    Y, X = out_shape
    label = owner.reshape(Y, X)
    # border pixels: each pixel of a cell next to another lens's cell, with that lens
    here, there = [], []
    for shift in ((0, 1), (1, 0), (0, -1), (-1, 0)):
        other = np.roll(label, shift, axis=(0, 1))
        border = other != label
        border[: max(shift[0], 0), :] = border[Y + min(shift[0], 0):, :] = False
        border[:, : max(shift[1], 0)] = border[:, X + min(shift[1], 0):] = False
        flat = np.flatnonzero(border.ravel())
        here.append(flat)
        there.append(other.ravel()[flat])
    here, there = np.concatenate(here), np.concatenate(there)
    own = label.ravel()[here]
    points = sampler.pixels[here]
    costs = np.full((len(candidates), len(centres)), np.inf)
    for ci, P in enumerate(candidates):
        # the same band limit in the assembled image for every candidate: σ = 0.5 output px
        image = cv2.GaussianBlur(gray, (0, 0), 0.5 * P / p_min)
        size = np.full(len(here), P)
        # the border pixel as its own lens's patch shows it and as the neighbour's patch,
        # extended over it, would: the same point of the virtual image when P is right
        mine = _sample(image, sampler.raw_xy(own, size, (0.0, 0.0), points))
        theirs = _sample(image, sampler.raw_xy(there, size, (0.0, 0.0), points))
        jump = np.abs(mine - theirs)
        total = np.bincount(own, weights=jump, minlength=len(centres)) + np.bincount(there, weights=jump, minlength=len(centres))
        count = np.bincount(own, minlength=len(centres)) + np.bincount(there, minlength=len(centres))
        costs[ci] = np.where(count > 0, total / np.maximum(count, 1), np.inf)
    chosen = np.array(candidates)[np.argmin(costs, axis=0)]
    # textureless micro-images: the largest patch
    r = 0.35 * calib.diameter_px
    oy, ox = np.mgrid[-int(r) : int(r) + 1, -int(r) : int(r) + 1]
    disc = ox**2 + oy**2 <= r**2
    cx = np.clip(np.round(centres[:, 0]).astype(int)[:, None] + ox[disc][None], 0, gray.shape[1] - 1)
    cy = np.clip(np.round(centres[:, 1]).astype(int)[:, None] + oy[disc][None], 0, gray.shape[0] - 1)
    flat = gray[cy, cx].std(axis=1) < texture_threshold
    chosen[flat] = max(candidates)
    neighbours = _neighbours(lattice)
    stacked = np.concatenate([chosen[:, None], np.where(neighbours >= 0, chosen[np.maximum(neighbours, 0)], -1)], axis=1).astype(float)
    stacked[stacked < 0] = np.nan
    median = np.nanmedian(stacked, axis=1)
    return np.array(candidates)[np.argmin(np.abs(median[:, None] - np.array(candidates)[None]), axis=1)]  # back onto the candidates


def render(image: np.ndarray, calib: RaytrixCalibration, *, views: int = 3, view_step_px: float = 1.0, patch_range: tuple[int, int] | None = None, patch_step: float = 0.5, on_view=None) -> Rendering:
    """All-in-focus views of a focused plenoptic raw ``image`` (float [H, W] or [H, W, C]).

    Args:
        views: views per axis (odd); view ``(v, h)`` takes its patches displaced by
            ``((c - h)·step, (c - v)·step)`` px inside the micro-images, which orders the views
            like lfsynth's camera grid (``h`` to the right, ``v`` down).
        patch_range: smallest and largest patch size (px); default from the lens types' depth
            ranges (``D / max depth`` … ``D / min depth``, at most ``D / 2``).
        patch_step: spacing of the candidate patch sizes (px); the smallest sets the output scale.
    """
    from scipy.spatial import cKDTree

    img = np.asarray(image, np.float32)
    if img.ndim == 2:
        img = img[..., None]
    H, W, C = img.shape
    D = calib.diameter_px
    centres, lattice, types = calib.lenses(H, W)
    if len(centres) < 20:
        raise ValueError(f"only {len(centres)} micro-images of the calibration lie on the {W}x{H} raw: calibration and image do not match")
    p_min, p_max = patch_range or default_patch_range(calib)
    if not 2 <= p_min <= p_max:
        raise ValueError(f"no patch size fits: the lens types' depth ranges give {p_min}..{p_max} px for {D:g} px micro-lenses")
    candidates = [float(p) for p in np.arange(p_min, p_max + 1e-9, patch_step)]
    out_shape = (int(round(H * p_min / D)), int(round(W * p_min / D)))
    patch = choose_patch_sizes(img.mean(axis=2), calib, centres, lattice, candidates, p_min, out_shape)
    sampler = _Sampler(centres, D, p_min, (H, W), out_shape)
    levels = {P: _blur_level(P / p_min) for P in candidates}
    blurred = {sigma: _prefiltered(img if C > 1 else img[..., 0], sigma) for sigma in sorted(set(levels.values()))}
    prefiltered = {P: blurred[levels[P]] for P in candidates}
    # per lens type: its three lenses nearest each output pixel and their weights (the same for every view)
    per_type = [_type_weights(sampler, np.flatnonzero(types == t), lens_type, D / patch, p_min) for t, lens_type in enumerate(calib.types) if np.any(types == t)]
    n, c = views, (views - 1) / 2
    out = np.zeros((n, n, *out_shape, C), np.float32)
    shifts = []
    for v in range(n):
        for h in range(n):
            # a patch displaced by +o sees the aperture at -o; the output is flipped once more by
            # the main lens's inversion, so view h (camera to the right) takes -o
            offset = ((c - h) * view_step_px, (c - v) * view_step_px)
            images = [_type_image(sampler, lens, weight, patch, prefiltered, offset, out_shape, C) for lens, weight in per_type]
            merged, view_shifts = _merge_types(images, [weight.sum(axis=1).reshape(out_shape).astype(np.float32) for _, weight in per_type])
            out[v, h] = merged[::-1, ::-1]  # the main lens's image is inverted
            if (v, h) == (int(c), int(c)):
                shifts = view_shifts
            if on_view is not None:
                on_view(v, h)
    _, owner = cKDTree(sampler.positions).query(sampler.pixels, workers=-1)
    depth_map = (D / patch)[owner].reshape(out_shape)[::-1, ::-1].astype(np.float32)
    return Rendering(out, patch, centres, types, depth_map, shifts, p_min)


def default_patch_range(calib: RaytrixCalibration) -> tuple[int, int]:
    """Smallest and largest patch size (px) the lens types' depth ranges allow: ``D / max
    depth`` … ``D / min depth``, at least 2 and at most ``D / 2``."""
    D = calib.diameter_px
    lo = int(math.ceil(D / max(t.depth_max for t in calib.types)))
    hi = int(math.floor(D / min(t.depth_min for t in calib.types)))
    return max(lo, 2), min(hi, int(D // 2))


def _type_weights(sampler: "_Sampler", members: np.ndarray, lens_type: LensType, depth_of_lens: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """The three lenses of one type nearest each output pixel (int64 [N, 3]) and their weights
    (float64 [N, 3]): a Gaussian of the distance (0.6 lens spacings), ten times lower where the
    lens's chosen virtual depth lies outside the type's focal range."""
    from scipy.spatial import cKDTree

    dist, nearest = cKDTree(sampler.positions[members]).query(sampler.pixels, k=3, workers=-1)
    lens = members[nearest]
    in_range = (depth_of_lens[lens] >= lens_type.depth_min) & (depth_of_lens[lens] <= lens_type.depth_max)
    return lens, np.exp(-((dist / (0.6 * spacing)) ** 2)) * np.where(in_range, 1.0, 0.1)


def _type_image(sampler: "_Sampler", lens: np.ndarray, weight: np.ndarray, patch: np.ndarray, prefiltered: dict, offset, out_shape: tuple, channels: int) -> np.ndarray:
    """One lens type's image of a view (float32 [Y, X, C]): each output pixel the weighted mean
    of its three nearest lenses' patches, displaced by ``offset``."""
    acc = np.zeros((len(sampler.pixels), channels))
    for k in range(3):
        lk = lens[:, k]
        xy = sampler.raw_xy(lk, patch[lk], offset, sampler.pixels)
        values = np.zeros((len(lk), channels))
        for P in np.unique(patch[lk]):
            sel = patch[lk] == P
            values[sel] = _sample(prefiltered[P], xy[sel]).reshape(sel.sum(), channels)
        acc += weight[:, k, None] * values
    return (acc / np.maximum(weight.sum(axis=1), 1e-12)[:, None]).reshape(*out_shape, channels).astype(np.float32)


def _merge_types(images: list[np.ndarray], weights: list[np.ndarray]) -> tuple[np.ndarray, list[tuple[float, float]]]:
    """The lens types' images aligned to the first by normalised cross-correlation and merged by
    their weights: float32 [Y, X, C] and the (dx, dy) shift applied to each type."""
    import cv2

    Y, X, C = images[0].shape
    reference = images[0].mean(axis=2)
    merged = images[0] * weights[0][..., None]
    total = weights[0].copy()
    shifts = [(0.0, 0.0)]
    for image, weight in zip(images[1:], weights[1:]):
        dx, dy = ncc_shift(reference, image.mean(axis=2))
        M = np.float32([[1, 0, -dx], [0, 1, -dy]])
        image = cv2.warpAffine(image, M, (X, Y), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).reshape(Y, X, C)
        weight = cv2.warpAffine(weight, M, (X, Y), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        merged += image * weight[..., None]
        total += weight
        shifts.append((float(dx), float(dy)))
    return merged / np.maximum(total, 1e-12)[..., None], shifts


def read_raytrix_image(path: str | os.PathLike) -> np.ndarray:
    """float32 [H, W, C] in [0, 1] from an 8/16-bit (or float, taken as 0–1) grey or RGB PNG/TIFF
    raw (RGBA: the alpha is dropped). The header's size is checked against
    :data:`lfsynth.limits.MAX_PIXELS` before decoding (:func:`lfsynth.interop.images.read_image`).

    Raises:
        InputError: unreadable or too large, not 1, 3 or 4 channels, non-finite float values.
    """
    from lfsynth.interop.images import read_image

    path = os.fspath(path)
    image = read_image(path)
    if image.ndim == 2:
        image = image[..., None]
    if image.shape[2] == 4:
        image = image[..., :3]
    if image.shape[2] not in (1, 3):
        raise InputError(path, f"a raw image has 1 or 3 channels (or RGBA), got {image.shape[2]}")
    if np.issubdtype(image.dtype, np.integer):
        return image.astype(np.float32) / float(np.iinfo(image.dtype).max)
    image = image.astype(np.float32)
    if not np.isfinite(image).all():
        raise InputError(path, "the raw holds non-finite values (NaN or infinity)")
    return image


def ingest_raytrix(raw_path: str, calib_path: str, out: str, *, views: int = 3, view_step_px: float = 1.0, overwrite: bool = False, on_view=None) -> tuple[str, dict]:
    """Render all-in-focus views of a focused plenoptic raw into the lfsynth light field ``out``;
    returns (path, provenance). Besides the views: ``/capture/virtual_depth`` float32 [Y, X]
    (the focal-plane map: virtual depth of the lens each output pixel comes from) and
    ``/capture/lenses`` float64 [K, 4] (x, y, type, chosen patch size px)."""
    from lfsynth.camera import CameraGrid
    from lfsynth.color import srgb_from_linear
    from lfsynth.job import LightFieldJob

    job = LightFieldJob(out, inputs=[raw_path, calib_path], overwrite=overwrite, command="capture raytrix")
    with job.timed("read"):
        calib = read_calibration(calib_path)
        image = read_raytrix_image(raw_path)
    check_views(calib, views, view_step_px, calib_path)
    try:
        with job.timed("render"):
            result = render(image, calib, views=views, view_step_px=view_step_px, on_view=on_view)
    except ValueError as exc:
        raise InputError(raw_path, str(exc)) from None
    n, _, Y, X, C = result.views.shape
    # views are perspective shifts inside the micro-images; no metric calibration is implied
    camera = CameraGrid(grid=(n, n), resolution=(Y, X), baseline_m=(1e-3, 1e-3), focal_length_mm=50.0, sensor_size_mm=36.0, focus_distance_m=math.inf)
    sizes, counts = np.unique(result.patch_size, return_counts=True)
    provenance = {"format": "raytrix", "source": os.path.abspath(raw_path), "calibration_file": os.path.abspath(calib_path), "calibration": calib.to_dict(),
                  "views": {"patch_offsets_px": [((n - 1) / 2 - i) * view_step_px for i in range(n)]}, "p_min": result.p_min,
                  "patch_sizes": {f"{s:g}": int(k) for s, k in zip(sizes, counts)}, "type_shifts_px": result.shifts, "camera": "nominal (not a metric calibration)"}
    job.provenance.update(provenance)
    with job.writer(camera, source="raytrix", scene=os.path.splitext(os.path.basename(raw_path))[0], category="capture", channels=3, linear_dtype=np.float16) as writer:
        for v, h in writer.pending():
            view = result.views[v, h]
            view = np.repeat(view, 3, axis=2) if C == 1 else view
            writer.write_view(v, h, srgb_from_linear(view), linear=view)
        writer.write_extra("capture/virtual_depth", result.virtual_depth_map)
        writer.write_extra("capture/lenses", np.column_stack([result.centres, result.types, result.patch_size]))
    return job.out, provenance


def check_views(calib: RaytrixCalibration, views: int, view_step_px: float, where: str = "--views") -> None:
    """InputError unless ``views`` per axis (odd) displaced by ``view_step_px`` keep every patch
    inside its micro-image: the outermost displacement ``(views - 1)/2 · step`` must stay below
    half the micro-lens diameter."""
    if not (isinstance(views, (int, np.integer)) and views >= 1 and views % 2 == 1):
        raise InputError("--views", f"{views}: expected an odd number of views per axis")
    if not (math.isfinite(view_step_px) and view_step_px > 0):
        raise InputError("--view-step-px", f"{view_step_px}: expected a positive number of micro-image pixels")
    reach = (views - 1) / 2 * view_step_px
    if reach >= calib.diameter_px / 2 - 1:
        most = 2 * int(math.floor((calib.diameter_px / 2 - 1 - 1e-9) / view_step_px)) + 1
        raise InputError("--views", f"{views} views of {view_step_px:g} px steps reach {reach:g} px from the micro-image centre, beyond its radius "
                                    f"({calib.diameter_px / 2:g} px): at most {max(most, 1)} views per axis fit")
