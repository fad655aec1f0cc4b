//! Taking a sequential JPEG apart up to its scan (ITU-T T.81 Annex B): the segments the splice
//! copies, the quantisation and Huffman tables, the frame's components and the scan's data.
//!
//! # Conventions
//! As in [`super`]; table ids and sampling factors as the file states them.

use super::entropy::HuffSpec;
use super::SpliceError;

// Markers (T.81 Table B.1).
pub(super) const SOI: u8 = 0xD8;
pub(super) const EOI: u8 = 0xD9;
const SOS: u8 = 0xDA;
const DQT: u8 = 0xDB;
pub(super) const DHT: u8 = 0xC4;
const DRI: u8 = 0xDD;
const SOF0: u8 = 0xC0;
const SOF1: u8 = 0xC1;
pub(super) const APP0: u8 = 0xE0;
pub(super) const APP1: u8 = 0xE1;
const APP2: u8 = 0xE2;
const APP14: u8 = 0xEE;
const RST0: u8 = 0xD0;
const RST7: u8 = 0xD7;

/// One component of the frame and of the scan.
#[derive(Debug, Clone)]
pub(super) struct Component {
    pub(super) id: u8,
    pub(super) h: usize,
    pub(super) v: usize,
    pub(super) tq: usize,
    pub(super) td: usize,
    pub(super) ta: usize,
}

/// The photo's JPEG taken apart: what the output copies and what its scan needs.
pub(super) struct Parsed<'a> {
    /// The segments kept verbatim before the tables (SOI excluded): DQT, SOF, DRI, JFIF, ICC,
    /// Adobe.
    pub(super) kept: Vec<&'a [u8]>,
    /// The photo's DHT segments, reused when their codes cover the new blocks.
    pub(super) dht: Vec<&'a [u8]>,
    pub(super) sos: &'a [u8],
    pub(super) scan: &'a [u8],
    pub(super) width: usize,
    pub(super) height: usize,
    pub(super) comps: Vec<Component>,
    pub(super) quant: [[u16; 64]; 4],
    pub(super) dc: [Option<HuffSpec>; 4],
    pub(super) ac: [Option<HuffSpec>; 4],
    pub(super) restart: usize,
}

impl Parsed<'_> {
    pub(super) fn hmax(&self) -> usize {
        self.comps.iter().map(|c| c.h).max().unwrap_or(1)
    }
    pub(super) fn vmax(&self) -> usize {
        self.comps.iter().map(|c| c.v).max().unwrap_or(1)
    }
    /// MCUs per row and rows of MCUs.
    pub(super) fn mcus(&self) -> (usize, usize) {
        let (mw, mh) = self.mcu_px();
        (self.width.div_ceil(mw), self.height.div_ceil(mh))
    }
    /// An MCU's size in pixels (one block for a single-component scan, T.81 A.2.2).
    pub(super) fn mcu_px(&self) -> (usize, usize) {
        if self.comps.len() == 1 {
            (8, 8)
        } else {
            (8 * self.hmax(), 8 * self.vmax())
        }
    }
    /// Blocks of component `c` in one MCU: `(across, down)`.
    pub(super) fn blocks_per_mcu(&self, c: &Component) -> (usize, usize) {
        if self.comps.len() == 1 {
            (1, 1)
        } else {
            (c.h, c.v)
        }
    }
}

pub(super) fn corrupt(what: &str) -> SpliceError {
    SpliceError::Corrupt(what.to_string())
}

pub(super) fn unsupported(what: impl Into<String>) -> SpliceError {
    SpliceError::Unsupported(what.into())
}

fn u16_at(b: &[u8], i: usize) -> Result<usize, SpliceError> {
    match b.get(i..i + 2) {
        Some(s) => Ok(usize::from(u16::from_be_bytes([s[0], s[1]]))),
        None => Err(corrupt("a segment runs past the end")),
    }
}

/// Takes the JPEG apart up to its scan, and checks that nothing but EOI follows it.
pub(super) fn parse(bytes: &[u8]) -> Result<Parsed<'_>, SpliceError> {
    if bytes.get(..2) != Some(&[0xFF, SOI]) {
        return Err(corrupt("no SOI marker"));
    }
    let mut p = Parsed {
        kept: Vec::new(),
        dht: Vec::new(),
        sos: &[],
        scan: &[],
        width: 0,
        height: 0,
        comps: Vec::new(),
        quant: [[0; 64]; 4],
        dc: [None, None, None, None],
        ac: [None, None, None, None],
        restart: 0,
    };
    let mut i = 2;
    let mut adobe_transform = None;
    loop {
        // Markers may be preceded by fill bytes (T.81 B.1.1.2).
        while bytes.get(i) == Some(&0xFF) && bytes.get(i + 1) == Some(&0xFF) {
            i += 1;
        }
        if bytes.get(i) != Some(&0xFF) {
            return Err(corrupt("a segment does not start with a marker"));
        }
        let m = *bytes
            .get(i + 1)
            .ok_or_else(|| corrupt("truncated before the scan"))?;
        let len = u16_at(bytes, i + 2)?;
        if len < 2 {
            return Err(corrupt("a segment length under 2"));
        }
        let seg = bytes
            .get(i..i + 2 + len)
            .ok_or_else(|| corrupt("a segment runs past the end"))?;
        let body = &seg[4..];
        match m {
            DQT => {
                p.kept.push(seg);
                parse_dqt(body, &mut p.quant)?;
            }
            DHT => {
                p.dht.push(seg);
                parse_dht(body, &mut p.dc, &mut p.ac)?;
            }
            DRI => {
                p.kept.push(seg);
                p.restart = u16_at(body, 0)?;
            }
            SOF0 | SOF1 => {
                p.kept.push(seg);
                parse_sof(body, &mut p)?;
            }
            // Progressive, lossless, hierarchical or arithmetic-coded frames (and DAC).
            0xC2..=0xCF if m != DHT => {
                return Err(unsupported(format!(
                    "marker 0x{m:02X}: only sequential Huffman-coded frames"
                )));
            }
            APP0 | APP2 => p.kept.push(seg),
            APP14 => {
                p.kept.push(seg);
                // Adobe: the transform flag is the segment's last byte (0: RGB or CMYK).
                if body.starts_with(b"Adobe") && body.len() >= 12 {
                    adobe_transform = Some(body[11]);
                }
            }
            SOS => {
                p.sos = seg;
                parse_sos(body, &mut p)?;
                let start = i + 2 + len;
                let end = scan_end(bytes, start);
                p.scan = &bytes[start..end];
                let mut j = end;
                while bytes.get(j) == Some(&0xFF) && bytes.get(j + 1) == Some(&0xFF) {
                    j += 1;
                }
                return match bytes.get(j..j + 2) {
                    Some([0xFF, EOI]) => {
                        if p.comps.len() == 3 && adobe_transform == Some(0) {
                            return Err(unsupported("RGB components (Adobe transform 0)"));
                        }
                        Ok(p)
                    }
                    Some([0xFF, SOS]) => Err(unsupported("several scans")),
                    _ => Err(corrupt("the scan is not followed by EOI")),
                };
            }
            EOI => return Err(corrupt("EOI before the scan")),
            // Other APPn, COM and anything else before the scan: dropped.
            _ => {}
        }
        i += 2 + len;
    }
}

/// Where a scan's entropy-coded data ends: the first marker that is not a stuffed byte or RSTm.
fn scan_end(bytes: &[u8], start: usize) -> usize {
    let mut i = start;
    while i + 1 < bytes.len() {
        if bytes[i] == 0xFF {
            let n = bytes[i + 1];
            if n != 0x00 && !(RST0..=RST7).contains(&n) && n != 0xFF {
                return i;
            }
            i += 2;
        } else {
            i += 1;
        }
    }
    bytes.len()
}

fn parse_dqt(mut b: &[u8], quant: &mut [[u16; 64]; 4]) -> Result<(), SpliceError> {
    while !b.is_empty() {
        let (pq, tq) = (b[0] >> 4, usize::from(b[0] & 15));
        if tq > 3 {
            return Err(corrupt("a quantisation table id above 3"));
        }
        let n = if pq == 0 { 64 } else { 128 };
        let t = b.get(1..1 + n).ok_or_else(|| corrupt("a short DQT"))?;
        for k in 0..64 {
            quant[tq][k] = if pq == 0 {
                u16::from(t[k])
            } else {
                u16::from_be_bytes([t[2 * k], t[2 * k + 1]])
            };
        }
        if quant[tq].contains(&0) {
            return Err(corrupt("a zero in a quantisation table"));
        }
        b = &b[1 + n..];
    }
    Ok(())
}

fn parse_dht(
    mut b: &[u8],
    dc: &mut [Option<HuffSpec>; 4],
    ac: &mut [Option<HuffSpec>; 4],
) -> Result<(), SpliceError> {
    while !b.is_empty() {
        let (tc, th) = (b[0] >> 4, usize::from(b[0] & 15));
        if tc > 1 || th > 3 {
            return Err(corrupt("a Huffman table class or id out of range"));
        }
        let counts_b = b.get(1..17).ok_or_else(|| corrupt("a short DHT"))?;
        let mut counts = [0u8; 16];
        counts.copy_from_slice(counts_b);
        let n: usize = counts.iter().map(|&c| usize::from(c)).sum();
        let symbols = b
            .get(17..17 + n)
            .ok_or_else(|| corrupt("a short DHT"))?
            .to_vec();
        let spec = Some(HuffSpec { counts, symbols });
        if tc == 0 {
            dc[th] = spec;
        } else {
            ac[th] = spec;
        }
        b = &b[17 + n..];
    }
    Ok(())
}

fn parse_sof(b: &[u8], p: &mut Parsed<'_>) -> Result<(), SpliceError> {
    if b.len() < 6 {
        return Err(corrupt("a short SOF"));
    }
    if b[0] != 8 {
        return Err(unsupported(format!("{}-bit samples", b[0])));
    }
    p.height = u16_at(b, 1)?;
    p.width = u16_at(b, 3)?;
    let n = usize::from(b[5]);
    if p.height == 0 || p.width == 0 {
        return Err(unsupported("the height given after the scan (DNL)"));
    }
    if n != 1 && n != 3 {
        return Err(unsupported(format!("{n} components")));
    }
    for k in 0..n {
        let c = b
            .get(6 + 3 * k..9 + 3 * k)
            .ok_or_else(|| corrupt("a short SOF"))?;
        let (h, v) = (usize::from(c[1] >> 4), usize::from(c[1] & 15));
        if !(1..=4).contains(&h) || !(1..=4).contains(&v) || c[2] > 3 {
            return Err(corrupt("a component's sampling or table out of range"));
        }
        p.comps.push(Component {
            id: c[0],
            h,
            v,
            tq: usize::from(c[2]),
            td: 0,
            ta: 0,
        });
    }
    let (hmax, vmax) = (p.hmax(), p.vmax());
    if p.comps.iter().any(|c| hmax % c.h != 0 || vmax % c.v != 0) {
        return Err(unsupported(
            "sampling factors that do not divide the largest",
        ));
    }
    Ok(())
}

fn parse_sos(b: &[u8], p: &mut Parsed<'_>) -> Result<(), SpliceError> {
    let ns = usize::from(*b.first().ok_or_else(|| corrupt("a short SOS"))?);
    if ns != p.comps.len() {
        return Err(unsupported(
            "a scan without every component (several scans)",
        ));
    }
    for k in 0..ns {
        let s = b
            .get(1 + 2 * k..3 + 2 * k)
            .ok_or_else(|| corrupt("a short SOS"))?;
        let c = p
            .comps
            .get_mut(k)
            .filter(|c| c.id == s[0])
            .ok_or_else(|| unsupported("scan components in another order than the frame's"))?;
        c.td = usize::from(s[1] >> 4);
        c.ta = usize::from(s[1] & 15);
        if c.td > 3 || c.ta > 3 {
            return Err(corrupt("a scan's table id out of range"));
        }
    }
    let tail = b
        .get(1 + 2 * ns..4 + 2 * ns)
        .ok_or_else(|| corrupt("a short SOS"))?;
    if tail != [0, 63, 0] {
        return Err(unsupported("a progressive scan"));
    }
    Ok(())
}
