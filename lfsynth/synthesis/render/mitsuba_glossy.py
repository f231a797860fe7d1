"""``lfsynth_glossy``: the Glossy material as one model that both backends render alike.

observed = (1 - F) · diffuse(color) + F · GGX reflection(roughness), with F the dielectric Fresnel
reflectance of ``ior`` at the angle between the shading normal and the direction the light leaves
towards (the camera, or the previous path vertex). Cycles builds exactly this from its own nodes:
Mix(Diffuse, Glossy GGX, Fresnel(IOR)). Mitsuba's ``roughplastic`` is another model (light refracted
into the coat and scattered back, 22% brighter on a test sphere), so lfsynth does not use it.

Sampling: the GGX lobe with probability F, else the diffuse lobe; a sampled direction of a smooth
(delta) lobe gets its full weight, any other the pdf of the whole mixture (consistent with
:meth:`pdf` for multiple importance sampling).
"""

from __future__ import annotations

from lfsynth.synthesis.render.mitsuba_variants import once_per_variant


@once_per_variant
def install_plugin() -> None:
    """Install the plugin in the current Mitsuba variant (once per variant)."""
    import drjit as dr
    import mitsuba as mi

    class FresnelMix(mi.BSDF):
        def __init__(self, props):
            mi.BSDF.__init__(self, props)
            self.ior = props.get("ior", 1.5)
            self.diffuse = props.get("diffuse")
            self.specular = props.get("specular")
            self.m_components = [self.diffuse.flags(), self.specular.flags()]
            self.m_flags = self.diffuse.flags() | self.specular.flags()

        def _fresnel(self, si):
            return mi.fresnel(dr.abs(mi.Frame3f.cos_theta(si.wi)), self.ior)[0]

        def sample(self, ctx, si, sample1, sample2, active):
            f = self._fresnel(si)
            choose_specular = sample1 < f
            remapped = dr.select(
                choose_specular,
                sample1 / dr.maximum(f, 1e-8),
                (sample1 - f) / dr.maximum(1.0 - f, 1e-8),
            )
            bs_s, w_s = self.specular.sample(ctx, si, remapped, sample2, active & choose_specular)
            bs_d, w_d = self.diffuse.sample(ctx, si, remapped, sample2, active & ~choose_specular)
            bs = dr.select(choose_specular, bs_s, bs_d)
            delta = mi.has_flag(bs.sampled_type, mi.BSDFFlags.Delta)
            value, pdf = self.eval_pdf(ctx, si, bs.wo, active & ~delta)
            weight = dr.select(delta, w_s, value / dr.maximum(pdf, 1e-20))
            bs.pdf = dr.select(delta, f * bs_s.pdf, pdf)
            active &= bs.pdf > 0
            return (bs, dr.select(active, weight, mi.Color3f(0.0)))

        def eval(self, ctx, si, wo, active):
            f = self._fresnel(si)
            return (1.0 - f) * self.diffuse.eval(ctx, si, wo, active) + f * self.specular.eval(
                ctx, si, wo, active
            )

        def pdf(self, ctx, si, wo, active):
            f = self._fresnel(si)
            return (1.0 - f) * self.diffuse.pdf(ctx, si, wo, active) + f * self.specular.pdf(
                ctx, si, wo, active
            )

        def eval_pdf(self, ctx, si, wo, active):
            return self.eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)

        def to_string(self):
            return f"FresnelMix[ior={self.ior}]"

    mi.register_bsdf("lfsynth_glossy", lambda props: FresnelMix(props))
