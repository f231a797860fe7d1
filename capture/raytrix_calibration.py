"""Raytrix ``RayCalibData`` calibration files: the micro-lens layout of a focused plenoptic camera.

The file (XML) holds ``diameter`` (micro-lens pitch, px), ``rotation`` (rad), ``offset`` (the
centre of lens (0, 0) from the image centre, px), ``lens_base_x`` / ``lens_base_y`` (lattice
bases in units of the diameter), ``lens_border`` (px at the rim of every micro-image that hold
no usable image), a ``distortion`` block and one ``lens_type`` per micro-lens type with its
lattice ``offset`` and ``depth_range`` (min, max virtual depth).

**The file's frame has y pointing up** from the image centre, as Raytrix writes it and as the
independent readers of these files take it (docs/plenoptic.md gives the evidence: on a real
R42 raw, the lens grid with the offset's y up puts its cells on the visible micro-images, and
the one with y down puts lens centres on their borders). Offset, bases and rotation are
converted on reading into lfsynth's image frame — x right, **y down**, pixel centres at
integers, the image centre at ``((W - 1)/2, (H - 1)/2)`` — and back on writing;
:class:`RaytrixCalibration` always holds the image frame.

Lens ``(a, b)`` sits at ``centre + offset + R(rotation)·D·(a·base_x + b·base_y)``. The bases
are a hexagonal pair, 60° apart in either sense (real files use both): the six neighbours of a
lens are then ``(±1, 0), (0, ±1), ±(1, -1)`` either way, and with three types lens ``(a, b)``
has the type ``t`` with ``(a - b) - (a_t - b_t) ≡ 0 (mod 3)``, so each lens's neighbours are of
the other two types.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from lfsynth.capture.lattice import lattice_points
from lfsynth.core import limits
from lfsynth.core.errors import InputError

#: Largest calibration XML read (bytes): a real one is a few kB.
MAX_XML_BYTES = 16 * 2**20
#: Most micro-lens types (Raytrix cameras have one or three).
MAX_LENS_TYPES = 3
#: Distortion functions read: the identity (real R42 files carry ``constant`` with no parameters).
IDENTITY_DISTORTIONS = ("constant", "none", "")


@dataclass(frozen=True)
class LensType:
    offset: tuple  # lattice (a, b) of one lens of this type
    depth_min: float
    depth_max: float


@dataclass(frozen=True)
class RaytrixCalibration:
    """Micro-lens layout of a focused plenoptic camera, in the image frame (y down; see the
    module docstring).

    Attributes:
        diameter_px: micro-lens pitch (px).
        rotation_rad: rotation of the lattice (rad, clockwise on the image as y points down).
        offset_xy: centre of lens (0, 0) from the image centre (px, x right, y down).
        base_x, base_y: lattice bases in units of the diameter (image frame).
        types: one :class:`LensType` per micro-lens type.
        lens_border_px: px at the rim of each micro-image that hold no usable image (>= 0).
    """

    diameter_px: float
    rotation_rad: float
    offset_xy: tuple
    base_x: tuple
    base_y: tuple
    types: tuple
    lens_border_px: float = 0.0

    def to_dict(self) -> dict:
        return {
            "diameter_px": self.diameter_px,
            "rotation_rad": self.rotation_rad,
            "offset_xy": list(self.offset_xy),
            "base_x": list(self.base_x),
            "base_y": list(self.base_y),
            "lens_border_px": self.lens_border_px,
            "types": [
                {"offset": list(t.offset), "depth_range": [t.depth_min, t.depth_max]}
                for t in self.types
            ],
            "frame": "image (y down)",
        }

    def basis(self) -> np.ndarray:
        """float64 [2, 2] whose columns are the sensor vectors (px) of one step in a and in b."""
        c, s = math.cos(self.rotation_rad), math.sin(self.rotation_rad)
        return np.array([[c, -s], [s, c]]) @ (
            self.diameter_px * np.array([self.base_x, self.base_y]).T
        )

    def origin(self, height: int, width: int) -> np.ndarray:
        """float64 [2] centre (x, y) of lens (0, 0) on a ``height × width`` image."""
        return np.array([(width - 1) / 2.0, (height - 1) / 2.0]) + np.asarray(
            self.offset_xy, np.float64
        )

    def with_lattice(
        self, origin_xy, basis: np.ndarray, height: int, width: int, types: tuple | None = None
    ) -> RaytrixCalibration:
        """The same camera with another lattice: lens (0, 0) at ``origin_xy`` (px) and bases
        ``basis`` (columns, px), e.g. refined from the raw (:mod:`lfsynth.capture.ring_fold`)."""
        basis = np.asarray(basis, np.float64)
        diameter = float(np.linalg.norm(basis[:, 0]))
        offset = np.asarray(origin_xy, np.float64) - [(width - 1) / 2.0, (height - 1) / 2.0]
        return RaytrixCalibration(
            diameter,
            0.0,
            (float(offset[0]), float(offset[1])),
            tuple(float(v) for v in basis[:, 0] / diameter),
            tuple(float(v) for v in basis[:, 1] / diameter),
            self.types if types is None else types,
            self.lens_border_px,
        )

    def lenses(
        self, height: int, width: int, margin: float = 0.5
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Lenses whose micro-image lies on the ``height × width`` image (``margin`` diameters
        inside): float64 [K, 2] centres (x, y), int64 [K, 2] lattice (a, b), int64 [K] type."""
        centres, lattice = lattice_points(
            self.origin(height, width), self.basis(), height, width, margin * self.diameter_px
        )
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


def _xml_number(node, path: str, xml_path: str, field: str) -> float:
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


def _xml_integer(node, path: str, xml_path: str, field: str) -> int:
    """The integer in element ``path`` below ``node`` (an integer-valued number)."""
    value = _xml_number(node, path, xml_path, field)
    if not value.is_integer():
        raise InputError(xml_path, f"<{field}> is {value:g} (an integer lattice index expected)")
    return int(value)


def _parse_xml(path: str) -> ET.Element:
    """The root element of an XML file of at most :data:`MAX_XML_BYTES`, nested at most
    :data:`lfsynth.core.limits.MAX_NESTING` levels (checked while parsing). Entities declared in the
    file are expanded by expat within its amplification limits; external entities never are."""
    data = limits.read_bounded(path, MAX_XML_BYTES, "calibration file")
    parser = ET.XMLPullParser(events=("start", "end"))
    root, depth = None, 0
    try:
        for offset in range(0, max(len(data), 1), 2**16):
            parser.feed(data[offset : offset + 2**16])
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
    """Read a Raytrix ``RayCalibData`` XML into the image frame (see the module docstring).

    Raises:
        InputError: missing or too large a file, not XML, a required field missing, not a
            finite number (or not an integer lattice offset), depth ranges not ``0 < min < max``,
            lens bases that are not a hexagonal pair, a negative lens border, a distortion other
            than the identity.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputError(path, "calibration file not found")
    root = _parse_xml(path)
    diameter = _xml_number(root, "diameter", path, "diameter")
    rotation = -_xml_number(root, "rotation", path, "rotation")  # y up in the file, y down here
    offset = _xml_pair(root, "offset", path)
    base_x = _xml_pair(root, "lens_base_x", path)
    base_y = _xml_pair(root, "lens_base_y", path)
    border = (
        _xml_number(root, "lens_border", path, "lens_border")
        if root.find("lens_border") is not None
        else 0.0
    )
    _check_distortion(root, path)
    nodes = root.findall("lens_type")
    if not nodes:
        raise InputError(path, "calibration lacks <lens_type> entries")
    if len(nodes) > MAX_LENS_TYPES:
        raise InputError(
            path,
            f"calibration has {len(nodes)} <lens_type> entries (1 to {MAX_LENS_TYPES} expected)",
        )
    _check_diameter(diameter, border, path)
    types = tuple(_lens_type(node, diameter, path) for node in nodes)
    _check_bases(base_x, base_y, diameter, path)
    return RaytrixCalibration(diameter, rotation, offset, base_x, base_y, types, border)


def _xml_pair(root: ET.Element, name: str, path: str) -> tuple[float, float]:
    """The (x, y) of element ``name`` in the image frame (the file's y points up)."""
    return (
        _xml_number(root, f"{name}/x", path, f"{name}/x"),
        -_xml_number(root, f"{name}/y", path, f"{name}/y"),
    )


def _check_diameter(diameter: float, border: float, path: str) -> None:
    """InputError unless the micro-lens pitch is above 2 px, one micro-image within the pixel
    limit, and the lens border leaves some of it."""
    if diameter <= 2:
        raise InputError(path, f"<diameter> {diameter} px is too small")
    if diameter > math.sqrt(limits.MAX_PIXELS):
        raise InputError(
            path,
            f"<diameter> {diameter:g} px is too large (one micro-image would exceed the pixel "
            f"limit of {limits.MAX_PIXELS / 1e6:.0f} MP)",
        )
    if not 0 <= border < diameter / 2 - 1:
        raise InputError(
            path,
            f"<lens_border> {border:g} px leaves nothing of a {diameter:g} px micro-image "
            "(0 <= border < diameter/2 - 1 expected)",
        )


def _check_bases(base_x: tuple, base_y: tuple, diameter: float, path: str) -> None:
    """InputError unless the lens bases are a hexagonal pair (equal length, 60° apart in either
    sense: the type rule and the six neighbour steps hold for both) at least 2 px long."""
    # bases of 1e200 overflow to inf: refused as not hexagonal below
    with np.errstate(over="ignore"):
        determinant = np.linalg.det(np.array([base_x, base_y]))
    if abs(determinant) < 1e-6:
        raise InputError(path, "<lens_base_x> and <lens_base_y> are parallel")
    spacing = diameter * min(math.hypot(*base_x), math.hypot(*base_y))
    if spacing < 2:
        raise InputError(
            path,
            f"lens bases of {spacing:.3g} px are too short (micro-lenses at least 2 px apart "
            "expected)",
        )
    angle = math.degrees(
        math.atan2(
            base_x[0] * base_y[1] - base_x[1] * base_y[0],
            base_x[0] * base_y[0] + base_x[1] * base_y[1],
        )
    )
    if abs(abs(angle) - 60.0) > 1.0 or abs(
        math.hypot(*base_x) - math.hypot(*base_y)
    ) > 0.01 * math.hypot(*base_x):
        raise InputError(
            path,
            "lens bases must be a hexagonal pair (equal length, 60° apart); they are "
            f"{angle:.1f}° apart",
        )


def _check_distortion(root: ET.Element, path: str) -> None:
    """Refuse any ``<distortion>`` block (every one of them, however many the file has) other
    than the identity: lfsynth does not know the parameterisation of Raytrix's other distortion
    functions."""
    for number, node in enumerate(root.findall("distortion"), 1):
        where = "<distortion>" if number == 1 else f"<distortion> block {number}"
        functions = [(f.text or "").strip() for f in node.findall("function")] or [""]
        count = 0
        for parameter in node.findall("parameter"):
            try:
                count += int(float(parameter.get("count", "0")))
            except (ValueError, OverflowError):
                raise InputError(
                    path, f"{where}: parameter count is not a number: {parameter.get('count')!r}"
                ) from None
        for function in functions:
            if function.lower() not in IDENTITY_DISTORTIONS or count != 0:
                shown = function if len(function) <= 40 else function[:37] + "..."
                raise InputError(
                    path,
                    f"{where} function {shown!r} with {count} parameter(s) is not supported "
                    "(lfsynth reads the identity: 'constant' with no parameters)",
                )


def _lens_type(node: ET.Element, diameter: float, path: str) -> LensType:
    """One ``<lens_type>``: integer lattice offset, virtual depth range ``0 < min < max`` (with
    ``diameter / min`` finite: the largest patch size)."""
    offset = (
        _xml_integer(node, "offset/x", path, "lens_type/offset/x"),
        _xml_integer(node, "offset/y", path, "lens_type/offset/y"),
    )
    low = _xml_number(node, "depth_range/min", path, "lens_type/depth_range/min")
    high = _xml_number(node, "depth_range/max", path, "lens_type/depth_range/max")
    if not (0 < low < high) or not math.isfinite(diameter / low):
        raise InputError(
            path,
            f"<lens_type/depth_range> is {low:g}..{high:g} (virtual depths 0 < min < max expected)",
        )
    return LensType(offset, low, high)


def write_calibration(path: str | os.PathLike, calib: RaytrixCalibration) -> str:
    """Write ``calib`` as a ``RayCalibData`` XML in the file's frame (y up), with the identity
    distortion block real files carry."""
    root = ET.Element("RayCalibData", version="1.0")

    def pair(parent, name, xy, units=None):
        node = ET.SubElement(parent, name, **({"units": units} if units else {}))
        ET.SubElement(node, "x").text = repr(float(xy[0]))
        ET.SubElement(node, "y").text = repr(float(xy[1]))

    def flip(xy):
        return (xy[0], -xy[1]) if xy[1] != 0 else (xy[0], 0.0)

    pair(root, "offset", flip(calib.offset_xy), "pix")
    ET.SubElement(root, "diameter", units="pix").text = repr(calib.diameter_px)
    ET.SubElement(root, "rotation", units="rad").text = repr(
        -calib.rotation_rad if calib.rotation_rad else 0.0
    )
    ET.SubElement(root, "lens_border", units="pix").text = repr(float(calib.lens_border_px))
    pair(root, "lens_base_x", flip(calib.base_x), "lens")
    pair(root, "lens_base_y", flip(calib.base_y), "lens")
    distortion = ET.SubElement(root, "distortion", type="radial")
    ET.SubElement(distortion, "function").text = "constant"
    ET.SubElement(distortion, "parameter", count="0").text = "0"
    for i, t in enumerate(calib.types):
        node = ET.SubElement(root, "lens_type", id=str(i))
        pair(node, "offset", t.offset, "lens")
        rng = ET.SubElement(node, "depth_range", units="virtual_depth")
        ET.SubElement(rng, "min").text = repr(t.depth_min)
        ET.SubElement(rng, "max").text = repr(t.depth_max)
    ET.indent(root)
    path = os.fspath(path)
    ET.ElementTree(root).write(path, encoding="utf-8", xml_declaration=True)
    return path
