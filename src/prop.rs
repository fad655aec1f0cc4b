//! 3D props (glTF 2.0 and OBJ) loaded into a renderer-neutral triangle form.
//!
//! # Conventions
//! Positions in the asset's own units (glTF: metres, y up); the scene module scales and places
//! them. Colours in `base_color` are linear RGBA; texture texels are sRGB-encoded RGBA8.

/// An RGBA8 texture, sRGB-encoded, row-major, top row first.
#[derive(Debug, Clone, PartialEq)]
pub struct Texture {
    pub width: u32,
    pub height: u32,
    pub rgba8: Vec<u8>,
}

/// One triangle list with one material.
#[derive(Debug, Clone, PartialEq)]
pub struct Primitive {
    /// Vertex positions (already transformed by the node hierarchy), y up.
    pub positions: Vec<[f32; 3]>,
    /// Unit vertex normals, one per position.
    pub normals: Vec<[f32; 3]>,
    /// Texture coordinates, one per position (zeros when the asset has none).
    pub uvs: Vec<[f32; 2]>,
    /// Triangle indices into the vertex arrays.
    pub indices: Vec<u32>,
    /// Linear RGBA base colour factor (multiplies the texture).
    pub base_color: [f32; 4],
    /// Optional base-colour texture.
    pub texture: Option<Texture>,
}

/// A loaded prop: all its primitives in one common frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Prop {
    pub primitives: Vec<Primitive>,
}
