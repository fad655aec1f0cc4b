//! The sky occlusion of the ground around a prop, from its real geometry: how much of the sky a
//! point on the ground cannot see because the prop is in the way (cosine-weighted, 0 = open
//! sky, 1 = none), computed once per prop on the CPU ([`occlusion_map`]) in the prop's own frame,
//! uploaded with it and sampled by the ground pass for every instance. From the same voxels and
//! that map, the [`SkyVolume`]: how much of the ambient light the prop's own surfaces receive
//! past the prop (under the seat, between the legs), read by the forward pass.
//!
//! # The method
//! The prop's surface is sampled into voxels: a grid over its x/z extent with 32 height slices
//! per cell (a bit mask). For a ground point, 16 directions are marched outwards; a run of
//! occupied slices at distance `r` between heights `lo` and `hi` hides the elevations whose
//! `sin²` lies between `lo²/(lo² + r²)` and `hi²/(hi² + r²)` (a surface seen edge-on hides what
//! lies between its near and far edges, as a closed mesh does): equal steps of
//! `sin² e` are equal shares of a horizontal surface's sky light, so 32 such bins per direction,
//! set as a bit mask, make the union of everything hidden exact up to the bins. Between a chair's
//! legs only the seat hides the zenith; right under a leg everything is hidden.
//!
//! # Conventions
//! Prop frame, y up; heights are measured from the prop's lowest point (its contact with the
//! ground, as [`super::instance`]'s footprints); the lowest slice counts as standing on it. The map is square, centred on the prop's x/z
//! bounds, rows along +z, columns along +x, [`MAP_SIZE`] texels per side, values 0..1.

use glam::{Vec2, Vec3};

use crate::prop::Prop;

mod bytes;

/// Texels per side of the occlusion map (a 1 m chair: ~1.5 cm texels).
pub const MAP_SIZE: usize = 96;
/// The map reaches this far beyond the prop's footprint, as a fraction of its height: beyond it
/// a chair hides under ~2 % of the sky from the ground (a path tracer's contact shadow fades to
/// the same), too faint to draw over whatever stands there.
pub const MARGIN_FRACTION: f32 = 0.35;
/// Directions marched from each ground point.
const DIRECTIONS: usize = 16;
/// Bins of sin²(elevation) per direction (bits of a u32).
const BINS: u32 = 32;

/// A prop's ground occlusion map.
#[derive(Debug, Clone, PartialEq)]
pub struct OcclusionMap {
    /// Texels, row-major (rows along +z), 0..1.
    pub data: Vec<f32>,
    /// Centre of the covered square (prop frame x, z).
    pub centre: Vec2,
    /// Half its side (prop frame units).
    pub half_side: f32,
    /// The prop's mean albedo (linear luminance, area-weighted): what the occluding surfaces
    /// reflect back onto the ground of the light the ground sends up to them.
    pub albedo: f32,
    /// The sky the prop hides from its own surfaces ([`SkyVolume`]); `None` for a prop
    /// without occupied voxels.
    pub sky: Option<SkyVolume>,
}

/// The ambient light a point near the prop receives, against the open ground's, as a volume
/// over the prop's bounds (prop frame): per texel `[bx, by, bz, a]`, the visibility of the
/// surroundings for a surface of normal `n` there being `a + b · n` (clamped to 0..1). It is
/// the order-1 spherical-harmonic projection of what rays from the texel meet, convolved with
/// the cosine lobe (Ramamoorthi & Hanrahan 2001: the order-1 band's cosine factor is 2/3 of
/// the constant's, so `a` = the mean and `b` = 2 × the direction-weighted mean over the
/// sphere): 1 for the open sky, 1 − the ground's contact shadow for the ground (its sky light
/// there), the prop's albedo for its own surfaces (lit, as the ground's occluders are, like
/// the open).
#[derive(Debug, Clone, PartialEq)]
pub struct SkyVolume {
    /// Texels per axis (x, y, z).
    pub size: [usize; 3],
    /// Row-major, x fastest, then y, then z.
    pub data: Vec<[f32; 4]>,
    /// The covered box (prop frame).
    pub min: Vec3,
    pub max: Vec3,
}

/// Texels of the sky volume along the prop's longest side (a 1 m chair: ~4 cm texels, the
/// scale of its legs and rails).
pub const SKY_VOLUME_TEXELS: usize = 24;
/// Rays per sky-volume texel, Fibonacci-spread over the sphere.
const SKY_RAYS: usize = 64;

/// Area-weighted mean luminance of the prop's base colour (times its texture's mean).
pub fn mean_albedo(prop: &Prop) -> f32 {
    let lut = crate::color::decode_lut();
    let (mut sum, mut area) = (0.0f64, 0.0f64);
    for prim in &prop.primitives {
        let tex = prim.texture.as_ref().map_or([1.0f32; 3], |t| {
            let mut m = [0.0f64; 3];
            let px = t.rgba8.chunks_exact(4);
            let n = px.len().max(1) as f64;
            for p in px {
                for c in 0..3 {
                    m[c] += f64::from(lut[p[c] as usize]);
                }
            }
            m.map(|v| (v / n) as f32)
        });
        let c = [0, 1, 2].map(|k| prim.base_color[k] * tex[k]);
        let lum = f64::from(crate::lighting::sky::luminance(c));
        let mut a = 0.0f64;
        for t in prim.indices.chunks_exact(3) {
            let v = |i: u32| Vec3::from(prim.positions[i as usize]);
            a += f64::from((v(t[1]) - v(t[0])).cross(v(t[2]) - v(t[0])).length()) * 0.5;
        }
        sum += lum * a;
        area += a;
    }
    if area > 0.0 {
        (sum / area) as f32
    } else {
        0.0
    }
}

/// Height slices of the voxel grid (bits of a u32 per cell), over the prop's height.
const SLICES: u32 = 32;

/// The prop as voxels: per cell of the x/z grid, a bit mask of the occupied height slices.
struct Voxels {
    n: usize,
    origin: Vec2,
    cell: f32,
    /// Height of one slice.
    dz: f32,
    mask: Vec<u32>,
}

impl Voxels {
    fn cell_of(&self, x: f32, z: f32) -> Option<usize> {
        // `u` lies in [0, n) exactly when its floor lies in 0..n, and for such `u` the cast's
        // truncation is the floor: the cell of the floors without calling `floorf` (a libm call
        // on baseline x86-64, ~10 % of a prop's occlusion-map time; the ray marches call this
        // at every step). NaN fails the test as it failed the floors'.
        let n = self.n as f32;
        let u = (x - self.origin.x) / self.cell;
        let v = (z - self.origin.y) / self.cell;
        (u >= 0.0 && v >= 0.0 && u < n && v < n).then(|| v as usize * self.n + u as usize)
    }

    /// The x/z rectangle (prop frame, `[min, max]`) of the occupied cells, grown by one cell so
    /// that a ray clipped to it visits every occupied cell it would visit unclipped; `None` when
    /// no cell is occupied.
    fn occupied_bounds(&self) -> Option<[Vec2; 2]> {
        let (mut lo, mut hi) = ((usize::MAX, usize::MAX), (0usize, 0usize));
        for (k, m) in self.mask.iter().enumerate() {
            if *m != 0 {
                let (i, j) = (k % self.n, k / self.n);
                lo = (lo.0.min(i), lo.1.min(j));
                hi = (hi.0.max(i), hi.1.max(j));
            }
        }
        (lo.0 != usize::MAX).then(|| {
            let at = |i: usize, j: usize| self.origin + Vec2::new(i as f32, j as f32) * self.cell;
            [
                at(lo.0, lo.1) - Vec2::splat(self.cell),
                at(hi.0 + 1, hi.1 + 1) + Vec2::splat(self.cell),
            ]
        })
    }

    /// The share of the sky (0..1) hidden from the ground at the centre of cell `(i, j)`: each of
    /// `dirs` marched outwards in steps of one cell, up to `max_steps`, over the cells the ray
    /// crosses inside `occupied` (the cells outside it are empty and hide nothing).
    fn sky_hidden(
        &self,
        i: usize,
        j: usize,
        dirs: &[Vec2],
        occupied: &[Vec2; 2],
        max_steps: usize,
    ) -> f32 {
        let k = j * self.n + i;
        // Inside something that stands on the ground (a leg): nothing of the sky is seen.
        if self.mask[k] & 1 != 0 {
            return 1.0;
        }
        let p = self.origin + Vec2::new(i as f32 + 0.5, j as f32 + 0.5) * self.cell;
        let mut hidden = 0u32;
        for d in dirs {
            let Some((s0, s1)) = ray_steps(p, *d, occupied, self.cell, max_steps) else {
                continue;
            };
            let mut bits = 0u32;
            for s in s0..s1 {
                let r = (s as f32 + 0.5) * self.cell;
                let q = p + *d * r;
                let Some(c) = self.cell_of(q.x, q.y) else {
                    break;
                };
                // Each run of occupied slices hides the elevations between its ends.
                let mut m = self.mask[c];
                while m != 0 {
                    let start = m.trailing_zeros();
                    let len = (!(m >> start)).trailing_zeros();
                    let (lo, hi) = (start as f32 * self.dz, (start + len) as f32 * self.dz);
                    bits |= hidden_bits(lo, hi, r);
                    m &= if start + len >= 32 {
                        0
                    } else {
                        u32::MAX << (start + len)
                    };
                }
                if bits == u32::MAX {
                    break;
                }
            }
            hidden += bits.count_ones();
        }
        hidden as f32 / (DIRECTIONS as u32 * BINS) as f32
    }

    /// Mark the surface of a triangle: points on it at most half a cell (and half a slice)
    /// apart, so that horizontal, slanted and vertical faces all fill their voxels.
    fn triangle(&mut self, a: Vec3, b: Vec3, c: Vec3) {
        let step = 0.5 * self.cell.min(self.dz);
        let longest = (b - a).length().max((c - b).length()).max((a - c).length());
        let k = ((longest / step).ceil() as usize).clamp(1, MAX_TRIANGLE_SPLITS);
        for i in 0..=k {
            for j in 0..=(k - i) {
                let (u, v) = (i as f32 / k as f32, j as f32 / k as f32);
                let p = a + (b - a) * u + (c - a) * v;
                if let Some(cell) = self.cell_of(p.x, p.z) {
                    let s = ((p.y / self.dz).floor().max(0.0) as u32).min(SLICES - 1);
                    self.mask[cell] |= 1 << s;
                }
            }
        }
    }
}

/// A triangle is sampled at most this many steps along each edge (a prop's huge ground plate
/// would otherwise take millions of samples; its cells are filled at this density).
const MAX_TRIANGLE_SPLITS: usize = 512;

/// At most this many threads make one map (the rows split evenly; more gain little on a map of
/// [`MAP_SIZE`] rows).
const MAX_THREADS: usize = 4;

/// The steps `s0..s1` (of `max_steps`, the sample at `s` lying `(s + 0.5) · cell` along `d`
/// from `p`) whose samples can fall inside the rectangle `box_` (`[min, max]`); `None` when none
/// can.
fn ray_steps(
    p: Vec2,
    d: Vec2,
    box_: &[Vec2; 2],
    cell: f32,
    max_steps: usize,
) -> Option<(usize, usize)> {
    let (mut t0, mut t1) = (0.0f32, f32::INFINITY);
    for (o, v, lo, hi) in [
        (p.x, d.x, box_[0].x, box_[1].x),
        (p.y, d.y, box_[0].y, box_[1].y),
    ] {
        if v.abs() < 1e-9 {
            if o < lo || o > hi {
                return None;
            }
        } else {
            let (a, b) = ((lo - o) / v, (hi - o) / v);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
    }
    if t1 < t0 {
        return None;
    }
    // Sample s lies at t = (s + 0.5) · cell: the first at or after t0, the last at or before t1
    // (one step of slack each way for rounding).
    let s0 = floor_nonneg((t0 / cell - 0.5).max(0.0)).saturating_sub(1);
    let s1 = if t1.is_finite() {
        (ceil_nonneg((t1 / cell - 0.5).max(0.0)) + 2).min(max_steps)
    } else {
        max_steps
    };
    (s0 < s1).then_some((s0, s1))
}

/// `x.floor() as usize` for `x` ≥ 0 (and NaN: 0): the cast's truncation is the floor of a
/// non-negative number. Baseline x86-64 has no rounding instruction, so `f32::floor` is a call
/// into libm; the ray marches below round at every step.
#[inline]
fn floor_nonneg(x: f32) -> usize {
    x as usize
}

/// `x.ceil() as usize` for `x` ≥ 0 (and NaN: 0), without libm's `ceilf` (see [`floor_nonneg`]):
/// the truncation, one more where it fell short of `x` (an `f32` above 2²⁴ is an integer and
/// casts exactly; the cast saturates).
#[inline]
fn ceil_nonneg(x: f32) -> usize {
    let t = x as usize;
    t.saturating_add(usize::from((t as f32) < x))
}

/// The sky bins (of [`BINS`]) hidden by a column from `lo` to `hi` at horizontal distance `r`.
fn hidden_bits(lo: f32, hi: f32, r: f32) -> u32 {
    let s2 = |h: f32| h * h / (h * h + r * r);
    let b = BINS as f32;
    let first = (floor_nonneg(s2(lo.max(0.0)) * b) as u32).min(BINS - 1);
    let last = ((ceil_nonneg(s2(hi.max(0.0)) * b) as u32).saturating_sub(1)).clamp(first, BINS - 1);
    let width = last - first + 1;
    let ones = if width >= 32 {
        u32::MAX
    } else {
        (1u32 << width) - 1
    };
    ones << first
}

/// The prop's voxels over the map's square (see the module doc), with the square's centre and
/// half side; `None` for a prop without triangles or without height.
fn voxelize(prop: &Prop) -> Option<(Voxels, Vec2, f32)> {
    let b = prop.bounds()?;
    let height = b.size().y;
    if !(height.is_finite() && height > 0.0) {
        return None;
    }
    let margin = MARGIN_FRACTION * height;
    let centre = Vec2::new(0.5 * (b.min.x + b.max.x), 0.5 * (b.min.z + b.max.z));
    let half_side = 0.5 * b.size().x.max(b.size().z) + margin;
    let n = MAP_SIZE;
    let mut vox = Voxels {
        n,
        origin: centre - Vec2::splat(half_side),
        cell: 2.0 * half_side / n as f32,
        dz: height / SLICES as f32,
        mask: vec![0; n * n],
    };
    let base = b.min.y;
    for prim in &prop.primitives {
        let p = |i: u32| {
            let v = prim.positions[i as usize];
            Vec3::new(v[0], v[1] - base, v[2])
        };
        for t in prim.indices.chunks_exact(3) {
            vox.triangle(p(t[0]), p(t[1]), p(t[2]));
        }
    }
    Some((vox, centre, half_side))
}

/// The 16 march directions, evenly spread (half a step off the axes).
fn directions() -> Vec<Vec2> {
    (0..DIRECTIONS)
        .map(|k| {
            let a = std::f32::consts::TAU * (k as f32 + 0.5) / DIRECTIONS as f32;
            Vec2::new(a.cos(), a.sin())
        })
        .collect()
}

/// The ground occlusion map of `prop` (see the module doc); `None` for a prop without triangles
/// or without height.
pub fn occlusion_map(prop: &Prop) -> Option<OcclusionMap> {
    let (vox, centre, half_side) = voxelize(prop)?;
    let n = vox.n;
    let dirs = directions();
    let max_steps = (2.0 * half_side / vox.cell).ceil() as usize;
    let mut data = vec![0.0f32; n * n];
    // Nothing occupied (a prop of degenerate triangles): nothing hides the sky.
    if let Some(occupied) = vox.occupied_bounds() {
        // Rows are independent: split them over the cores (the map is made once per prop, on
        // the render's critical path).
        let threads = std::thread::available_parallelism().map_or(1, |t| t.get().min(MAX_THREADS));
        let rows_per = n.div_ceil(threads);
        std::thread::scope(|scope| {
            for (c, chunk) in data.chunks_mut(rows_per * n).enumerate() {
                let (vox, dirs, occupied) = (&vox, &dirs, &occupied);
                scope.spawn(move || {
                    for (k, v) in chunk.iter_mut().enumerate() {
                        let (j, i) = (c * rows_per + k / n, k % n);
                        *v = vox.sky_hidden(i, j, dirs, occupied, max_steps);
                    }
                });
            }
        });
    }
    let albedo = mean_albedo(prop);
    let sky = sky_volume(&vox, &data, albedo, prop);
    Some(OcclusionMap {
        data,
        centre,
        half_side,
        albedo,
        sky,
    })
}

/// `SKY_RAYS` directions evenly spread over the sphere (a Fibonacci lattice).
fn sphere_directions() -> Vec<Vec3> {
    let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
    (0..SKY_RAYS)
        .map(|k| {
            let y = 1.0 - 2.0 * (k as f32 + 0.5) / SKY_RAYS as f32;
            let r = (1.0 - y * y).max(0.0).sqrt();
            let a = golden * k as f32;
            Vec3::new(r * a.cos(), y, r * a.sin())
        })
        .collect()
}

/// The sky volume of a prop (see [`SkyVolume`]) from its voxels and its ground occlusion map
/// (`ground`: [`OcclusionMap::data`] over the voxels' square); `None` for a prop without
/// bounds.
fn sky_volume(vox: &Voxels, ground: &[f32], albedo: f32, prop: &Prop) -> Option<SkyVolume> {
    let b = prop.bounds()?;
    let base = b.min.y;
    let size_v = b.size();
    let longest = size_v.max_element();
    if !(longest.is_finite() && longest > 0.0) {
        return None;
    }
    let texel = longest / SKY_VOLUME_TEXELS as f32;
    let size = [size_v.x, size_v.y, size_v.z].map(|s| ((s / texel).ceil() as usize).max(2));
    // The volume's texel centres span the bounds (its edges half a texel outside).
    let min = b.min;
    let max = b.max;
    let height = vox.dz * SLICES as f32;
    let dirs = sphere_directions();
    // Three steps per two voxels: a ray crosses no voxel unseen but at a corner.
    let step = 0.75 * vox.cell.min(vox.dz);
    // A ray leaves the surface it starts on (within a texel of it) before it can be blocked:
    // the texels sampled just off a surface must not see that surface itself.
    let skip = texel;
    let ground_at = |x: f32, z: f32| -> f32 { vox.cell_of(x, z).map_or(0.0, |c| ground[c]) };
    let occupied = |q: Vec3| -> bool {
        if q.y < 0.0 || q.y >= height {
            return false;
        }
        let s = ((q.y / vox.dz) as u32).min(SLICES - 1);
        vox.cell_of(q.x, q.z)
            .is_some_and(|c| vox.mask[c] >> s & 1 != 0)
    };
    let [occ_lo, occ_hi] = vox.occupied_bounds()?;
    // Distance along `d` from `p` (inside the box) to where it leaves the occupied cells' box.
    let exit = |p: Vec3, d: Vec3| -> f32 {
        let mut t = f32::INFINITY;
        for (o, v, lo, hi) in [
            (p.x, d.x, occ_lo.x, occ_hi.x),
            (p.y, d.y, 0.0, height),
            (p.z, d.z, occ_lo.y, occ_hi.y),
        ] {
            if v > 1e-9 {
                t = t.min((hi - o) / v);
            } else if v < -1e-9 {
                t = t.min((lo - o) / v);
            }
        }
        t.max(0.0)
    };
    let texel_of = |k: usize| -> [f32; 4] {
        let (i, j, l) = (
            k % size[0],
            (k / size[0]) % size[1],
            k / (size[0] * size[1]),
        );
        let f = |t: usize, m: usize, lo: f32, hi: f32| lo + (hi - lo) * t as f32 / (m - 1) as f32;
        let p = Vec3::new(
            f(i, size[0], min.x, max.x),
            f(j, size[1], min.y, max.y) - base,
            f(l, size[2], min.z, max.z),
        );
        let (mut a, mut bsum) = (0.0f32, Vec3::ZERO);
        for d in &dirs {
            // Where the ray meets the ground (none upwards) and what it sees there.
            let t_ground = if d.y < 0.0 { -p.y / d.y } else { f32::INFINITY };
            let t_end = t_ground.min(exit(p, *d));
            let mut v = if t_ground.is_finite() {
                let g = p + *d * t_ground;
                1.0 - ground_at(g.x, g.z)
            } else {
                1.0
            };
            let mut t = skip;
            while t < t_end {
                if occupied(p + *d * t) {
                    v = albedo;
                    break;
                }
                t += step;
            }
            a += v;
            bsum += *d * v;
        }
        let m = dirs.len() as f32;
        let bv = 2.0 * bsum / m;
        [bv.x, bv.y, bv.z, a / m]
    };
    let count = size[0] * size[1] * size[2];
    let mut data = vec![[0.0f32; 4]; count];
    let threads = std::thread::available_parallelism().map_or(1, |t| t.get().min(MAX_THREADS));
    let per = count.div_ceil(threads);
    std::thread::scope(|scope| {
        for (c, chunk) in data.chunks_mut(per).enumerate() {
            let texel_of = &texel_of;
            scope.spawn(move || {
                for (k, v) in chunk.iter_mut().enumerate() {
                    *v = texel_of(c * per + k);
                }
            });
        }
    });
    Some(SkyVolume {
        size,
        data,
        min,
        max,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounding_without_libm_matches_floor_and_ceil() {
        let mut xs = vec![
            0.0f32,
            -0.0,
            0.5,
            1.0,
            1.5,
            31.999_998,
            32.0,
            16_777_215.5,
            3e9,
            1e30,
        ];
        xs.extend((0..20_000).map(|i| i as f32 * 0.001_7));
        xs.extend([f32::NAN, f32::INFINITY]);
        for x in xs {
            assert_eq!(floor_nonneg(x), x.floor() as usize, "floor {x}");
            assert_eq!(ceil_nonneg(x), x.ceil() as usize, "ceil {x}");
        }
    }
    use crate::prop::Primitive;

    /// A box from `lo` to `hi` (12 triangles).
    fn cuboid(lo: Vec3, hi: Vec3) -> Primitive {
        let c = |i: usize| {
            Vec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            )
            .to_array()
        };
        let positions: Vec<[f32; 3]> = (0..8).map(c).collect();
        let indices = vec![
            0, 1, 3, 0, 3, 2, 4, 6, 7, 4, 7, 5, 0, 4, 5, 0, 5, 1, 2, 3, 7, 2, 7, 6, 0, 2, 6, 0, 6,
            4, 1, 5, 7, 1, 7, 3,
        ];
        Primitive {
            normals: vec![[0.0, 1.0, 0.0]; 8],
            uvs: vec![[0.0; 2]; 8],
            positions,
            indices,
            base_color: [1.0; 4],
            texture: None,
            material: Default::default(),
        }
    }

    fn at(m: &OcclusionMap, x: f32, z: f32) -> f32 {
        let n = MAP_SIZE as f32;
        let i = ((x - m.centre.x + m.half_side) / (2.0 * m.half_side) * n) as usize;
        let j = ((z - m.centre.y + m.half_side) / (2.0 * m.half_side) * n) as usize;
        m.data[j * MAP_SIZE + i]
    }

    #[test]
    fn a_table_hides_more_sky_under_its_legs_than_between_them() {
        // A 0.5 m table: a 0.8 m square top 4 cm thick on four 4 cm legs.
        let mut prims = vec![cuboid(
            Vec3::new(-0.4, 0.46, -0.4),
            Vec3::new(0.4, 0.5, 0.4),
        )];
        for (x, z) in [(-0.36, -0.36), (0.36, -0.36), (-0.36, 0.36), (0.36, 0.36)] {
            prims.push(cuboid(
                Vec3::new(x - 0.02, 0.0, z - 0.02),
                Vec3::new(x + 0.02, 0.46, z + 0.02),
            ));
        }
        let m = occlusion_map(&Prop { primitives: prims }).unwrap();
        let centre = at(&m, 0.0, 0.0);
        let leg = at(&m, 0.36, 0.36);
        let open = at(&m, 0.55, 0.55);
        assert_eq!(leg, 1.0);
        // Under the top: its 0.8 m square at 0.46 m hides sin² e ≥ 0.57 in every direction.
        assert!(centre > 0.3 && centre < 0.6, "{centre}");
        // 0.2 m out from the top's corner: it still hides part of the sky on that side.
        assert!(open < 0.3 && open < centre, "{open}");
        assert!(m.data.iter().all(|v| (0.0..=1.0).contains(v)));
    }

    /// The sky volume's visibility at the texel nearest `p` for normal `n` (as the shader reads
    /// it, without the filtering).
    fn sky_at(v: &SkyVolume, p: Vec3, n: Vec3) -> f32 {
        let q = (p - v.min) / (v.max - v.min);
        let idx =
            |k: usize, q: f32| ((q * (v.size[k] - 1) as f32).round() as usize).min(v.size[k] - 1);
        let (i, j, l) = (idx(0, q.x), idx(1, q.y), idx(2, q.z));
        let t = v.data[(l * v.size[1] + j) * v.size[0] + i];
        (t[3] + Vec3::new(t[0], t[1], t[2]).dot(n)).clamp(0.0, 1.0)
    }

    #[test]
    fn under_a_table_top_gets_less_ambient_light_than_on_it() {
        // A 0.8 m table: a 1 m square top 4 cm thick on four 4 cm legs.
        let mut prims = vec![cuboid(
            Vec3::new(-0.5, 0.76, -0.5),
            Vec3::new(0.5, 0.8, 0.5),
        )];
        for (x, z) in [(-0.46, -0.46), (0.46, -0.46), (-0.46, 0.46), (0.46, 0.46)] {
            prims.push(cuboid(
                Vec3::new(x - 0.02, 0.0, z - 0.02),
                Vec3::new(x + 0.02, 0.76, z + 0.02),
            ));
        }
        for p in &mut prims {
            p.base_color = [0.3, 0.3, 0.3, 1.0];
        }
        let m = occlusion_map(&Prop { primitives: prims }).unwrap();
        let v = m.sky.as_ref().unwrap();
        let top = sky_at(v, Vec3::new(0.0, 0.8, 0.0), Vec3::Y);
        let under = sky_at(v, Vec3::new(0.0, 0.74, 0.0), -Vec3::Y);
        // Under the top: the ground it faces is in the table's contact shadow.
        let floor = 1.0 - at(&m, 0.0, 0.0);
        // The top's upper side sees the open sky (only its own plane in the way).
        assert!(top > 0.9, "{top}");
        assert!(under < 0.8 * top, "{under} vs {top}");
        assert!(
            under < floor + 0.15 && under > 0.5 * floor,
            "{under} vs ground {floor}"
        );
        // Right under the top, facing up: the dark top (albedo 0.3) fills most of its view.
        let below = sky_at(v, Vec3::new(0.0, 0.7, 0.0), Vec3::Y);
        assert!(below < 0.5, "{below}");
        assert!(v.data.iter().all(|t| (0.0..=1.0).contains(&t[3])));
    }

    #[test]
    fn clipping_the_rays_to_the_occupied_cells_changes_nothing() {
        // A stool off the map's centre, so that most rays cross empty margin.
        let prims = vec![
            cuboid(Vec3::new(-0.2, 0.4, -0.1), Vec3::new(0.1, 0.45, 0.2)),
            cuboid(Vec3::new(-0.2, 0.0, -0.1), Vec3::new(-0.17, 0.4, -0.07)),
            cuboid(Vec3::new(0.07, 0.0, 0.17), Vec3::new(0.1, 0.4, 0.2)),
        ];
        let (vox, _, _) = voxelize(&Prop { primitives: prims }).unwrap();
        let dirs = directions();
        let n = vox.n;
        let whole = [vox.origin, vox.origin + Vec2::splat(vox.cell * n as f32)];
        let occupied = vox.occupied_bounds().unwrap();
        assert!(occupied[1].x - occupied[0].x < 0.6 * (whole[1].x - whole[0].x));
        for j in 0..n {
            for i in 0..n {
                assert_eq!(
                    vox.sky_hidden(i, j, &dirs, &occupied, n),
                    vox.sky_hidden(i, j, &dirs, &whole, n),
                    "texel ({i}, {j})"
                );
            }
        }
    }

    #[test]
    fn hidden_bits_cover_the_sin_squared_range() {
        assert_eq!(hidden_bits(0.0, 1e6, 1.0), u32::MAX);
        // A thin slab at the height of its distance hides the bin at sin² = 0.5.
        let b = hidden_bits(1.0, 1.0, 1.0);
        assert_eq!(b.count_ones(), 1);
        assert_eq!(b.trailing_zeros(), 16);
    }
}
