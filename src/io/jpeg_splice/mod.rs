//! A JPEG output spliced into the photo's own JPEG: the blocks the props and their shadows do not
//! touch keep the input's quantised DCT coefficients, so any decoder shows them exactly as it
//! shows the input, and only the touched blocks are coded anew from the composite. (In a photo
//! with subsampled chroma, a decoder's interpolating chroma upsampling also reads one chroma
//! sample across a block's edge, so the pixels within one sample of a new block may change by
//! that blend.)
//!
//! Re-encoding the whole composite (the `jpeg_strips` path) quantises every block a second time:
//! the untouched photo loses a generation (at the input's own quality, ~36–37 dB PSNR) and takes
//! the encoder's 4:4:4 sampling. A splice keeps the input's tables, sampling, restart interval,
//! JFIF/Adobe/ICC segments and file size; the work is one pass of Huffman decoding and coding
//! over the scan plus a forward DCT of the touched blocks.
//!
//! [`splice`] handles what cameras and editors write for photos: one sequential (baseline or
//! extended, 8-bit, Huffman-coded) scan of one (grey) or three (YCbCr) components, any sampling
//! factors that divide the largest, with or without restart markers. Anything else (progressive
//! or arithmetic coding, 12-bit samples, CMYK or Adobe RGB, several scans) is
//! [`SpliceError::Unsupported`], and the caller re-encodes instead. EXIF, XMP and other
//! application segments are dropped, as the re-encode drops them (the EXIF thumbnail would show
//! the photo without the props); a photo stored on its side or mirrored ([`Orientation`]) keeps
//! its blocks as stored, and the output gets an EXIF segment that states only the orientation.
//!
//! # Conventions
//! ITU-T T.81 throughout. Pixels as in [`crate::io`]: `x` right, `y` down; the composite and the
//! `touched` rectangles upright (as the pipeline decodes the photo), the blocks as the file stores
//! them. A block is 8 × 8
//! samples of one component; an MCU is `8·Hmax × 8·Vmax` pixels. Colour: JFIF's YCbCr (BT.601,
//! full range).

mod entropy;
mod parse;

use entropy::{BitReader, BitWriter, HuffSpec};
use image::RgbImage;
use parse::{corrupt, parse, Component, Parsed, APP0, APP1, DHT, EOI, SOI};
use thiserror::Error;

use super::jpeg_quality::ZIGZAG;

/// Why a photo's JPEG cannot take the splice (the caller then re-encodes the composite).
#[derive(Debug, Error)]
pub enum SpliceError {
    #[error("the JPEG is not one the splice handles: {0}")]
    Unsupported(String),
    #[error("the JPEG is corrupt: {0}")]
    Corrupt(String),
    /// A re-coded block needs a symbol the photo's own Huffman tables have no code for (internal:
    /// [`splice`] then codes the scan with tables built for it).
    #[error("the photo's Huffman tables lack a code the new blocks need")]
    MissingCode,
    #[error("the composite is {got_w}×{got_h}, the JPEG {want_w}×{want_h}")]
    Size {
        got_w: u32,
        got_h: u32,
        want_w: u32,
        want_h: u32,
    },
}

/// Quantised DC values span ±2047 (category 11) and AC values ±1023 (category 10) for 8-bit
/// samples (T.81 F.1.2.1, Tables F.1–F.2).
const MAX_DC: f32 = 2047.0;
const MAX_AC: f32 = 1023.0;
/// Samples are level-shifted by 128 before the DCT (T.81 A.3.1).
const LEVEL_SHIFT: f32 = 128.0;
/// JFIF's RGB → YCbCr (BT.601 full range; JFIF 1.02 §7).
const YCBCR: [[f32; 3]; 3] = [
    [0.299, 0.587, 0.114],
    [-0.168_736, -0.331_264, 0.5],
    [0.5, -0.418_688, -0.081_312],
];

/// How the photo is stored relative to the composite (which is upright): the EXIF orientation,
/// 1–8 (TIFF 6.0 / EXIF 2.3 tag 0x0112: 1 as stored, 6 turned 90° clockwise to view, …).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Orientation(u16);

impl Orientation {
    /// As stored (EXIF 1).
    pub const UPRIGHT: Orientation = Orientation(1);

    /// The EXIF value, or `None` outside 1–8.
    pub fn from_exif(v: u16) -> Option<Self> {
        (1..=8).contains(&v).then_some(Self(v))
    }

    /// Where stored pixel `(x, y)` of a `w × h` stored image lands in the upright image (the
    /// `image` crate's `apply_orientation`).
    fn upright(self, x: usize, y: usize, w: usize, h: usize) -> (usize, usize) {
        match self.0 {
            2 => (w - 1 - x, y),
            3 => (w - 1 - x, h - 1 - y),
            4 => (x, h - 1 - y),
            5 => (y, x),
            6 => (h - 1 - y, x),
            7 => (h - 1 - y, w - 1 - x),
            8 => (y, w - 1 - x),
            _ => (x, y),
        }
    }

    /// The upright image's size for a `w × h` stored one.
    fn upright_size(self, w: usize, h: usize) -> (usize, usize) {
        if self.0 >= 5 {
            (h, w)
        } else {
            (w, h)
        }
    }

    /// The upright rectangle `[x0, y0, x1, y1)` a stored one covers.
    fn upright_rect(
        self,
        x0: usize,
        y0: usize,
        x1: usize,
        y1: usize,
        w: usize,
        h: usize,
    ) -> [u32; 4] {
        let (ax, ay) = self.upright(x0, y0, w, h);
        let (bx, by) = self.upright(x1 - 1, y1 - 1, w, h);
        [
            ax.min(bx) as u32,
            ay.min(by) as u32,
            ax.max(bx) as u32 + 1,
            ay.max(by) as u32 + 1,
        ]
    }

    /// An EXIF APP1 segment (marker and length included) that states only this orientation
    /// (TIFF big-endian, IFD0 with the one entry), for an output whose blocks stay as the photo
    /// stores them.
    pub fn exif_segment(self) -> Vec<u8> {
        let mut body = b"Exif\0\0MM\0\x2a\0\0\0\x08".to_vec();
        body.extend_from_slice(&1u16.to_be_bytes()); // one entry
        body.extend_from_slice(&0x0112u16.to_be_bytes()); // Orientation
        body.extend_from_slice(&3u16.to_be_bytes()); // SHORT
        body.extend_from_slice(&1u32.to_be_bytes()); // one value
        body.extend_from_slice(&self.0.to_be_bytes());
        body.extend_from_slice(&[0, 0]); // the value field's padding
        body.extend_from_slice(&0u32.to_be_bytes()); // no next IFD
        let mut seg = vec![0xFF, APP1];
        seg.extend_from_slice(&((body.len() + 2) as u16).to_be_bytes());
        seg.extend_from_slice(&body);
        seg
    }
}

/// The DCT basis, transposed: `[x][u] = C(u)/2 · cos((2x + 1)uπ/16)`, `C(0) = 1/√2` (T.81 A.3.3).
fn basis_t() -> [[f32; 8]; 8] {
    let mut b = [[0f32; 8]; 8];
    for (x, row) in b.iter_mut().enumerate() {
        for (u, v) in row.iter_mut().enumerate() {
            let cu = if u == 0 {
                std::f32::consts::FRAC_1_SQRT_2
            } else {
                1.0
            };
            *v = 0.5 * cu * ((2 * x + 1) as f32 * u as f32 * std::f32::consts::PI / 16.0).cos();
        }
    }
    b
}

/// The quantised zig-zag coefficients of an 8 × 8 block of level-shifted samples. `basis_t` is
/// the transposed basis (`basis_t[x][u] = BASIS[u][x]`); the loops run along rows of eight so
/// that they vectorise.
fn forward_dct(samples: &[[f32; 8]; 8], quant: &[u16; 64], basis_t: &[[f32; 8]; 8]) -> [i16; 64] {
    // Rows: tmp[y][u] = Σx B[u][x]·f[y][x]; then columns: F[v][u] = Σy B[v][y]·tmp[y][u].
    let mut tmp = [[0f32; 8]; 8];
    for (t, row) in tmp.iter_mut().zip(samples) {
        for (bx, &f) in basis_t.iter().zip(row) {
            for (tu, &b) in t.iter_mut().zip(bx) {
                *tu += b * f;
            }
        }
    }
    let mut freq = [[0f32; 8]; 8];
    for (v, fr) in freq.iter_mut().enumerate() {
        for (y, t) in tmp.iter().enumerate() {
            let b = basis_t[y][v];
            for (fu, &tu) in fr.iter_mut().zip(t) {
                *fu += b * tu;
            }
        }
    }
    let mut out = [0i16; 64];
    for (k, &nat) in ZIGZAG.iter().enumerate() {
        let f = freq[nat / 8][nat % 8];
        let lim = if k == 0 { MAX_DC } else { MAX_AC };
        out[k] = (f / f32::from(quant[k])).round().clamp(-lim, lim) as i16;
    }
    out
}

/// The new blocks of one touched MCU, in scan order (component by component, each row by row).
fn code_mcu(
    p: &Parsed<'_>,
    image: &RgbImage,
    orientation: Orientation,
    mx: usize,
    my: usize,
    basis: &[[f32; 8]; 8],
) -> Vec<[i16; 64]> {
    let (mw, mh) = p.mcu_px();
    let (x0, y0) = (mx * mw, my * mh);
    let (w, h) = (p.width, p.height);
    let uw = image.width() as usize;
    let raw: &[u8] = image.as_raw();
    // The MCU's pixels in YCbCr (edge pixels repeated past the image, as encoders pad).
    let mut ycc = vec![[0f32; 3]; mw * mh];
    for dy in 0..mh {
        let y = (y0 + dy).min(h - 1);
        for dx in 0..mw {
            let x = (x0 + dx).min(w - 1);
            let (ux, uy) = orientation.upright(x, y, w, h);
            let o = (uy * uw + ux) * 3;
            let rgb = [
                f32::from(raw[o]),
                f32::from(raw[o + 1]),
                f32::from(raw[o + 2]),
            ];
            let px = &mut ycc[dy * mw + dx];
            for (c, m) in YCBCR.iter().enumerate() {
                px[c] = m[0] * rgb[0] + m[1] * rgb[1] + m[2] * rgb[2];
            }
            px[1] += LEVEL_SHIFT;
            px[2] += LEVEL_SHIFT;
        }
    }
    let (hmax, vmax) = (p.hmax(), p.vmax());
    let mut out = Vec::new();
    for (ci, c) in p.comps.iter().enumerate() {
        let (bw, bh) = p.blocks_per_mcu(c);
        // Pixels per sample: a subsampled component averages `fx × fy` pixels.
        let (fx, fy) = if p.comps.len() == 1 {
            (1, 1)
        } else {
            (hmax / c.h, vmax / c.v)
        };
        let norm = 1.0 / (fx * fy) as f32;
        for by in 0..bh {
            for bx in 0..bw {
                let mut s = [[0f32; 8]; 8];
                for (sy, row) in s.iter_mut().enumerate() {
                    for (sx, v) in row.iter_mut().enumerate() {
                        let (px, py) = ((bx * 8 + sx) * fx, (by * 8 + sy) * fy);
                        let mut acc = 0.0;
                        for yy in py..py + fy {
                            for xx in px..px + fx {
                                acc += ycc[yy * mw + xx][ci];
                            }
                        }
                        *v = acc * norm - LEVEL_SHIFT;
                    }
                }
                out.push(forward_dct(&s, &p.quant[c.tq], basis));
            }
        }
    }
    out
}

/// What a pass over the scan does with each output block: count its symbols, or code it.
enum Sink {
    Count {
        dc: Box<[[u32; 256]; 4]>,
        ac: Box<[[u32; 256]; 4]>,
    },
    Code {
        writer: BitWriter,
        dc: Box<Encoders>,
        ac: Box<Encoders>,
    },
}

/// A class's encoding tables by id (`None`: the id is not used).
type Encoders = [Option<entropy::Encoder>; 4];

/// An output block, a restart, or the photo's coded data up to here taken as it is, as the
/// decoding side hands them to the coding side.
#[derive(Clone, Copy)]
enum Item {
    Block {
        comp: u8,
        mask: u64,
        coefs: [i16; 64],
    },
    Restart,
    /// The scan's bytes before `end` and the top `read` bits of the byte at `end` (`byte`);
    /// the next restart's index and the DC predictions there (at most four components).
    Copied {
        end: usize,
        read: u8,
        byte: u8,
        rst: u8,
        pred: [i32; 4],
    },
}

/// The blocks of a new MCU, by MCU index (row-major).
type NewBlocks = std::collections::HashMap<usize, Vec<[i16; 64]>>;

/// Items handed over at once between the threads of a pass (~74 kB: under glibc's mmap
/// threshold, so the buffers are recycled by the heap), and how many may wait.
const CHUNK_ITEMS: usize = 512;
const CHUNKS_IN_FLIGHT: usize = 8;
/// Scans of fewer blocks are decoded and coded on one thread (a thread costs more than it saves).
const MIN_PARALLEL_BLOCKS: usize = 4096;
/// Fewer new MCUs than this are transformed on one thread.
const MIN_PARALLEL_MCUS: usize = 256;

/// Decodes the scan and hands `emit` each output block (the MCU's new block where `new_blocks`
/// has it) and each restart, in order; `emit` returns `false` to stop. The MCUs before
/// `copy_before` (none of them new) are handed over as one [`Item::Copied`] of the photo's own
/// coded bytes instead: coded with the photo's tables they would come out as those bytes.
fn decode_scan(
    p: &Parsed<'_>,
    new_blocks: &NewBlocks,
    copy_before: usize,
    mut emit: impl FnMut(Item) -> bool,
) -> Result<(), SpliceError> {
    let table = |t: &[Option<HuffSpec>; 4], i: usize| -> Result<entropy::Decoder, SpliceError> {
        let spec = t[i].as_ref();
        entropy::Decoder::new(
            spec.ok_or_else(|| corrupt("a scan uses an undefined Huffman table"))?,
        )
    };
    let decoders: Vec<(entropy::Decoder, entropy::Decoder)> = p
        .comps
        .iter()
        .map(|c| Ok((table(&p.dc, c.td)?, table(&p.ac, c.ta)?)))
        .collect::<Result<_, SpliceError>>()?;
    let (mcus_x, mcus_y) = p.mcus();
    let mut reader = BitReader::new(p.scan);
    let mut pred = vec![0i32; p.comps.len()];
    let mut block = [0i16; 64];
    let mut rst = 0u8;
    let total = mcus_x * mcus_y;
    let copied = |reader: &BitReader<'_>, rst: u8, pred: &[i32]| -> Result<Item, SpliceError> {
        let (end, read, byte) = reader
            .resume_point()
            .ok_or_else(|| corrupt("the scan's data ends inside an MCU"))?;
        let mut at = [0i32; 4];
        at[..pred.len()].copy_from_slice(pred);
        Ok(Item::Copied {
            end,
            read: read as u8,
            byte,
            rst,
            pred: at,
        })
    };
    for m in 0..total {
        if p.restart > 0 && m > 0 && m % p.restart == 0 {
            reader.restart(rst)?;
            rst = (rst + 1) & 7;
            pred.iter_mut().for_each(|v| *v = 0);
            if m > copy_before && !emit(Item::Restart) {
                return Ok(());
            }
        }
        if m == copy_before && !emit(copied(&reader, rst, &pred)?) {
            return Ok(());
        }
        if m < copy_before {
            for (ci, c) in p.comps.iter().enumerate() {
                let (bw, bh) = p.blocks_per_mcu(c);
                for _ in 0..bw * bh {
                    let (dc, ac) = (&decoders[ci].0, &decoders[ci].1);
                    reader.block(dc, ac, &mut pred[ci], &mut block)?;
                }
            }
            continue;
        }
        let replaced = new_blocks.get(&m);
        let mut k = 0;
        for (ci, c) in p.comps.iter().enumerate() {
            let (bw, bh) = p.blocks_per_mcu(c);
            for _ in 0..bw * bh {
                let mask =
                    reader.block(&decoders[ci].0, &decoders[ci].1, &mut pred[ci], &mut block)?;
                let item = match replaced {
                    Some(r) => Item::Block {
                        comp: ci as u8,
                        mask: entropy::nonzero_mask(&r[k]),
                        coefs: r[k],
                    },
                    None => Item::Block {
                        comp: ci as u8,
                        mask,
                        coefs: block,
                    },
                };
                if !emit(item) {
                    return Ok(());
                }
                k += 1;
            }
        }
    }
    if copy_before >= total {
        emit(copied(&reader, rst, &pred)?);
    }
    Ok(())
}

/// The coding side of a pass: the output's DC predictions and restarts, and the sink.
struct Consumer<'a> {
    comps: &'a [Component],
    scan: &'a [u8],
    pred: Vec<i32>,
    rst: u8,
    sink: Sink,
}

impl Consumer<'_> {
    fn take(&mut self, item: &Item) -> Result<(), SpliceError> {
        match *item {
            Item::Copied {
                end,
                read,
                byte,
                rst,
                pred,
            } => {
                if let Sink::Code { writer, .. } = &mut self.sink {
                    let copied = self
                        .scan
                        .get(..end)
                        .ok_or_else(|| corrupt("a copy past the scan"))?;
                    writer.resume(copied, u32::from(read), byte);
                }
                self.rst = rst;
                let n = self.pred.len();
                self.pred.copy_from_slice(&pred[..n]);
            }
            Item::Restart => {
                if let Sink::Code { writer, .. } = &mut self.sink {
                    writer.restart(self.rst);
                }
                self.rst = (self.rst + 1) & 7;
                self.pred.iter_mut().for_each(|v| *v = 0);
            }
            Item::Block {
                comp,
                mask,
                ref coefs,
            } => {
                let ci = usize::from(comp);
                let c = &self.comps[ci];
                let dc = i32::from(coefs[0]);
                let diff = dc - self.pred[ci];
                self.pred[ci] = dc;
                match &mut self.sink {
                    Sink::Count { dc: dcc, ac: acc } => {
                        entropy::count_block(diff, coefs, mask, &mut dcc[c.td], &mut acc[c.ta]);
                    }
                    Sink::Code {
                        writer,
                        dc: dce,
                        ac: ace,
                    } => {
                        let (Some(d), Some(a)) = (&dce[c.td], &ace[c.ta]) else {
                            return Err(SpliceError::MissingCode);
                        };
                        writer.block(diff, coefs, mask, d, a)?;
                    }
                }
            }
        }
        Ok(())
    }
}

/// One pass over the scan into `sink`: decoding on this thread and coding on a second one for a
/// large scan (the two halves take about as long), else both here.
fn pass(
    p: &Parsed<'_>,
    new_blocks: &NewBlocks,
    copy_before: usize,
    sink: Sink,
) -> Result<Sink, SpliceError> {
    let mut consumer = Consumer {
        comps: &p.comps,
        scan: p.scan,
        pred: vec![0; p.comps.len()],
        rst: 0,
        sink,
    };
    let (mx, my) = p.mcus();
    let blocks: usize = p
        .comps
        .iter()
        .map(|c| {
            let (bw, bh) = p.blocks_per_mcu(c);
            bw * bh
        })
        .sum::<usize>()
        * mx
        * my;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    if blocks < MIN_PARALLEL_BLOCKS || cores < 2 {
        let mut failed = None;
        decode_scan(p, new_blocks, copy_before, |item| {
            match consumer.take(&item) {
                Ok(()) => true,
                Err(e) => {
                    failed = Some(e);
                    false
                }
            }
        })?;
        return match failed {
            Some(e) => Err(e),
            None => Ok(consumer.sink),
        };
    }
    std::thread::scope(|s| {
        let (tx, rx) = std::sync::mpsc::sync_channel::<Vec<Item>>(CHUNKS_IN_FLIGHT);
        let coder = s.spawn(move || -> Result<Sink, SpliceError> {
            for chunk in rx {
                for item in &chunk {
                    consumer.take(item)?;
                }
            }
            Ok(consumer.sink)
        });
        let mut chunk = Vec::with_capacity(CHUNK_ITEMS);
        let decoded = decode_scan(p, new_blocks, copy_before, |item| {
            chunk.push(item);
            if chunk.len() < CHUNK_ITEMS {
                return true;
            }
            let full = std::mem::replace(&mut chunk, Vec::with_capacity(CHUNK_ITEMS));
            // A closed channel: the coder stopped on an error, which its join reports.
            tx.send(full).is_ok()
        });
        if decoded.is_ok() && !chunk.is_empty() {
            let _ = tx.send(chunk);
        }
        drop(tx);
        let coded = coder
            .join()
            .map_err(|_| corrupt("internal: the coding thread panicked"))?;
        decoded?;
        coded
    })
}

/// The photo's JPEG `original` with the blocks of every MCU that `touched(x0, y0, x1, y1)` says
/// the composite changed (pixels `x0..x1 × y0..y1` of the upright image) coded anew from `image`,
/// the upright composite; every other block keeps its coefficients. `orientation` is how the file
/// stores the photo (its EXIF orientation); `image` must be the photo's upright size.
pub fn splice(
    original: &[u8],
    image: &RgbImage,
    orientation: Orientation,
    touched: impl Fn(u32, u32, u32, u32) -> bool,
) -> Result<Vec<u8>, SpliceError> {
    splice_with(original, image, orientation, touched, true)
}

/// [`splice`], trying the photo's own Huffman tables first when `own_tables`, else coding the
/// scan with tables built for its symbols straight away.
fn splice_with(
    original: &[u8],
    image: &RgbImage,
    orientation: Orientation,
    touched: impl Fn(u32, u32, u32, u32) -> bool,
    own_tables: bool,
) -> Result<Vec<u8>, SpliceError> {
    let p = parse(original)?;
    let (uw, uh) = orientation.upright_size(p.width, p.height);
    if (image.width() as usize, image.height() as usize) != (uw, uh) {
        return Err(SpliceError::Size {
            got_w: image.width(),
            got_h: image.height(),
            want_w: uw as u32,
            want_h: uh as u32,
        });
    }
    let (mcus_x, mcus_y) = p.mcus();
    let (mw, mh) = p.mcu_px();
    let basis = basis_t();
    let mut touched_mcus = Vec::new();
    for my in 0..mcus_y {
        for mx in 0..mcus_x {
            let (x1, y1) = (((mx + 1) * mw).min(p.width), ((my + 1) * mh).min(p.height));
            let [ax, ay, bx, by] =
                orientation.upright_rect(mx * mw, my * mh, x1, y1, p.width, p.height);
            if touched(ax, ay, bx, by) {
                touched_mcus.push((mx, my));
            }
        }
    }
    // The new MCUs' DCTs, on two threads when there are many (a large prop at 12 MP: thousands).
    let code = |mcus: &[(usize, usize)]| -> Vec<(usize, Vec<[i16; 64]>)> {
        (mcus.iter())
            .map(|&(mx, my)| {
                let blocks = code_mcu(&p, image, orientation, mx, my, &basis);
                (my * mcus_x + mx, blocks)
            })
            .collect()
    };
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let coded = if touched_mcus.len() >= MIN_PARALLEL_MCUS && cores >= 2 {
        let (a, b) = touched_mcus.split_at(touched_mcus.len() / 2);
        std::thread::scope(|s| {
            let second = s.spawn(|| code(b));
            let mut first = code(a);
            second.join().map(|mut b| {
                first.append(&mut b);
                first
            })
        })
        .map_err(|_| corrupt("internal: a DCT thread panicked"))?
    } else {
        code(&touched_mcus)
    };
    let new_blocks: NewBlocks = coded.into_iter().collect();
    // First with the photo's own tables; if a new block needs a code they lack, with tables
    // built for the output's symbols.
    let encoders =
        |dc: &[Option<HuffSpec>; 4], ac: &[Option<HuffSpec>; 4]| -> Result<_, SpliceError> {
            let mk = |t: &Option<HuffSpec>| t.as_ref().map(entropy::Encoder::new).transpose();
            Ok((
                Box::new([mk(&dc[0])?, mk(&dc[1])?, mk(&dc[2])?, mk(&dc[3])?]),
                Box::new([mk(&ac[0])?, mk(&ac[1])?, mk(&ac[2])?, mk(&ac[3])?]),
            ))
        };
    let coded = |dc, ac, copy_before| {
        let sink = Sink::Code {
            writer: BitWriter::new(p.scan.len() + p.scan.len() / 8),
            dc,
            ac,
        };
        pass(&p, &new_blocks, copy_before, sink).map(writer_bytes)
    };
    let (dc, ac) = encoders(&p.dc, &p.ac)?;
    let first = if own_tables {
        // With the photo's own tables, the MCUs before the first new one are its own bytes.
        let first_new = new_blocks.keys().copied().min().unwrap_or(mcus_x * mcus_y);
        coded(dc, ac, first_new)
    } else {
        Err(SpliceError::MissingCode)
    };
    let (tables, data) = match first {
        Ok(data) => (p.dht.concat(), data),
        Err(SpliceError::MissingCode) => {
            let count = Sink::Count {
                dc: Box::new([[0; 256]; 4]),
                ac: Box::new([[0; 256]; 4]),
            };
            let Sink::Count { dc: dcc, ac: acc } = pass(&p, &new_blocks, 0, count)? else {
                return Err(corrupt("internal: the count pass lost its counts"));
            };
            let used_dc: Vec<usize> = p.comps.iter().map(|c| c.td).collect();
            let used_ac: Vec<usize> = p.comps.iter().map(|c| c.ta).collect();
            let spec = |counts: &[[u32; 256]; 4], used: &[usize], i: usize| {
                used.contains(&i)
                    .then(|| entropy::optimal_table(&counts[i]))
            };
            let dcs = [0, 1, 2, 3].map(|i| spec(&dcc, &used_dc, i));
            let acs = [0, 1, 2, 3].map(|i| spec(&acc, &used_ac, i));
            let (dc, ac) = encoders(&dcs, &acs)?;
            (dht_segment(&dcs, &acs), coded(dc, ac, 0)?)
        }
        Err(e) => return Err(e),
    };
    let mut out = Vec::with_capacity(original.len() + 1024);
    out.extend_from_slice(&[0xFF, SOI]);
    // The orientation stays stated (after JFIF's APP0, which comes first where there is one).
    let exif = (orientation != Orientation::UPRIGHT).then(|| orientation.exif_segment());
    let mut exif_written = false;
    for s in &p.kept {
        if !exif_written && s.get(1) != Some(&APP0) {
            out.extend_from_slice(exif.as_deref().unwrap_or_default());
            exif_written = true;
        }
        out.extend_from_slice(s);
    }
    out.extend_from_slice(&tables);
    out.extend_from_slice(p.sos);
    out.extend_from_slice(&data);
    out.extend_from_slice(&[0xFF, EOI]);
    Ok(out)
}

fn writer_bytes(sink: Sink) -> Vec<u8> {
    match sink {
        Sink::Code { mut writer, .. } => {
            writer.flush();
            writer.out
        }
        Sink::Count { .. } => Vec::new(),
    }
}

/// One DHT segment holding the given tables.
fn dht_segment(dc: &[Option<HuffSpec>; 4], ac: &[Option<HuffSpec>; 4]) -> Vec<u8> {
    let mut body = Vec::new();
    for (class, tables) in [(0u8, dc), (1u8, ac)] {
        for (id, t) in tables.iter().enumerate() {
            if let Some(t) = t {
                body.push((class << 4) | id as u8);
                body.extend_from_slice(&t.counts);
                body.extend_from_slice(&t.symbols);
            }
        }
    }
    let mut seg = vec![0xFF, DHT];
    seg.extend_from_slice(&((body.len() + 2) as u16).to_be_bytes());
    seg.extend_from_slice(&body);
    seg
}

#[cfg(test)]
mod tests;
