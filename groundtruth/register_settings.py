"""Settings of :func:`.register.register` (the CLI flags of ``lfsynth groundtruth register``),
one frozen dataclass per stage of the job.

``RegisterSettings(units="mm", pose=PoseSettings(method="opencv"), truth=TruthSettings(
coverage="center"))`` is the form to use. The flat keywords of lfsynth 0.1
(``RegisterSettings(method="opencv", coverage="center")``) still work for one release, with a
:class:`DeprecationWarning`; :meth:`RegisterSettings.from_flat` builds the same settings from
them without one (a command line's flags are flat), and every old flat name still reads as an
attribute (``settings.coverage``).
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass, field
from enum import StrEnum

from lfsynth.groundtruth.scan_truth import BAND_PX, MAX_INCIDENCE_DEG
from lfsynth.groundtruth.stations import Gates


class RefineMode(StrEnum):
    """Refinement of the pose after the picks (and automatic correspondences)."""

    NONE = "none"
    PHOTOMETRIC = "photometric"


class TruthViews(StrEnum):
    """Which views get the registered ground truth."""

    ALL = "all"
    CENTER = "center"


def refine_mode(value: str) -> RefineMode:
    """``value`` as a :class:`RefineMode` (ValueError when it is none)."""
    if value not in tuple(RefineMode):
        raise ValueError(f"unknown refinement {value!r} (none, photometric)")
    return RefineMode(value)


def coverage(value: str) -> TruthViews:
    """``value`` as a :class:`TruthViews` (ValueError when it is none)."""
    if value not in tuple(TruthViews):
        raise ValueError(f"coverage must be 'all' or 'center', got {value!r}")
    return TruthViews(value)


@dataclass(frozen=True)
class PoseSettings:
    """The pose from the picks (:func:`.pose.estimate_pose`).

    Attributes:
        method: pose estimator, ``pycolmap`` or ``opencv`` (a :class:`.pose.PoseMethod`).
        max_error_px: RANSAC inlier threshold of the pose (px).
    """

    method: str = "pycolmap"
    max_error_px: float = 4.0


@dataclass(frozen=True)
class StationSettings:
    """Placing further opaque scans onto the first (:mod:`.stations`).

    Attributes:
        align: place them; False: take them as they are.
        min_overlap: least fraction of a placed scan's points that must overlap the scans
            placed before it (:class:`.stations.Gates`).
    """

    align: bool = True
    min_overlap: float = Gates.min_fitness


@dataclass(frozen=True)
class CloudSettings:
    """Point clouds before meshing (and before station registration: ``outliers``).

    Attributes:
        outliers: outlier removal, ``statistical``, ``radius``, ``density`` or ``none`` (a
            :class:`.scans.OutlierMethod`).
        crop: crop point clouds to what the views see (:mod:`.crop`).
        thin: average point clouds on voxels of half the centre view's pixel footprint at
            their depth (:func:`.scans.thinned`).
    """

    outliers: str = "statistical"
    crop: bool = True
    thin: bool = True


@dataclass(frozen=True)
class MeshSettings:
    """Meshing (:mod:`.meshing`).

    Attributes:
        poisson_depth: octree depth of Poisson meshing (None: from the point spacing).
        poisson_threads: threads of the Poisson solve (None: every core for more than a
            million points, else one; one gives the same bits on every run:
            :func:`.meshing._poisson`).
        max_hole_m: holes of mesh scans up to this size (m) are closed by marked triangles
            (None: a tenth of the scan's extent).
    """

    poisson_depth: int | None = None
    poisson_threads: int | None = None
    max_hole_m: float | None = None


@dataclass(frozen=True)
class RefineSettings:
    """Refinement of the pose (:func:`.register.refine_pose`).

    Attributes:
        auto: add automatic correspondences (rendered scan ↔ centre view) and re-estimate.
        mode: ``none`` or ``photometric`` (a :class:`RefineMode`).
    """

    auto: bool = False
    mode: str = "none"


@dataclass(frozen=True)
class TruthSettings:
    """The ground truth of the views (:mod:`.scan_truth`).

    Attributes:
        band_px, max_incidence_deg: validity mask (see :mod:`.scan_truth`).
        intrinsics_std: 1-sigma (fx, fy, cx, cy) px; None: from the light field's calibration
            (``/meta/provenance`` of a gantry capture), else zero.
        surface_sigma_m: scan noise along the normal (m); None: measured on the scans.
        coverage: ``all`` views or ``center`` only (a :class:`TruthViews`).
    """

    band_px: int = BAND_PX
    max_incidence_deg: float = MAX_INCIDENCE_DEG
    intrinsics_std: tuple | None = None
    surface_sigma_m: float | None = None
    coverage: str = "all"


#: The flat settings of lfsynth 0.1 -> (stage, field), in their order (that of the report's
#: ``settings``); ``units`` is a field of :class:`RegisterSettings` itself.
FLAT_NAMES = {
    "method": ("pose", "method"),
    "max_error_px": ("pose", "max_error_px"),
    "auto": ("refinement", "auto"),
    "refine": ("refinement", "mode"),
    "outliers": ("clouds", "outliers"),
    "align": ("stations", "align"),
    "min_overlap": ("stations", "min_overlap"),
    "crop": ("clouds", "crop"),
    "thin": ("clouds", "thin"),
    "poisson_depth": ("meshing", "poisson_depth"),
    "poisson_threads": ("meshing", "poisson_threads"),
    "max_hole_m": ("meshing", "max_hole_m"),
    "band_px": ("truth", "band_px"),
    "max_incidence_deg": ("truth", "max_incidence_deg"),
    "intrinsics_std": ("truth", "intrinsics_std"),
    "surface_sigma_m": ("truth", "surface_sigma_m"),
    "coverage": ("truth", "coverage"),
    "units": (None, "units"),
}
_STAGES = {
    "pose": PoseSettings,
    "stations": StationSettings,
    "clouds": CloudSettings,
    "meshing": MeshSettings,
    "refinement": RefineSettings,
    "truth": TruthSettings,
}


@dataclass(frozen=True, init=False)
class RegisterSettings:
    """Settings of :func:`.register.register`, per stage of the job.

    Attributes:
        units: what the scans' coordinates are in (``m``, ``mm``, ``cm``, ``in``: a
            :class:`.scan_formats.Units`).
        pose: :class:`PoseSettings`.
        stations: :class:`StationSettings`.
        clouds: :class:`CloudSettings`.
        meshing: :class:`MeshSettings`.
        refinement: :class:`RefineSettings`.
        truth: :class:`TruthSettings`.
    """

    units: str = "m"
    pose: PoseSettings = field(default_factory=PoseSettings)
    stations: StationSettings = field(default_factory=StationSettings)
    clouds: CloudSettings = field(default_factory=CloudSettings)
    meshing: MeshSettings = field(default_factory=MeshSettings)
    refinement: RefineSettings = field(default_factory=RefineSettings)
    truth: TruthSettings = field(default_factory=TruthSettings)

    def __init__(
        self,
        *old_positional,
        units: str = "m",
        pose: PoseSettings | None = None,
        stations: StationSettings | None = None,
        clouds: CloudSettings | None = None,
        meshing: MeshSettings | None = None,
        refinement: RefineSettings | None = None,
        truth: TruthSettings | None = None,
        **flat,
    ):
        """The stages as given (their defaults where None), by keyword; ``flat`` (and
        ``old_positional``, in lfsynth 0.1's field order): the deprecated flat settings of
        lfsynth 0.1 (:data:`FLAT_NAMES`), applied over them."""
        if len(old_positional) > len(FLAT_NAMES):
            raise TypeError(
                f"RegisterSettings takes at most {len(FLAT_NAMES)} positional arguments "
                f"(lfsynth 0.1's flat fields), got {len(old_positional)}"
            )
        for name, value in zip(FLAT_NAMES, old_positional):
            if name in flat or (name == "units" and units != "m"):
                raise TypeError(f"RegisterSettings got multiple values for argument {name!r}")
            if name == "units":
                units = value
            else:
                flat[name] = value
        unknown = [name for name in flat if name not in FLAT_NAMES or name == "units"]
        if unknown:
            raise TypeError(
                f"RegisterSettings.__init__() got an unexpected keyword argument {unknown[0]!r}"
            )
        if flat or old_positional:
            warnings.warn(
                "RegisterSettings(flat keywords) is deprecated: pass per-stage settings "
                "(pose=PoseSettings(...), ...) or use RegisterSettings.from_flat",
                DeprecationWarning,
                stacklevel=2,
            )
        given = {
            "pose": pose,
            "stations": stations,
            "clouds": clouds,
            "meshing": meshing,
            "refinement": refinement,
            "truth": truth,
        }
        for name, kind in _STAGES.items():
            if given[name] is not None and not isinstance(given[name], kind):
                raise TypeError(
                    f"RegisterSettings: {name} must be a {kind.__name__}, got {given[name]!r}"
                )
        stages = {name: given[name] or kind() for name, kind in _STAGES.items()}
        for name, value in flat.items():
            stage, attribute = FLAT_NAMES[name]
            stages[stage] = dataclasses.replace(stages[stage], **{attribute: value})
        object.__setattr__(self, "units", units)
        for name, value in stages.items():
            object.__setattr__(self, name, value)

    @classmethod
    def from_flat(cls, **flat) -> RegisterSettings:
        """The settings of the flat keywords of lfsynth 0.1 (:data:`FLAT_NAMES`: the CLI's
        flags), without a warning."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            return cls(**flat)

    def flat(self) -> dict:
        """``{flat name: value}`` in the order of :data:`FLAT_NAMES` (tuples as lists): the
        ``settings`` of the job's report and fingerprint."""
        values = {name: getattr(self, name) for name in FLAT_NAMES}
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in values.items()}


def _flat_property(stage: str, attribute: str) -> property:
    return property(
        lambda self: getattr(getattr(self, stage), attribute),
        doc=f"``{stage}.{attribute}`` (the flat name of lfsynth 0.1).",
    )


for _name, (_stage, _attribute) in FLAT_NAMES.items():
    if _stage is not None:
        setattr(RegisterSettings, _name, _flat_property(_stage, _attribute))
