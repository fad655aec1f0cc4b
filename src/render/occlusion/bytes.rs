//! The occlusion map as bytes, for the on-disk cache of derived prop data (`crate::io::cache`):
//! the key of a prop's map ([`OcclusionMap::cache_key`]: everything [`occlusion_map`] reads of the
//! prop, and the method's constants) and the map's own bytes ([`OcclusionMap::to_bytes`],
//! [`OcclusionMap::from_bytes`], which refuses anything but a whole, well-formed map of this
//! format).
//!
//! # Format
//! Little-endian: [`MAGIC`], the 64-byte hex key, `centre.x, centre.y, half_side, albedo` (f32),
//! the map side `n` (u32, [`MAP_SIZE`]) and its `n²` texels (f32); then a byte, 1 if a sky volume
//! follows: its three sizes (u32), `min` and `max` (3 × f32 each) and its texels (4 × f32 each).
//! The floats are stored bit for bit, so a cached map is the computed one exactly.

use glam::{Vec2, Vec3};

#[cfg(doc)]
use super::occlusion_map;
use super::{
    mean_albedo, OcclusionMap, SkyVolume, BINS, DIRECTIONS, MAP_SIZE, MARGIN_FRACTION,
    MAX_TRIANGLE_SPLITS, SKY_RAYS, SKY_VOLUME_TEXELS, SLICES,
};
use crate::prop::Prop;

/// First bytes of a cached map. Its version must change whenever the method that makes the
/// map changes in a way its constants (hashed into the key) do not show.
pub const MAGIC: &[u8; 8] = b"SVMOCC01";
/// Largest sky volume side accepted from a file ([`SKY_VOLUME_TEXELS`] along the longest side;
/// the others are at most as many).
const MAX_SKY_SIDE: usize = 4 * SKY_VOLUME_TEXELS;

impl OcclusionMap {
    /// The cache key of `prop`'s map: the SHA-256 of this crate's version, the method's
    /// constants, the prop's mean albedo and every primitive's positions and indices (all that
    /// [`occlusion_map`] reads).
    pub fn cache_key(prop: &Prop) -> String {
        let constants: Vec<u8> = [
            MAP_SIZE as u64,
            u64::from(MARGIN_FRACTION.to_bits()),
            DIRECTIONS as u64,
            u64::from(BINS),
            u64::from(SLICES),
            SKY_VOLUME_TEXELS as u64,
            SKY_RAYS as u64,
            MAX_TRIANGLE_SPLITS as u64,
        ]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
        let albedo = mean_albedo(prop).to_bits().to_le_bytes();
        let mut parts: Vec<&[u8]> = vec![
            MAGIC,
            env!("CARGO_PKG_VERSION").as_bytes(),
            &constants,
            &albedo,
        ];
        for prim in &prop.primitives {
            parts.push(bytemuck::cast_slice(&prim.positions));
            parts.push(bytemuck::cast_slice(&prim.indices));
        }
        crate::io::cache::key(&parts)
    }

    /// The map's bytes under `key` (see the module doc).
    pub fn to_bytes(&self, key: &str) -> Vec<u8> {
        let mut out = Vec::with_capacity(96 + 4 * self.data.len());
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(key.as_bytes());
        for v in [self.centre.x, self.centre.y, self.half_side, self.albedo] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&(MAP_SIZE as u32).to_le_bytes());
        for v in &self.data {
            out.extend_from_slice(&v.to_le_bytes());
        }
        match &self.sky {
            None => out.push(0),
            Some(s) => {
                out.push(1);
                for v in s.size {
                    out.extend_from_slice(&(v as u32).to_le_bytes());
                }
                for v in s.min.to_array().into_iter().chain(s.max.to_array()) {
                    out.extend_from_slice(&v.to_le_bytes());
                }
                for t in &s.data {
                    for v in t {
                        out.extend_from_slice(&v.to_le_bytes());
                    }
                }
            }
        }
        out
    }

    /// The map stored in `bytes` under `key`, or `None` if they are anything else: another
    /// format or key, a map of another size, a torn or padded file, a float that is not finite.
    pub fn from_bytes(bytes: &[u8], key: &str) -> Option<Self> {
        let mut r = Reader { bytes, at: 0 };
        if r.take(MAGIC.len())? != MAGIC || r.take(key.len())? != key.as_bytes() {
            return None;
        }
        let [cx, cz, half_side, albedo] = [r.f32()?, r.f32()?, r.f32()?, r.f32()?];
        if r.u32()? as usize != MAP_SIZE {
            return None;
        }
        let data = r.f32s(MAP_SIZE * MAP_SIZE)?;
        let sky = match r.take(1)?[0] {
            0 => None,
            1 => {
                let size = [r.u32()?, r.u32()?, r.u32()?].map(|v| v as usize);
                if size.iter().any(|&v| !(2..=MAX_SKY_SIDE).contains(&v)) {
                    return None;
                }
                let min = Vec3::new(r.f32()?, r.f32()?, r.f32()?);
                let max = Vec3::new(r.f32()?, r.f32()?, r.f32()?);
                let flat = r.f32s(4 * size.iter().product::<usize>())?;
                let data = flat
                    .chunks_exact(4)
                    .map(|t| [t[0], t[1], t[2], t[3]])
                    .collect();
                Some(SkyVolume {
                    size,
                    data,
                    min,
                    max,
                })
            }
            _ => return None,
        };
        (r.at == bytes.len()).then_some(Self {
            data,
            centre: Vec2::new(cx, cz),
            half_side,
            albedo,
            sky,
        })
    }
}

/// A cursor over the bytes of a cached map.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.at.checked_add(n)?;
        let s = self.bytes.get(self.at..end)?;
        self.at = end;
        Some(s)
    }

    fn u32(&mut self) -> Option<u32> {
        Some(u32::from_le_bytes(self.take(4)?.try_into().ok()?))
    }

    fn f32(&mut self) -> Option<f32> {
        let v = f32::from_le_bytes(self.take(4)?.try_into().ok()?);
        v.is_finite().then_some(v)
    }

    fn f32s(&mut self, n: usize) -> Option<Vec<f32>> {
        let raw = self.take(n.checked_mul(4)?)?;
        let v: Vec<f32> = raw
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        v.iter().all(|x| x.is_finite()).then_some(v)
    }
}

#[cfg(test)]
mod tests {
    use super::super::occlusion_map;
    use super::*;
    use crate::prop::{Material, Primitive};

    fn cube(size: f32) -> Prop {
        let mut positions = Vec::new();
        for i in 0..8u32 {
            positions.push([
                size * (i & 1) as f32,
                size * (i >> 1 & 1) as f32,
                size * (i >> 2 & 1) as f32,
            ]);
        }
        let indices = vec![
            0, 1, 3, 0, 3, 2, 4, 6, 7, 4, 7, 5, 0, 4, 5, 0, 5, 1, 2, 3, 7, 2, 7, 6, 0, 2, 6, 0, 6,
            4, 1, 5, 7, 1, 7, 3,
        ];
        Prop {
            primitives: vec![Primitive {
                normals: vec![[0.0, 1.0, 0.0]; positions.len()],
                uvs: vec![[0.0, 0.0]; positions.len()],
                positions,
                indices,
                base_color: [0.6, 0.5, 0.4, 1.0],
                texture: None,
                material: Material::default(),
            }],
        }
    }

    #[test]
    fn a_map_comes_back_bit_for_bit_and_nothing_else_is_taken() {
        let prop = cube(0.5);
        let map = occlusion_map(&prop).expect("a cube has a map");
        assert!(map.sky.is_some());
        let key = OcclusionMap::cache_key(&prop);
        let bytes = map.to_bytes(&key);
        assert_eq!(OcclusionMap::from_bytes(&bytes, &key), Some(map.clone()));
        // Another prop has another key, and a file under another key is not taken.
        let other = OcclusionMap::cache_key(&cube(0.6));
        assert_ne!(other, key);
        assert_eq!(OcclusionMap::from_bytes(&bytes, &other), None);
        // Torn, padded, foreign or damaged files are refused.
        assert_eq!(
            OcclusionMap::from_bytes(&bytes[..bytes.len() - 1], &key),
            None
        );
        let mut padded = bytes.clone();
        padded.push(0);
        assert_eq!(OcclusionMap::from_bytes(&padded, &key), None);
        let mut foreign = bytes.clone();
        foreign[0] ^= 1;
        assert_eq!(OcclusionMap::from_bytes(&foreign, &key), None);
        let mut nan = bytes.clone();
        let at = MAGIC.len() + key.len() + 16 + 4;
        nan[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
        assert_eq!(OcclusionMap::from_bytes(&nan, &key), None);
        assert_eq!(OcclusionMap::from_bytes(&[], &key), None);
    }
}
