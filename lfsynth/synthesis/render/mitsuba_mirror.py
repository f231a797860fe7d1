"""``lfsynth_mirror``: a Mitsuba BSDF for the two-layer mirror, observed = base + alpha *
reflection.

A two-sided sum of a Lambertian lobe of albedo ``base`` and a smooth mirror lobe of constant
reflectivity ``alpha``. Mitsuba 3.9's ``blendbsdf`` loses energy when it mixes a delta lobe with
a smooth one (measured: alpha = 0.3 over black under a uniform sky gives 0.59 of the expected
radiance), so lfsynth samples the two lobes itself: the mirror lobe with probability
``alpha / (alpha + mean(base))``, reporting it as a delta event so the integrator gives it full
weight, and the diffuse lobe with cosine-weighted directions and its true pdf for MIS.
"""

from __future__ import annotations

from lfsynth.synthesis.render.mitsuba_variants import once_per_variant


@once_per_variant
def install_plugin() -> None:
    """Install the plugin in the current Mitsuba variant (once per variant)."""
    import drjit as dr
    import mitsuba as mi

    class PartialMirror(mi.BSDF):
        def __init__(self, props):
            mi.BSDF.__init__(self, props)
            self.alpha = props.get("alpha", 1.0)
            self.base = props.get("base")
            delta = mi.BSDFFlags.DeltaReflection | mi.BSDFFlags.FrontSide | mi.BSDFFlags.BackSide
            diffuse = (
                mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide | mi.BSDFFlags.BackSide
            )
            self.m_components = [delta, diffuse]
            self.m_flags = delta | diffuse

        def _probability_delta(self, ctx, base):
            has_delta = ctx.is_enabled(mi.BSDFFlags.DeltaReflection, 0)
            has_diffuse = ctx.is_enabled(mi.BSDFFlags.DiffuseReflection, 1)
            mean = (base.x + base.y + base.z) / 3.0
            both = self.alpha / dr.maximum(self.alpha + mean, 1e-8)
            return dr.select(has_delta & has_diffuse, both, dr.select(has_delta, 1.0, 0.0))

        def sample(self, ctx, si, sample1, sample2, active):
            cos_i = mi.Frame3f.cos_theta(si.wi)
            side = dr.sign(cos_i)  # two-sided: work in the hemisphere of wi
            base = self.base.eval(si, active)
            p_delta = self._probability_delta(ctx, base)
            choose_delta = sample1 < p_delta
            wo_diffuse = mi.warp.square_to_cosine_hemisphere(sample2)
            pdf_diffuse = mi.warp.square_to_cosine_hemisphere_pdf(wo_diffuse)
            wo_diffuse = mi.Vector3f(wo_diffuse.x, wo_diffuse.y, wo_diffuse.z * side)
            bs = dr.zeros(mi.BSDFSample3f)
            bs.wo = dr.select(choose_delta, mi.reflect(si.wi), wo_diffuse)
            bs.pdf = dr.select(choose_delta, p_delta, (1.0 - p_delta) * pdf_diffuse)
            bs.eta = 1.0
            bs.sampled_component = dr.select(choose_delta, mi.UInt32(0), mi.UInt32(1))
            bs.sampled_type = dr.select(
                choose_delta,
                mi.UInt32(+mi.BSDFFlags.DeltaReflection),
                mi.UInt32(+mi.BSDFFlags.DiffuseReflection),
            )
            weight = dr.select(
                choose_delta,
                mi.Color3f(self.alpha / dr.maximum(p_delta, 1e-8)),
                base / dr.maximum(1.0 - p_delta, 1e-8),
            )
            active &= (cos_i != 0) & (bs.pdf > 0)
            return (bs, dr.select(active, weight, mi.Color3f(0.0)))

        def _same_side(self, si, wo):
            return mi.Frame3f.cos_theta(si.wi) * mi.Frame3f.cos_theta(wo) > 0

        def eval(self, ctx, si, wo, active):
            if not ctx.is_enabled(mi.BSDFFlags.DiffuseReflection, 1):
                return mi.Color3f(0.0)
            value = self.base.eval(si, active) * dr.abs(mi.Frame3f.cos_theta(wo)) * dr.inv_pi
            return dr.select(active & self._same_side(si, wo), value, mi.Color3f(0.0))

        def pdf(self, ctx, si, wo, active):
            p_delta = self._probability_delta(ctx, self.base.eval(si, active))
            value = (1.0 - p_delta) * dr.abs(mi.Frame3f.cos_theta(wo)) * dr.inv_pi
            return dr.select(active & self._same_side(si, wo), value, 0.0)

        def eval_pdf(self, ctx, si, wo, active):
            return self.eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)

        def to_string(self):
            return f"PartialMirror[alpha={self.alpha}]"

    mi.register_bsdf("lfsynth_mirror", lambda props: PartialMirror(props))
