// Shared declarations of every svm-insert shader: the per-frame globals, the shadow map and the
// shadow/contact-occlusion helpers. Prepended to each pass's shader at load time
// (src/render/shaders.rs); it must not declare entry points.
//
// Conventions: world frame y up, ground y = 0, metres; `sun_dir` points from the scene TOWARD the
// sun; colours are linear; the fragment outputs are premultiplied by alpha.

const MAX_FOOTPRINTS: u32 = 32u;

struct Footprint {
    // centre.x, centre.z (world), axis u.x, axis u.z (unit, ground plane)
    centre_u: vec4<f32>,
    // axis v.x, axis v.z (unit), half-length along u, half-length along v (metres)
    v_half: vec4<f32>,
    // x: contact-shadow radius (metres), y: half side of its occlusion map (metres; 0 = the
    // footprint's contact shadow instead), z: how far beyond the footprint the map is read
    // (metres), w unused
    params: vec4<f32>,
};

struct Globals {
    view_proj: mat4x4<f32>,
    light_view_proj: mat4x4<f32>,
    // Camera-to-world rotation in the upper 3x3, camera centre in the last column.
    cam_to_world: mat4x4<f32>,
    // x: focal (px), y: cx, z: cy (full-image pixels), w: ground-matte down-scale (1 or 2)
    intrinsics: vec4<f32>,
    // x0, y0 of the rendered rectangle in full-image pixels, its width, height
    rect: vec4<f32>,
    // x0, y0 of the props' own rectangle (the forward pass's target, inside `rect`) relative
    // to `rect`'s corner, its width, height (view_proj maps it to the forward pass's clip space)
    prop_rect: vec4<f32>,
    // unit vector toward the sun, w: sun intensity
    sun_dir: vec4<f32>,
    // linear ambient rgb, w: unused
    ambient: vec4<f32>,
    // x: 1 / shadow-map size, y: receiver depth bias, z: penumbra radius (texels) per unit of
    // light depth behind the blocker (PCSS), w: the sun's share of the ground's light (the
    // opacity of a full sun shadow)
    shadow: vec4<f32>,
    // x: number of footprints, y: contact-shadow strength, z: the share of the hidden sky's
    // light the ground loses (the occluders reflect the rest back from the ground), w: number of
    // `shaded` rectangles (0: the ground pass shades the whole frame's rectangle)
    counts: vec4<f32>,
    // the sunlit ground's radiance (linear rgb, bounced onto the props), w: unused
    ground: vec4<f32>,
    // gains on the props' radiance: the photo's exposure times its white balance, w: unused
    exposure: vec4<f32>,
    // the ambient light's E/π as spherical harmonics of order <= 2 (rgb; basis order
    // 1; y, z, x; xy, yz, 3y^2 - 1, xz, x^2 - z^2; src/lighting/environment.rs), w: unused
    sh: array<vec4<f32>, 9>,
    footprints: array<Footprint, 32>,
    // Per instance, the full-image rectangle [x0, y0, x1, y1] its shadow and contact shadow can
    // reach (src/render/encode.rs `shaded_rects`): the ground elsewhere is not shaded.
    shaded: array<vec4<f32>, 32>,
};

@group(0) @binding(0) var<uniform> globals: Globals;
@group(0) @binding(1) var shadow_map: texture_depth_2d;
@group(0) @binding(2) var shadow_sampler: sampler_comparison;

struct InstanceIn {
    @location(3) model_0: vec4<f32>,
    @location(4) model_1: vec4<f32>,
    @location(5) model_2: vec4<f32>,
    @location(6) model_3: vec4<f32>,
    @location(7) normal_0: vec4<f32>,
    @location(8) normal_1: vec4<f32>,
    @location(9) normal_2: vec4<f32>,
};

// The ambient light reaching a diffuse surface of unit normal `n` (E/π, linear rgb), from the
// spherical harmonics in `globals.sh`.
fn ambient_irradiance(n: vec3<f32>) -> vec3<f32> {
    var e = globals.sh[0].rgb * 0.2820948;
    e = e + globals.sh[1].rgb * (0.4886025 * n.y);
    e = e + globals.sh[2].rgb * (0.4886025 * n.z);
    e = e + globals.sh[3].rgb * (0.4886025 * n.x);
    e = e + globals.sh[4].rgb * (1.0925484 * n.x * n.y);
    e = e + globals.sh[5].rgb * (1.0925484 * n.y * n.z);
    e = e + globals.sh[6].rgb * (0.3153916 * (3.0 * n.y * n.y - 1.0));
    e = e + globals.sh[7].rgb * (1.0925484 * n.x * n.z);
    e = e + globals.sh[8].rgb * (0.5462742 * (n.x * n.x - n.z * n.z));
    return max(e, vec3<f32>(0.0));
}

fn instance_model(i: InstanceIn) -> mat4x4<f32> {
    return mat4x4<f32>(i.model_0, i.model_1, i.model_2, i.model_3);
}

fn instance_normal(i: InstanceIn) -> mat3x3<f32> {
    return mat3x3<f32>(i.normal_0.xyz, i.normal_1.xyz, i.normal_2.xyz);
}

// Widest penumbra and blocker search (shadow-map texels); MAX_PENUMBRA_TEXELS in encode.rs.
const MAX_PENUMBRA_TEXELS: f32 = 256.0;
// Samples of the blocker search and of the filter, on a Vogel (golden-angle) disc.
const BLOCKER_SAMPLES: i32 = 16;
const FILTER_SAMPLES: i32 = 32;
const GOLDEN_ANGLE: f32 = 2.39996323;

// Sample k of n on a unit Vogel disc (radius sqrt((k + 0.5) / n), angle k · GOLDEN_ANGLE plus a
// turn): evenly spread at any n, and a different turn per pixel trades the regular pattern of a
// fixed kernel for fine noise. `dir` is the unit direction of sample k; the next sample's is
// `vogel_step(dir)` (one rotation by the golden angle instead of a cos and a sin per sample).
fn vogel(k: i32, n: i32, dir: vec2<f32>) -> vec2<f32> {
    return sqrt((f32(k) + 0.5) / f32(n)) * dir;
}

fn vogel_step(dir: vec2<f32>) -> vec2<f32> {
    let c = cos(GOLDEN_ANGLE);
    let s = sin(GOLDEN_ANGLE);
    return vec2<f32>(c * dir.x - s * dir.y, s * dir.x + c * dir.y);
}

// Interleaved gradient noise (Jimenez 2014) of a pixel position, in [0, 1).
fn pixel_noise(p: vec2<f32>) -> f32 {
    return fract(52.9829189 * fract(dot(p, vec2<f32>(0.06711056, 0.00583715))));
}

// Fraction of sunlight reaching world point `p` (1 = lit), from the shadow map with PCSS: the
// blockers' mean depth in the region that can shade `p` sets the penumbra, which widens with the
// distance from the occluder as a sun disc of the lighting's angular size casts it. `pixel` turns
// the sampling discs.
fn sun_visibility(p: vec3<f32>, bias: f32, pixel: vec2<f32>) -> f32 {
    let clip = globals.light_view_proj * vec4<f32>(p, 1.0);
    let ndc = clip.xyz / clip.w;
    let uv = vec2<f32>(0.5 * ndc.x + 0.5, 0.5 - 0.5 * ndc.y);
    if (uv.x < 0.0 || uv.x > 1.0 || uv.y < 0.0 || uv.y > 1.0) {
        return 1.0;
    }
    let depth = clamp(ndc.z - bias, 0.0, 1.0);
    let texel = globals.shadow.x;
    let per_depth = globals.shadow.z;
    let phi = 6.2831853 * pixel_noise(pixel);
    // Blocker search over the region an occluder of this receiver can be in.
    let size = vec2<i32>(textureDimensions(shadow_map));
    let centre = uv / texel;
    let search = clamp(depth * per_depth, 1.0, MAX_PENUMBRA_TEXELS);
    var blockers = 0.0;
    var blocker_depth = 0.0;
    var dir = vec2<f32>(cos(phi), sin(phi));
    for (var k = 0; k < BLOCKER_SAMPLES; k = k + 1) {
        let o = vogel(k, BLOCKER_SAMPLES, dir) * search;
        dir = vogel_step(dir);
        let c = clamp(vec2<i32>(centre + o), vec2<i32>(0), size - 1);
        let d = textureLoad(shadow_map, c, 0);
        if (d < depth) {
            blockers = blockers + 1.0;
            blocker_depth = blocker_depth + d;
        }
    }
    if (blockers == 0.0) {
        return 1.0;
    }
    let radius = clamp((depth - blocker_depth / blockers) * per_depth, 1.0, MAX_PENUMBRA_TEXELS);
    // Bilinear comparison taps over the penumbra disc (PCF).
    var sum = 0.0;
    dir = vec2<f32>(cos(phi + 1.0), sin(phi + 1.0));
    for (var k = 0; k < FILTER_SAMPLES; k = k + 1) {
        let o = vogel(k, FILTER_SAMPLES, dir) * (radius * texel);
        dir = vogel_step(dir);
        sum = sum + textureSampleCompareLevel(shadow_map, shadow_sampler, uv + o, depth);
    }
    return sum / f32(FILTER_SAMPLES);
}

// Strength of the footprint contact shadow (the props without an occlusion map) at contact
// strength 1: a box's occlusion is strongest at its foot and fades over the radius.
const FOOTPRINT_CONTACT_STRENGTH: f32 = 0.45;

// Contact shadow of the props without an occlusion map (ambient occlusion of the ground under
// them) at ground point (x, z): 0 = no occlusion. Falls off smoothly from each prop's footprint
// over its radius.
fn contact_occlusion(xz: vec2<f32>) -> f32 {
    var keep = 1.0;
    let n = u32(globals.counts.x);
    for (var k = 0u; k < min(n, MAX_FOOTPRINTS); k = k + 1u) {
        let fp = globals.footprints[k];
        if (fp.params.y > 0.0) {
            continue;
        }
        let d = xz - fp.centre_u.xy;
        let a = abs(vec2<f32>(dot(d, fp.centre_u.zw), dot(d, fp.v_half.xy))) - fp.v_half.zw;
        let outside = length(max(a, vec2<f32>(0.0)));
        let r = max(fp.params.x, 1e-4);
        let occ = 1.0 - smoothstep(0.0, r, outside);
        keep = keep * (1.0 - FOOTPRINT_CONTACT_STRENGTH * globals.counts.y * occ * occ);
    }
    return 1.0 - keep;
}
