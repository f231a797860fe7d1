"""``lfsynth_guides``: the denoiser's albedo and normal guides, seen through mirrors and glass.

A Mitsuba integrator that follows the camera ray along the specular (delta) lobes of what it hits —
mirrors, thin panes, thick glass, choosing reflection or refraction as the BSDF samples them, and
the reflection of a partial mirror or a smooth coat — and reports the sum, over the chain, of each
surface's diffuse albedo times the throughput that reaches it (a partial mirror: base + alpha ×
the albedo of what it reflects), and the world-space shading normal of the chain's last surface.
That is what OpenImageDenoise asks for at perfect mirrors and glass (the albedo and normal of what
they show), and what Cycles' denoising-data passes hold; Mitsuba's own ``aov`` integrator
reports the mirror or the glass itself (albedo near 0), which lets the denoiser smear the
reflected and refracted image.

Rays that leave the scene report albedo = the chain's throughput (the sky is "white") and a
normal facing the ray. Paths longer than :data:`MAX_SPECULAR` delta bounces report black.
"""

from __future__ import annotations

from lfsynth.synthesis.render.mitsuba_variants import once_per_variant

#: The most delta bounces followed before a guide ray gives up.
MAX_SPECULAR = 8


@once_per_variant
def install_plugin() -> None:
    """Install the integrator in the current Mitsuba variant (once per variant)."""
    import mitsuba as mi

    class SpecularGuides(mi.SamplingIntegrator):
        def __init__(self, props):
            mi.SamplingIntegrator.__init__(self, props)

        def aov_names(self):
            return ["albedo.R", "albedo.G", "albedo.B", "normal.X", "normal.Y", "normal.Z"]

        def sample(self, scene, sampler, ray, medium=None, active=True):
            ray = mi.Ray3f(ray)
            active = mi.Bool(active)
            throughput = mi.Color3f(1.0)
            albedo = mi.Color3f(0.0)
            normal = mi.Vector3f(0.0)
            delta_lobes = mi.BSDFContext()
            delta_lobes.type_mask = (
                mi.BSDFFlags.Delta
            )  # a partial mirror's reflection, glass's two lobes
            for _ in range(MAX_SPECULAR + 1):
                si = scene.ray_intersect(ray, active)
                escaped = active & ~si.is_valid()
                albedo[escaped] = albedo + throughput
                normal[escaped] = -ray.d
                active &= si.is_valid()
                bsdf = si.bsdf(ray)
                flags = bsdf.flags()
                smooth = active & mi.has_flag(flags, mi.BSDFFlags.Smooth)
                albedo[smooth] = albedo + throughput * bsdf.eval_diffuse_reflectance(si, smooth)
                normal[active] = si.sh_frame.n  # the last surface of the chain wins
                active &= mi.has_flag(flags, mi.BSDFFlags.Delta)
                bs, weight = bsdf.sample(
                    delta_lobes, si, sampler.next_1d(active), sampler.next_2d(active), active
                )
                throughput[active] = throughput * weight
                ray = si.spawn_ray(si.to_world(bs.wo))
                active &= bs.pdf > 0
            return (
                mi.Spectrum(0.0),
                mi.Bool(True),
                [albedo.x, albedo.y, albedo.z, normal.x, normal.y, normal.z],
            )

        def to_string(self):
            return "SpecularGuides[]"

    mi.register_integrator("lfsynth_guides", lambda props: SpecularGuides(props))
