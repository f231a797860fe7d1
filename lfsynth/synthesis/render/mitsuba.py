"""The Mitsuba 3 backend: the neutral scene as a Mitsuba scene, one perspective sensor per view.

Variant (:mod:`lfsynth.synthesis.render.mitsuba_variants`): ``llvm_ad_rgb`` with
``DRJIT_LIBLLVM_PATH`` pointed at libLLVM 19 when present (older Debian LLVMs crash Dr.Jit 1.5),
else ``scalar_rgb`` with a warning. Views keep parallel axes:
each sensor sits at its grid position with the centre camera's orientation, and the
principal-point offset of :meth:`CameraGrid.mitsuba_principal_point_offset` shifts its sensor.
Images are filtered with a one-pixel box, so every sample lands in the pixel it was taken in.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from lfsynth.core.camera import CameraGrid
from lfsynth.synthesis.render import mitsuba_glossy, mitsuba_guides, mitsuba_mirror, mitsuba_pixels
from lfsynth.synthesis.render.backends import Capabilities, register_backend
from lfsynth.synthesis.render.devices import Device, resolve_device
from lfsynth.synthesis.render.mitsuba_variants import GPU_VARIANT, select_variant
from lfsynth.synthesis.render.sampling import square_passes
from lfsynth.synthesis.scene import lights as lt
from lfsynth.synthesis.scene import materials as m
from lfsynth.synthesis.scene.model import Scene
from lfsynth.synthesis.scene.textures import Texture


# ----- scene conversion ---------------------------------------------------------------------------
def _spectrum(value) -> dict:
    """A Mitsuba texture/spectrum dict for an RGB triple or a :class:`Texture`."""
    import mitsuba as mi

    if isinstance(value, Texture):
        return {
            "type": "bitmap",
            "bitmap": mi.Bitmap(value.data),
            "raw": True,
            "filter_type": "bilinear",
            "wrap_mode": "repeat",
        }
    return {"type": "rgb", "value": [float(c) for c in value]}


@functools.singledispatch
def bsdf_dict(material) -> dict:
    """The Mitsuba BSDF of a neutral material (opaque ones two-sided); one function per class."""
    raise TypeError(f"no Mitsuba BSDF for material {type(material).__name__}")


@bsdf_dict.register
def _(material: m.Diffuse) -> dict:
    return {
        "type": "twosided",
        "bsdf": {"type": "diffuse", "reflectance": _spectrum(material.color)},
    }


@bsdf_dict.register
def _(material: m.Glossy) -> dict:
    """(1 - F) diffuse + F GGX reflection, F the view-dependent Fresnel of ``ior``: the model
    Cycles renders too (:mod:`lfsynth.synthesis.render.mitsuba_glossy`)."""
    import mitsuba as mi

    mitsuba_glossy.install_plugin()
    if material.roughness == 0:
        specular = {"type": "conductor", "material": "none"}
    else:
        specular = {
            "type": "roughconductor",
            "material": "none",
            "distribution": "ggx",
            "alpha": material.roughness,
        }
    diffuse = {"type": "diffuse", "reflectance": _spectrum(material.color)}
    inner = {
        "type": "lfsynth_glossy",
        "ior": material.ior,
        "diffuse": mi.load_dict(diffuse),
        "specular": mi.load_dict(specular),
    }
    return {"type": "twosided", "bsdf": inner}


@bsdf_dict.register
def _(material: m.Mirror) -> dict:
    mirror = {"type": "conductor", "material": "none"}
    if material.alpha >= 1.0:
        return {"type": "twosided", "bsdf": mirror}
    # base + alpha * reflection (blendbsdf loses energy mixing delta and diffuse lobes)
    mitsuba_mirror.install_plugin()
    import mitsuba as mi

    return {
        "type": "lfsynth_mirror",
        "alpha": material.alpha,
        "base": mi.load_dict(_spectrum(material.base)),
    }


@bsdf_dict.register
def _(material: m.RoughConductor) -> dict:
    inner = {
        "type": "roughconductor",
        "material": "none",
        "distribution": "ggx",
        "alpha": material.roughness,
        "specular_reflectance": _spectrum(material.color),
    }
    return {"type": "twosided", "bsdf": inner}


@bsdf_dict.register
def _(material: m.Glass) -> dict:
    return {"type": "dielectric", "int_ior": material.ior, "ext_ior": 1.0}


@bsdf_dict.register
def _(material: m.ThinGlass) -> dict:
    return {
        "type": "thindielectric",
        "int_ior": material.ior,
        "ext_ior": 1.0,
        "specular_transmittance": _spectrum(material.tint),
    }


@bsdf_dict.register
def _(material: m.Emitter) -> dict:
    return {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.0, 0.0, 0.0]}}


def mesh_object(obj):
    """A ``mitsuba.Mesh`` holding an object's world-space triangles, BSDF and emitter."""
    import mitsuba as mi

    mesh = obj.mesh
    props = mi.Properties()
    props["bsdf"] = mi.load_dict(bsdf_dict(obj.material))
    if isinstance(obj.material, m.Emitter):
        props["emitter"] = mi.load_dict(
            {"type": "area", "radiance": _spectrum(obj.material.radiance)}
        )
    out = mi.Mesh(
        obj.name,
        len(mesh.vertices),
        len(mesh.faces),
        props,
        has_vertex_normals=mesh.normals is not None,
        has_vertex_texcoords=mesh.uvs is not None,
    )
    params = mi.traverse(out)

    def put(key, array, dtype):
        params[key] = type(params[key])(np.ascontiguousarray(array, dtype=dtype).ravel())

    put("vertex_positions", mesh.vertices, np.float32)
    put("faces", mesh.faces, np.uint32)
    if mesh.normals is not None:
        put("vertex_normals", mesh.normals, np.float32)
    if mesh.uvs is not None:
        # lfsynth uvs have v up (row 0 of a texture at v = 1); Mitsuba looks textures up with v down
        put(
            "vertex_texcoords", np.stack([mesh.uvs[:, 0], 1.0 - mesh.uvs[:, 1]], axis=1), np.float32
        )
    params.update()
    return out


def _transform(matrix):
    import mitsuba as mi

    return mi.ScalarTransform4f(np.asarray(matrix, dtype=np.float64).tolist())


@functools.singledispatch
def light_dict(light) -> dict:
    """The Mitsuba emitter of a light without geometry; one function per class."""
    raise TypeError(f"no Mitsuba emitter for light {type(light).__name__}")


def _emitter(kind: str, where: str, vector, power: str, value) -> dict:
    """A Mitsuba emitter of type ``kind`` at (or along) ``vector`` with spectrum ``value``."""
    return {"type": kind, where: [float(c) for c in vector], power: _spectrum(value)}


@light_dict.register
def _(light: lt.PointLight) -> dict:
    return _emitter("point", "position", light.position, "intensity", light.intensity)


@light_dict.register
def _(light: lt.DirectionalLight) -> dict:
    return _emitter("directional", "direction", light.direction, "irradiance", light.irradiance)


@light_dict.register
def _(light: lt.ConstantEnvironment) -> dict:
    return {"type": "constant", "radiance": _spectrum(light.radiance)}


@light_dict.register
def _(light: lt.ImageEnvironment) -> dict:
    import mitsuba as mi

    return {
        "type": "envmap",
        "bitmap": mi.Bitmap(light.texture.data),
        "scale": float(light.scale),
        "to_world": _transform(light.world_from_env),
    }


def default_integrator(scene: Scene, max_depth: int = 12) -> dict:
    """``path``, or ``volpath`` for a scene with thin panes: ``path``'s shadow rays stop at every
    surface, so no point or sun light would reach what lies behind a window, while ``volpath``
    passes them through the pane's null-transmission lobe, attenuated by ``1 - 2R/(1+R)`` as
    Cycles' transparent shadows are (about 20% slower, so only where a pane needs it)."""
    panes = any(isinstance(obj.material, m.ThinGlass) for obj in scene.objects)
    return {"type": "volpath" if panes else "path", "max_depth": int(max_depth)}


def scene_dict(scene: Scene, max_depth: int = 12, integrator: dict | None = None) -> dict:
    """The ``mitsuba.load_dict`` description of a scene (meshes as ready ``mitsuba.Mesh`` objects);
    the integrator is :func:`default_integrator` unless given."""
    out = {"type": "scene", "integrator": integrator or default_integrator(scene, max_depth)}
    for obj in scene.objects:
        out[f"object_{obj.label}"] = mesh_object(obj)
    for i, light in enumerate(scene.lights):
        out[f"light_{i}"] = light_dict(light)
    return out


# ----- sensors ------------------------------------------------------------------------------------
def sensor_dict(
    camera: CameraGrid, v: int, h: int, spp: int, sampler: str | dict | None = None
) -> dict:
    """A perspective sensor for view ``(v, h)``: pose, field of view, principal-point offset and
    a film of the view's size (which ``fov_axis="larger"`` is resolved against: a sensor without
    one, e.g. nested in a batch sensor, would take Mitsuba's default 768×576 film)."""
    import mitsuba as mi

    pose = camera.world_from_camera(v, h)
    origin, forward, down = pose[:3, 3], pose[:3, 2], pose[:3, 1]
    ppo_x, ppo_y = camera.mitsuba_principal_point_offset(v, h)
    out = {
        "type": "perspective",
        "fov_axis": "larger",
        "fov": camera.fov_deg("larger"),
        "principal_point_offset_x": ppo_x,
        "principal_point_offset_y": ppo_y,
        "near_clip": 1e-3,
        "far_clip": 1e6,
        "to_world": mi.ScalarTransform4f().look_at(
            origin=origin.tolist(), target=(origin + forward).tolist(), up=(-down).tolist()
        ),
        "sampler": sampler_dict(sampler, spp),
        "film": film_dict(camera.width, camera.height),
    }
    return out


def default_sampler(spp: int) -> str:
    """``stratified`` when ``spp`` is a perfect square, else ``independent`` (both keep ``spp``
    exact): single renders (:meth:`MitsubaRenderer.render_view`), the guides and batch mode."""
    return "stratified" if math.isqrt(int(spp)) ** 2 == int(spp) else "independent"


def pass_sampler(spp: int) -> str:
    """The sampler of a loop-mode pass of a fixed count (a half's call): ``multijitter`` where it
    keeps ``spp`` exact and ``spp`` >= :data:`MULTIJITTER_LEAST`, else :func:`default_sampler`.
    ``multijitter`` has about half the noise of ``independent`` and the least bias of Mitsuba's
    stratifying samplers (a call of 8 on ``default``: −0.23%, against ``stratified``'s +1.6% in
    calls of 4; docs/rendering.md, "Samplers"); at a count it rounds (512 to 528) it is biased
    by percents."""
    spp = int(spp)
    if spp >= MULTIJITTER_LEAST and multijitter_count(spp) == spp:
        return "multijitter"
    return default_sampler(spp)


#: The fewest samples a call takes ``multijitter`` for.
MULTIJITTER_LEAST = 8


@functools.cache
def multijitter_count(spp: int) -> int:
    """The largest sample count <= ``spp`` that Mitsuba's ``multijitter`` keeps exactly (it
    rounds others up to a grid of strata: 5 to 6, 512 to 528), asked of the plugin itself."""
    import mitsuba as mi

    logger = mi.Thread.thread().logger()
    level = logger.log_level()
    logger.set_log_level(mi.LogLevel.Error)  # the plugin warns of each count it rounds
    try:
        for count in range(int(spp), 0, -1):
            sampler = mi.load_dict({"type": "multijitter", "sample_count": count})
            if sampler.sample_count() == count:
                return count
        return 1
    finally:
        logger.set_log_level(level)


#: The most samples (rays) one whole-view render call traces on a CPU: a fixed ``--spp`` splits
#: a half's samples into as few calls as keep under it (a call's setup costs about 0.1 s).
MAX_CALL_LANES = 1 << 24


def sampler_dict(sampler: str | dict | None, spp: int) -> dict:
    """A sampler plugin dict from a name or a dict of its properties (``sample_count`` set to
    ``spp``)."""
    sampler = sampler or default_sampler(spp)
    out = {"type": sampler} if isinstance(sampler, str) else dict(sampler)
    out["sample_count"] = int(spp)
    return out


def film_dict(width: int, height: int) -> dict:
    return {
        "type": "hdrfilm",
        "width": int(width),
        "height": int(height),
        "rfilter": {"type": "box"},
        "pixel_format": "rgb",
        "component_format": "float32",
    }


class MitsubaMode(StrEnum):
    """How the Mitsuba backend calls the renderer (``MitsubaOptions.mode``)."""

    LOOP = "loop"  # one render call per view
    BATCH = "batch"  # one call per row of views, with Mitsuba's batch sensor


@dataclass(frozen=True)
class MitsubaOptions:
    """Options only the Mitsuba backend has.

    Attributes:
        variant: Mitsuba variant (None: llvm_ad_rgb when it works, else scalar_rgb).
        mode: ``loop`` (one render call per view) or ``batch`` (one call per row of views, with
            Mitsuba's ``batch`` sensor).
        sampler: None: a noise target renders chosen pixels (adaptive sampling,
            :mod:`lfsynth.synthesis.render.mitsuba_pixels`) in ``loop`` mode, and a fixed count
            whole views with :func:`pass_sampler`, a call per half; a Mitsuba sampler name
            (:data:`SAMPLERS`) renders every pass over whole views with that sampler, as
            ``batch`` mode always does.
    """

    variant: str | None = None
    mode: str = MitsubaMode.LOOP
    sampler: str | None = None

    def __post_init__(self):
        if self.mode not in tuple(MitsubaMode):
            raise ValueError(f"mode must be loop or batch, got {self.mode!r}")
        if self.sampler is not None and self.sampler not in SAMPLERS:
            raise ValueError(
                f"sampler must be one of {', '.join(SAMPLERS)} or None, got {self.sampler!r}"
            )


#: Mitsuba's samplers a whole-view pass may use (``MitsubaOptions.sampler``).
SAMPLERS = ("independent", "stratified", "multijitter", "orthogonal", "ldsampler")


class MitsubaRenderer:
    """Renders views of one scene with Mitsuba 3.

    Args:
        scene: the neutral scene.
        camera: the camera grid (may differ from ``scene.camera``).
        spp: samples per pixel.
        variant: Mitsuba variant, None = :func:`select_variant`'s choice.
        max_depth: longest light path (glass needs several bounces).
        sampler: Mitsuba sampler plugin name, or a dict of its properties; None =
            :func:`default_sampler`.
        guides: make :meth:`render_guides` available (the denoiser's first-hit albedo and
            shading normal, from Mitsuba's ``aov`` integrator in a render call of their own:
            wrapped around the path tracer it doubled the path tracer's time).
    """

    name = "mitsuba"

    def __init__(
        self,
        scene: Scene,
        camera: CameraGrid,
        spp: int = 16,
        variant: str | None = None,
        max_depth: int = 12,
        sampler: str | dict | None = None,
        integrator: dict | None = None,
        guides: bool = False,
    ):
        self.variant = select_variant(variant)
        import mitsuba as mi

        self._mi = mi
        self.camera = camera
        self.spp = int(spp)
        self.sampler = sampler
        self.guides = bool(guides)
        self.scene = mi.load_dict(scene_dict(scene, max_depth, integrator))
        self._guide_integrator = None
        if guides:
            mitsuba_guides.install_plugin()
            self._guide_integrator = mi.load_dict({"type": "lfsynth_guides"})

    def versions(self) -> dict:
        import drjit

        return {
            "mitsuba": self._mi.__version__,
            "drjit": drjit.__version__,
            "variant": self.variant,
            "device": "gpu" if self.variant.startswith("cuda") else "cpu",
        }

    def close(self) -> None:
        """Let go of the Mitsuba scene (its kernels and buffers)."""
        self.scene = None

    def __enter__(self) -> MitsubaRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def render_view(self, v: int, h: int, seed: int) -> np.ndarray:
        """float32 [Y, X, C] linear radiance of view ``(v, h)`` (C = 3, more with AOV
        integrators)."""
        return self._render(sensor_dict(self.camera, v, h, self.spp, self.sampler), self.spp, seed)

    def render_pass(
        self, views: list[tuple[int, int]], spp: int, seed: int
    ) -> list[dict[str, np.ndarray]]:
        """One pass of ``spp`` samples over ``views`` (one call; a batch sensor for several):
        per view ``{"color": [Y, X, 3]}`` float32 linear radiance; with the renderer's sampler, else
        :func:`pass_sampler`'s."""
        if len(views) == 1:
            sampler = self.sampler or pass_sampler(spp)
            images = [self._render(sensor_dict(self.camera, *views[0], spp, sampler), spp, seed)]
        else:
            images = self._batch(views, spp, seed)
        return [{"color": image[..., :3]} for image in images]

    def call_counts(self, spp: int, views: int = 1) -> list[int]:
        """``spp`` samples of a half over ``views`` views as whole-view render calls.

        With the default sampler: as few calls as keep each under :data:`MAX_CALL_LANES` (its
        GPU figure on a GPU), each the most samples ``multijitter`` keeps exactly and the rest
        in one more call (32 = 30 + 2); below :data:`MULTIJITTER_LEAST`, perfect squares
        (a half of 4: one ``stratified`` call, as lfsynth 0.1 rendered). With ``independent``
        as few calls. Perfect squares (:func:`lfsynth.synthesis.render.sampling.square_passes`)
        with the samplers that stratify in squares, and in batch mode (several views a call,
        :func:`default_sampler`'s samplers, as lfsynth 0.1 rendered)."""
        if views > 1 or self.sampler not in (None, "independent"):
            return square_passes(spp)
        lanes = mitsuba_pixels.MAX_LANES_GPU if self.variant.startswith("cuda") else MAX_CALL_LANES
        most = max(1, lanes // (self.camera.width * self.camera.height))  # one view a call here
        calls = -(-spp // most)
        out = []
        for i in range(calls):
            count = spp // calls + (i < spp % calls)
            if self.sampler is not None:
                out.append(count)
                continue
            if count < MULTIJITTER_LEAST:
                out += square_passes(count)
                continue
            exact = multijitter_count(count)
            out += [exact] + ([count - exact] if count > exact else [])
        return out

    @property
    def pixel_sampling(self) -> bool:
        """:meth:`render_pixel_sums` serves this renderer (its sampler is the default one)."""
        return self.sampler is None

    def render_pixel_sums(
        self, view: tuple[int, int], pixels: np.ndarray, counts: np.ndarray, seed: int
    ) -> np.ndarray:
        """float64 [2, P, 3]: per half, the sums of linear radiance over ``counts`` [2, P]
        samples of each of ``pixels`` [P] (flat indices) of ``view``, in one wavefront
        (:mod:`lfsynth.synthesis.render.mitsuba_pixels`)."""
        sensor = self._mi.load_dict(sensor_dict(self.camera, *view, 1, self.sampler))
        gpu = self.variant.startswith("cuda")
        lanes = mitsuba_pixels.MAX_LANES_GPU if gpu else mitsuba_pixels.MAX_LANES
        return mitsuba_pixels.render_pixel_sums(
            self._mi, self.scene, sensor, pixels, counts, seed, lanes
        )

    def render_guides(
        self, views: list[tuple[int, int]], seed: int, spp: int = 16
    ) -> list[dict[str, np.ndarray]]:
        """The denoiser's guides of ``views``: per view ``albedo`` and ``normal`` (world-space
        shading normal) float32 [Y, X, 3], the means of ``spp`` guide paths per pixel, seen
        through mirrors and glass (:mod:`lfsynth.synthesis.render.mitsuba_guides`)."""
        if self._guide_integrator is None:
            raise ValueError("this renderer was made without guides=True")
        out = []
        for v, h in views:
            sensor = sensor_dict(self.camera, v, h, spp, self.sampler)
            image = self._render(sensor, spp, seed, self._guide_integrator)
            # the guides come after the (black) RGB
            out.append({"albedo": image[..., 3:6], "normal": image[..., 6:9]})
        return out

    def render_albedo(self, v: int, h: int, spp: int = 16) -> np.ndarray:
        """float32 [Y, X, 3] linear albedo of view ``(v, h)``: :meth:`render_guides`' albedo
        (made available here when the renderer was made without guides), seed 0."""
        if self._guide_integrator is None:
            mitsuba_guides.install_plugin()
            self._guide_integrator = self._mi.load_dict({"type": "lfsynth_guides"})
        return self.render_guides([(v, h)], 0, spp)[0]["albedo"]

    def render_camera(self, camera: CameraGrid, v: int, h: int, seed: int) -> np.ndarray:
        """Like :meth:`render_view` for view (v, h) of another camera grid (same scene)."""
        return self._render(sensor_dict(camera, v, h, self.spp, self.sampler), self.spp, seed)

    def render_batch(self, views: list[tuple[int, int]], seed: int) -> list[np.ndarray]:
        """Several views in one call of Mitsuba's ``batch`` sensor (film N·X wide), split per
        view."""
        return self._batch(views, self.spp, seed)

    def _batch(self, views: list[tuple[int, int]], spp: int, seed: int) -> list[np.ndarray]:
        cam = self.camera
        batch = {
            "type": "batch",
            "film": film_dict(cam.width * len(views), cam.height),
            "sampler": sampler_dict(self.sampler, spp),
        }
        for i, (v, h) in enumerate(views):
            batch[f"view_{i:03d}"] = sensor_dict(cam, v, h, spp, self.sampler)
        image = self._render(batch, spp, seed)
        return [image[:, i * cam.width : (i + 1) * cam.width] for i in range(len(views))]

    def _render(self, sensor: dict, spp: int, seed: int, integrator=None) -> np.ndarray:
        """float32 [Y, X, C]: one render call of the sensor described by ``sensor`` (a
        ``mitsuba.load_dict`` dict) with ``spp`` samples, by the scene's integrator unless one is
        given."""
        extra = {} if integrator is None else {"integrator": integrator}
        image = self._mi.render(
            self.scene, sensor=self._mi.load_dict(sensor), spp=int(spp), seed=int(seed), **extra
        )
        return np.array(image, dtype=np.float32)


@register_backend(
    "mitsuba",
    options=MitsubaOptions,
    capabilities=Capabilities(batch=True, guides=True, depth_pass=False, specular_guides=True),
)
def make_renderer(scene: Scene, camera: CameraGrid, settings) -> MitsubaRenderer:
    """The Mitsuba renderer of a render job's settings
    (:class:`lfsynth.synthesis.render.RenderSettings`)."""
    variant = settings.options.variant
    if variant is None and resolve_device(settings.device, "mitsuba") == Device.GPU:
        variant = GPU_VARIANT
    return MitsubaRenderer(
        scene,
        camera,
        spp=settings.spp,
        variant=variant,
        max_depth=settings.max_depth,
        sampler=settings.options.sampler,
        guides=settings.denoise,
    )
