// Materials of the forward pass: the glTF 2.0 metallic-roughness material (base colour,
// metallic-roughness, normal and occlusion textures, alpha modes, double-sided) and its shading
// under the sun and the ambient (sky and ground) light. Needs common.wgsl; forward.wgsl follows it.
//
// Conventions: colours linear; texture coordinates glTF's (v down); the normal map is tangent
// space with +X along increasing u and +Y up in the image (decreasing v), the tangent frame is
// the cotangent frame of the screen-space derivatives (no tangent attribute). With `mode.w` = 0
// (OBJ and plain props) the shading is the diffuse one props had before materials.

struct Material {
    base_color: vec4<f32>,
    // x: metallic, y: roughness, z: normal scale, w: occlusion strength
    pbr: vec4<f32>,
    // x: alpha mode (0 opaque, 1 mask, 2 blend), y: alpha cutoff, z: double-sided (0/1),
    // w: specular shading (0/1)
    mode: vec4<f32>,
    // x: has a metallic-roughness texture, y: a normal texture, z: an occlusion texture (0/1)
    maps: vec4<f32>,
    // The prop's sky volume (src/render/occlusion.rs, SkyVolume): its box in the prop's frame
    // (sky_min.w: the offset off the surface it is read at; sky_max.w: 1 when there is one)
    // and its texels per axis.
    sky_min: vec4<f32>,
    sky_max: vec4<f32>,
    sky_size: vec4<f32>,
};

@group(1) @binding(0) var<uniform> material: Material;
@group(1) @binding(1) var base_texture: texture_2d<f32>;
@group(1) @binding(2) var base_sampler: sampler;
@group(1) @binding(3) var metallic_roughness_texture: texture_2d<f32>;
@group(1) @binding(4) var normal_texture: texture_2d<f32>;
@group(1) @binding(5) var occlusion_texture: texture_2d<f32>;
@group(1) @binding(6) var sky_volume: texture_3d<f32>;

// Dielectric reflectance at normal incidence (glTF 2.0 Appendix B: F0 = 0.04).
const DIELECTRIC_F0: f32 = 0.04;
// Smallest alpha = roughness² (GGX), against a singular highlight.
const MIN_GGX_ALPHA: f32 = 0.002;
const PI: f32 = 3.14159265;

struct Surface {
    base: vec4<f32>,
    n: vec3<f32>,
    metallic: f32,
    roughness: f32,
    ao: f32,
};

// The surface at a fragment: textures sampled (in uniform control flow: the maps' flags are
// uniforms), the normal perturbed by the normal map. `n` is the interpolated normal, already
// facing the viewer. A map the material lacks is not sampled: its placeholder texture's value
// would be multiplied by 0 or not used below.
fn material_surface(uv: vec2<f32>, world: vec3<f32>, n: vec3<f32>) -> Surface {
    let base_tex = textureSample(base_texture, base_sampler, uv);
    var mr_tex = vec4<f32>(1.0);
    if (material.maps.x > 0.5) {
        mr_tex = textureSample(metallic_roughness_texture, base_sampler, uv);
    }
    var normal_tex = vec4<f32>(0.5, 0.5, 1.0, 1.0);
    if (material.maps.y > 0.5) {
        normal_tex = textureSample(normal_texture, base_sampler, uv);
    }
    var occ_tex = vec4<f32>(1.0);
    if (material.maps.z > 0.5) {
        occ_tex = textureSample(occlusion_texture, base_sampler, uv);
    }
    let dp1 = dpdx(world);
    let dp2 = dpdy(world);
    let duv1 = dpdx(uv);
    let duv2 = dpdy(uv);
    var s: Surface;
    s.base = material.base_color * base_tex;
    let mr = mix(vec2<f32>(1.0), mr_tex.bg, material.maps.x);
    s.metallic = clamp(material.pbr.x * mr.x, 0.0, 1.0);
    s.roughness = clamp(material.pbr.y * mr.y, 0.0, 1.0);
    s.ao = mix(1.0, mix(1.0, occ_tex.r, material.pbr.w), material.maps.z);
    // Cotangent frame (Schüler, "Normal mapping without precomputed tangents").
    let dp2perp = cross(dp2, n);
    let dp1perp = cross(n, dp1);
    let t = dp2perp * duv1.x + dp1perp * duv2.x;
    let b = dp2perp * duv1.y + dp1perp * duv2.y;
    let len2 = max(dot(t, t), dot(b, b));
    var mapped = n;
    if (len2 > 1e-20 && material.maps.y > 0.5) {
        let inv = inverseSqrt(len2);
        let tn = (normal_tex.xyz * 2.0 - 1.0) * vec3<f32>(material.pbr.z, material.pbr.z, 1.0);
        // The framebuffer's y runs down, so the screen derivatives' frame is left-handed about n
        // and the cotangent vectors come out negated: −t is along increasing u, −b along
        // increasing v; +Y of the map is up in the image, against increasing v.
        mapped = normalize(-t * inv * tn.x + b * inv * tn.y + n * tn.z);
    }
    s.n = mapped;
    return s;
}

// The share of the ambient light (sky and ground) that reaches a surface of the prop at `p`
// with normal `n` (both in the prop's own frame) past the prop itself: the sky volume read a
// texel off the surface (no texel from inside the prop in the filter), `a + b · n` (1 without
// a volume).
fn material_sky_visibility(p: vec3<f32>, n: vec3<f32>) -> f32 {
    if (material.sky_max.w < 0.5) {
        return 1.0;
    }
    let size = material.sky_size.xyz;
    let span = max(material.sky_max.xyz - material.sky_min.xyz, vec3<f32>(1e-6));
    let q = clamp((p + n * material.sky_min.w - material.sky_min.xyz) / span, vec3<f32>(0.0), vec3<f32>(1.0));
    // Texel centres span the box: texel i at i / (size − 1) of it.
    let uvw = (0.5 + q * (size - 1.0)) / size;
    let t = textureSampleLevel(sky_volume, base_sampler, uvw, 0.0);
    return clamp(t.a + dot(t.rgb * 2.0 - 1.0, n), 0.0, 1.0);
}

// Alpha of the surface under the material's alpha mode; negative = discard the fragment.
fn material_alpha(a: f32) -> f32 {
    if (material.mode.x < 0.5) {
        return 1.0;
    }
    if (material.mode.x < 1.5) {
        return select(-1.0, 1.0, a >= material.mode.y);
    }
    return a;
}

// Outgoing linear radiance: the sun (irradiance `sun`, direction `l`, visibility `vis`) and the
// ambient irradiance reaching the surface (`ambient`: sky and ground light, forward.wgsl), seen
// from direction `v`.
fn material_shade(s: Surface, l: vec3<f32>, v: vec3<f32>, sun: f32, vis: f32, ambient: vec3<f32>) -> vec3<f32> {
    let n = s.n;
    let ndl = max(dot(n, l), 0.0);
    if (material.mode.w < 0.5) {
        return s.base.rgb * (ambient * s.ao + vec3<f32>(sun * ndl * vis));
    }
    let diffuse = s.base.rgb * (1.0 - s.metallic);
    let f0 = mix(vec3<f32>(DIELECTRIC_F0), s.base.rgb, s.metallic);
    let ndv = max(dot(n, v), 1e-4);
    let h = normalize(l + v);
    let ndh = max(dot(n, h), 0.0);
    let vdh = max(dot(v, h), 0.0);
    let a = max(s.roughness * s.roughness, MIN_GGX_ALPHA);
    let a2 = a * a;
    let d = a2 / (PI * pow(ndh * ndh * (a2 - 1.0) + 1.0, 2.0));
    // Height-correlated Smith visibility (glTF 2.0 Appendix B).
    let gv = ndl * sqrt(ndv * ndv * (1.0 - a2) + a2);
    let gl = ndv * sqrt(ndl * ndl * (1.0 - a2) + a2);
    let vis_term = select(0.0, 0.5 / (gv + gl), gv + gl > 0.0);
    let f = f0 + (vec3<f32>(1.0) - f0) * pow(1.0 - vdh, 5.0);
    // The renderer's sun irradiance already folds in the Lambert 1/π: the specular lobe gets π.
    let direct = (diffuse * (vec3<f32>(1.0) - f) + PI * f * d * vis_term) * sun * ndl * vis;
    // Ambient: diffuse plus a Fresnel-weighted reflection of the same uniform surroundings.
    let fa = f0 + (max(vec3<f32>(1.0 - s.roughness), f0) - f0) * pow(1.0 - ndv, 5.0);
    let indirect = ambient * s.ao * (diffuse * (vec3<f32>(1.0) - fa) + fa);
    return direct + indirect;
}
