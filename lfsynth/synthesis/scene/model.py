"""The renderer-neutral scene: named objects (shape + material + pose + label), lights, camera
grid."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from lfsynth.core import schema
from lfsynth.core.camera import CameraGrid
from lfsynth.core.mesh import TriMesh
from lfsynth.core.raycast import Surface
from lfsynth.synthesis.scene.lights import ConstantEnvironment, ImageEnvironment
from lfsynth.synthesis.scene.lights import describe as describe_light
from lfsynth.synthesis.scene.materials import Emitter, Glass, _Material, optics_of
from lfsynth.synthesis.scene.shapes import Shape, rectangle


@dataclass(eq=False)
class SceneObject:
    """One object: ``shape`` (object frame) placed by ``world_from_object``, with a stable ``label``
    (>= 1)."""

    name: str
    shape: Shape
    material: _Material
    world_from_object: np.ndarray
    label: int

    @cached_property
    def mesh(self) -> TriMesh:
        """The object's triangles in world coordinates (what renderers and the ray caster use)."""
        return self.shape.mesh.transformed(self.world_from_object)

    def describe(self) -> dict:
        return {
            "name": self.name,
            "label": self.label,
            "shape": self.shape.describe(),
            "material": self.material.describe(),
            "world_from_object": np.asarray(self.world_from_object).tolist(),
        }


@dataclass(eq=False)
class Scene:
    """A scene: objects, lights and the default camera grid its script proposes.

    Labels are stable integers: explicit, or the next free one in the order objects are added
    (0 means "no surface"). Object names are unique.
    """

    name: str
    camera: CameraGrid = field(default_factory=CameraGrid)
    category: str = ""
    description: str = ""
    objects: list[SceneObject] = field(default_factory=list)
    lights: list = field(default_factory=list)
    params: dict = field(default_factory=dict)
    #: Gaussian sensor noise added to every rendered view: one standard deviation (linear
    #: radiance units) per horizontal image band, top to bottom; () = none. Independent per view
    #: (seeded by the view seed), so it is not photo-consistent, like real sensor noise.
    sensor_noise: tuple[float, ...] = ()
    #: The scene script this scene was built from (set by ``build_scene``); with :attr:`params`
    #: it lets workers rebuild the scene instead of receiving it pickled.
    script: str = ""
    #: A user .blend file this scene stands for (the Blender backend renders that file itself).
    blend_file: str = ""
    #: The HCI benchmark's stratified scene this one is an analogue of, whose metrics apply
    #: (``""``, ``"backgammon"``, ``"dots"``, ``"pyramids"``, ``"stripes"``; lfsynth.core.regions).
    stratified: str = ""
    #: Region masks from the objects (lfsynth.synthesis.scene_regions): mask stem (e.g.
    #: ``"mask_boxes"``) -> list of ``[name pattern (fnmatch), value]`` or ``[pattern, value,
    #: [near pattern, radius px]]`` (only pixels within ``radius`` low-resolution px of objects
    #: matching ``near``; a negative radius: only those farther than ``-radius``).
    region_masks: dict = field(default_factory=dict)

    def add(
        self,
        name: str,
        shape: Shape,
        material: _Material,
        world_from_object=None,
        label: int | None = None,
    ) -> SceneObject:
        """Add an object and return it; raises ValueError for a duplicate name or label."""
        if not isinstance(shape, Shape):
            raise TypeError(
                f"object {name!r}: shape must be a Shape (see lfsynth.synthesis.scene.shapes), got "
                f"{type(shape).__name__}"
            )
        if not isinstance(material, _Material):
            raise TypeError(
                f"object {name!r}: material must be a material of "
                f"lfsynth.synthesis.scene.materials, got {type(material).__name__}"
            )
        if any(o.name == name for o in self.objects):
            raise ValueError(f"object name {name!r} used twice")
        used = {o.label for o in self.objects}
        if label is None:
            label = max(used, default=0) + 1
        if not 1 <= int(label) <= np.iinfo(np.uint16).max or int(label) in used:
            raise ValueError(f"object {name!r}: label {label} is out of 1..65535 or already used")
        pose = (
            np.eye(4)
            if world_from_object is None
            else np.asarray(world_from_object, dtype=np.float64)
        )
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise ValueError(f"object {name!r}: world_from_object must be a finite 4x4 matrix")
        if isinstance(material, Glass):
            open_edges = shape.mesh.open_edges()
            if open_edges:
                raise ValueError(
                    f"object {name!r}: thick Glass needs a closed mesh (light must leave it "
                    f"again), but {shape.kind} has {open_edges} open edge(s); use ThinGlass for a "
                    "single sheet"
                )
        obj = SceneObject(name, shape, material, pose, int(label))
        self.objects.append(obj)
        return obj

    def add_area_light(
        self,
        name: str,
        radiance=(10.0, 10.0, 10.0),
        width: float = 1.0,
        height: float = 1.0,
        world_from_object=None,
    ) -> SceneObject:
        """An emitting rectangle (emits towards its +z side) as an ordinary, labelled object."""
        return self.add(name, rectangle(width, height), Emitter(radiance), world_from_object)

    def add_light(self, light) -> None:
        """Add a light without geometry (point, directional, environment)."""
        self.lights.append(light)

    def set_environment(self, environment) -> None:
        """Replace the scene's environment lights (constant or image) by ``environment``; point,
        directional and area lights stay."""
        self.lights = [
            light
            for light in self.lights
            if not isinstance(light, (ConstantEnvironment, ImageEnvironment))
        ]
        self.lights.append(environment)

    def object(self, name: str) -> SceneObject:
        for o in self.objects:
            if o.name == name:
                return o
        raise KeyError(name)

    def add_sensor_noise(self, linear: np.ndarray, seed: int) -> np.ndarray:
        """``linear`` float [Y, X, 3] with :attr:`sensor_noise` added (a copy; unchanged when
        none)."""
        if not any(self.sensor_noise):
            return linear
        rows = np.arange(linear.shape[0]) * len(self.sensor_noise) // linear.shape[0]
        sigma = np.asarray(self.sensor_noise, dtype=np.float32)[rows][:, None, None]
        rng = np.random.default_rng(seed)
        return (linear + sigma * rng.standard_normal(linear.shape, dtype=np.float32)).astype(
            linear.dtype
        )

    @property
    def label_names(self) -> dict[int, str]:
        return {o.label: o.name for o in self.objects}

    @property
    def material_classes(self) -> tuple[str, ...]:
        return schema.MATERIAL_CLASSES

    def surfaces(self) -> list[Surface]:
        """The objects as the ray caster's surfaces (world frame), each with its optics."""
        return [
            Surface(o.mesh, o.label, o.material.material_class, o.name, *optics_of(o.material))
            for o in self.objects
        ]

    def describe(self) -> dict:
        """The JSON scene description stored in ``/meta/scene``."""
        return {
            "name": self.name,
            "category": self.category,
            "description": self.description,
            "params": self.params,
            "objects": [o.describe() for o in self.objects],
            "lights": [describe_light(light) for light in self.lights],
            "triangles": int(sum(len(o.shape.mesh.faces) for o in self.objects)),
            "sensor_noise": [float(x) for x in self.sensor_noise],
            **(
                {"stratified": self.stratified, "region_masks": self.region_masks}
                if self.stratified or self.region_masks
                else {}
            ),
        }
