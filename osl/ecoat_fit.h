// ecoat_fit.h — the closures fitted to the data (plugin closure_fit.h), as
// the shader hands them to Cycles and as it evaluates them to subtract from
// the data: the shader's emission carries only the data minus this sum.
//   diffuse  kd / pi                                    (Diffuse BSDF)
//   glossy   ks D G2 / (4 cos_i cos_o)                  (Glossy BSDF, GGX, no Fresnel)
//   coat     w F(n, wi.h) D G2 / (4 cos_i cos_o)        (a dielectric's reflection)
// with alpha = roughness^2 and Cycles' height-correlated Smith G2.
#ifndef ECOAT_FIT_H
#define ECOAT_FIT_H

// x where it is positive and finite, else 0; c channel by channel. What the
// shader hands Cycles as a closure weight or emission, and each sample of the
// residual, so that no pixel goes below zero or NaN (docs/measured.md). The test is
// explicit: a NaN fails every comparison, and isfinite() catches infinities.
float ecoat_nonnegative(float x)
{
    return isfinite(x) && x > 0.0 ? x : 0.0;
}

color ecoat_nonnegative(color c)
{
    return color(ecoat_nonnegative(c[0]), ecoat_nonnegative(c[1]), ecoat_nonnegative(c[2]));
}

// c where it is finite, else 0 (its sign kept): a sample of NaN or infinite
// weight counts as no light.
float ecoat_finite(float x)
{
    return isfinite(x) ? x : 0.0;
}

color ecoat_finite(color c)
{
    return color(ecoat_finite(c[0]), ecoat_finite(c[1]), ecoat_finite(c[2]));
}

struct EcoatFit {
    color diffuse;
    color glossy;
    float glossy_alpha;
    float coat_weight;
    float coat_ior;
    float coat_alpha;
};

float ecoat_ggx_lambda(float alpha2, float cos_theta)
{
    float c2 = cos_theta * cos_theta;
    float tan2 = max(0.0, 1.0 - c2) / max(c2, 1e-20);
    return 0.5 * (sqrt(1.0 + alpha2 * tan2) - 1.0);
}

// Cycles' GGX reflection without Fresnel, for unit wi, wv and normal n.
float ecoat_ggx_reflection(float alpha, vector wi, vector wv, normal n)
{
    float cos_i = dot(n, wi), cos_o = dot(n, wv);
    if (cos_i <= 0.0 || cos_o <= 0.0)
        return 0.0;
    float alpha2 = max(alpha * alpha, 1e-12);
    float cos_h = dot(n, normalize(wi + wv));
    float denom = 1.0 + (alpha2 - 1.0) * cos_h * cos_h;
    float d = alpha2 / (M_PI * max(denom * denom, 1e-20));
    float g2 = 1.0 / (1.0 + ecoat_ggx_lambda(alpha2, cos_i) + ecoat_ggx_lambda(alpha2, cos_o));
    return d * g2 / (4.0 * cos_i * cos_o);
}

// Unpolarised Fresnel reflectance from outside a dielectric of index `ior`.
float ecoat_fresnel_dielectric(float cos_i, float ior)
{
    float c = clamp(cos_i, 0.0, 1.0);
    float sin_t = sqrt(max(0.0, 1.0 - c * c)) / ior;
    if (sin_t >= 1.0)
        return 1.0;
    float cos_t = sqrt(1.0 - sin_t * sin_t);
    float rs = (c - ior * cos_t) / (c + ior * cos_t);
    float rp = (cos_t - ior * c) / (cos_t + ior * c);
    return 0.5 * (rs * rs + rp * rp);
}

// The fitted closures' BRDF (1/sr); zero below the surface.
color ecoat_fit_brdf(EcoatFit f, vector wi, vector wv, normal n)
{
    if (dot(n, wi) <= 0.0 || dot(n, wv) <= 0.0)
        return color(0);
    color sum = f.diffuse / M_PI + f.glossy * ecoat_ggx_reflection(f.glossy_alpha, wi, wv, n);
    if (f.coat_weight > 0.0)
        sum += f.coat_weight * ecoat_fresnel_dielectric(dot(wi, normalize(wi + wv)), f.coat_ior) *
               ecoat_ggx_reflection(f.coat_alpha, wi, wv, n);
    return sum;
}

// The pdf of Cycles-style GGX sampling of the half vector (D(h) cos_h) for a
// reflection of wv into wi: D(h) cos_h / (4 |wv.h|).
float ecoat_ggx_pdf(float alpha, vector wi, vector wv, normal n)
{
    vector h = normalize(wi + wv);
    float cos_h = dot(n, h), wv_h = fabs(dot(wv, h));
    if (cos_h <= 0.0 || wv_h <= 0.0)
        return 0.0;
    float alpha2 = max(alpha * alpha, 1e-12);
    float denom = 1.0 + (alpha2 - 1.0) * cos_h * cos_h;
    return alpha2 / (M_PI * max(denom * denom, 1e-20)) * cos_h / (4.0 * wv_h);
}

// How the fitted closures' two lobes share the draws the shader makes from
// them (docs/measured.md): the glossy's share, by the lobes'
// reflectances seen from wv (the glossy's colour, the coat's Fresnel times
// its weight). 0 for each when there is neither: the lobes draw nothing.
float ecoat_lobe_share(EcoatFit f, vector wv, normal n, output float total)
{
    float g = (f.glossy[0] + f.glossy[1] + f.glossy[2]) / 3.0;
    float c = f.coat_weight > 0.0 ? f.coat_weight * ecoat_fresnel_dielectric(dot(n, wv), f.coat_ior) : 0.0;
    total = g + c;
    return total > 0.0 ? g / total : 0.0;
}

// The pdf of a direction wi drawn by ecoat_lobe_sample.
float ecoat_lobe_pdf(EcoatFit f, float share, vector wi, vector wv, normal n)
{
    if (dot(n, wi) <= 0.0)
        return 0.0;
    float pdf = 0.0;
    if (share > 0.0)
        pdf += share * ecoat_ggx_pdf(f.glossy_alpha, wi, wv, n);
    if (share < 1.0)
        pdf += (1.0 - share) * ecoat_ggx_pdf(f.coat_alpha, wi, wv, n);
    return pdf;
}

// A direction drawn from the lobes: the glossy with probability `share`,
// else the coat, its half vector drawn from that lobe's D(h) cos_h with r1,
// r2 in [0, 1) in the frame (t, b, n). Returns 0 where it points below the
// surface or the facet faces away from wv.
int ecoat_lobe_sample(EcoatFit f, float share, vector wv, vector t, vector b, normal n, float pick, float r1,
                      float r2, output vector wi)
{
    float alpha = pick < share ? f.glossy_alpha : f.coat_alpha;
    float alpha2 = max(alpha * alpha, 1e-12);
    // tan^2 of the half vector's elevation, then its cos^2 and sin^2 from it:
    // 1 - cos^2 in float cancels to nothing for the sharpest coats (alpha
    // 1e-4), where the draws then all fell on the normal.
    float tan2 = alpha2 * r1 / max(1.0 - r1, 1e-12);
    float cos2 = 1.0 / (1.0 + tan2);
    float sin_h = sqrt(tan2 * cos2), phi = M_2PI * r2;
    vector h = sin_h * cos(phi) * t + sin_h * sin(phi) * b + sqrt(cos2) * n;
    float wv_h = dot(wv, h);
    wi = 2.0 * wv_h * h - wv;
    // A facet facing away from the camera reflects nothing towards it; its
    // draw is dropped, so the density of what is kept is ecoat_lobe_pdf's.
    return wv_h > 0.0 && dot(n, wi) > 0.0;
}

// The fitted closures at tile coordinates (u, v), closure weights made
// never negative or NaN whatever the pack or a filtered read gives (the
// residual subtracts these same values). The fitted Diffuse follows the
// tile's texel pattern (`pattern`, its mean 1; "" or missing: none), read
// over `texels` texels of the tile (one probe, as the atlas) with `interp`.
// The Glossy does not: Cycles samples one lamp per camera sample for the
// closures while the emission subtracts every lamp, so the glossy lobe's
// noise, times a pattern of up to 16, showed as negative specks in
// highlights.
void ecoat_fit_pattern(output EcoatFit fit, string pattern, float u, float v, float texels, int tile_width,
                       int tile_height, string interp)
{
    int has_pattern = 0;
    if (pattern != "")
        gettextureinfo(pattern, "exists", has_pattern);
    if (has_pattern)
        fit.diffuse *= (color)texture(pattern, u, v, texels / tile_width, 0, 0, texels / tile_height, "interp",
                                      interp, "wrap", "periodic");
    fit.diffuse = ecoat_nonnegative(fit.diffuse);
    fit.glossy = ecoat_nonnegative(fit.glossy);
    fit.coat_weight = ecoat_nonnegative(fit.coat_weight);
}

// The closures themselves: Cycles samples them under every light, the world
// and bounce light. `artistic` (exposure, tint) scales the base, not the coat.
closure color ecoat_fit_closures(EcoatFit f, normal n, color artistic)
{
    closure color c = artistic * f.diffuse * diffuse(n);
    if (max(f.glossy[0], max(f.glossy[1], f.glossy[2])) > 0.0)
        c += artistic * f.glossy * microfacet("ggx", n, f.glossy_alpha, 0.0, 0);
    if (f.coat_weight > 0.0)
        c += f.coat_weight * dielectric_bsdf(n, vector(0), color(1), color(0), f.coat_alpha, f.coat_alpha,
                                             f.coat_ior, "ggx");
    return c;
}

#endif  // ECOAT_FIT_H
