//! The entropy coding of a sequential Huffman JPEG scan (ITU-T T.81 Annex F): Huffman tables
//! from their DHT form, decoding a block's quantised coefficients from the bit stream and coding
//! them back, byte stuffing, and optimal tables built from symbol counts (Annex K.2).
//!
//! # Conventions
//! Coefficients are quantised values in zig-zag order (index 0 the DC term), as in the stream.

use super::SpliceError;

/// Longest Huffman code JPEG allows (bits; T.81 B.2.4.2).
const MAX_CODE_LEN: usize = 16;
/// Codes up to this length are decoded by one table look-up; longer ones bit by bit.
const FAST_BITS: u32 = 10;

/// A Huffman table as DHT states it: how many codes of each length 1..=16, and the symbols in
/// code order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HuffSpec {
    pub counts: [u8; MAX_CODE_LEN],
    pub symbols: Vec<u8>,
}

/// A table ready to decode: canonical codes (T.81 C.2, F.2.2.3) and a look-up of the short ones.
#[derive(Debug, Clone)]
pub struct Decoder {
    /// `(length, symbol)` by the next [`FAST_BITS`] bits; length 0: a longer code.
    fast: Vec<(u8, u8)>,
    /// Largest code of each length (−1: none), the index of its first symbol, its first code.
    max_code: [i32; MAX_CODE_LEN + 1],
    val_offset: [i32; MAX_CODE_LEN + 1],
    symbols: Vec<u8>,
}

/// A table ready to encode: the code and its length for each symbol (length 0: no code).
#[derive(Debug, Clone)]
pub struct Encoder {
    code: [u16; 256],
    len: [u8; 256],
}

/// The canonical codes of a table, in symbol order: `(code, length)` per entry of `symbols`.
fn canonical(spec: &HuffSpec) -> Result<Vec<(u16, u8)>, SpliceError> {
    let total: usize = spec.counts.iter().map(|&c| usize::from(c)).sum();
    if total != spec.symbols.len() || total > 256 {
        return Err(SpliceError::Corrupt(
            "a Huffman table's counts and symbols disagree".into(),
        ));
    }
    let mut out = Vec::with_capacity(total);
    let mut code: u32 = 0;
    for (i, &n) in spec.counts.iter().enumerate() {
        let len = i + 1;
        for _ in 0..n {
            if code >= (1 << len) {
                return Err(SpliceError::Corrupt(
                    "a Huffman table has too many codes".into(),
                ));
            }
            out.push((code as u16, len as u8));
            code += 1;
        }
        code <<= 1;
    }
    Ok(out)
}

impl Decoder {
    pub fn new(spec: &HuffSpec) -> Result<Self, SpliceError> {
        let codes = canonical(spec)?;
        let mut fast = vec![(0u8, 0u8); 1 << FAST_BITS];
        let mut max_code = [-1i32; MAX_CODE_LEN + 1];
        let mut val_offset = [0i32; MAX_CODE_LEN + 1];
        let mut k = 0usize;
        for len in 1..=MAX_CODE_LEN {
            let n = usize::from(spec.counts[len - 1]);
            if n > 0 {
                let first = i32::from(codes[k].0);
                val_offset[len] = k as i32 - first;
                max_code[len] = i32::from(codes[k + n - 1].0);
            }
            for &(code, l) in &codes[k..k + n] {
                if u32::from(l) <= FAST_BITS {
                    let shift = FAST_BITS - u32::from(l);
                    let base = usize::from(code) << shift;
                    for e in &mut fast[base..base + (1 << shift)] {
                        *e = (l, spec.symbols[k]);
                    }
                }
                k += 1;
            }
        }
        Ok(Self {
            fast,
            max_code,
            val_offset,
            symbols: spec.symbols.clone(),
        })
    }
}

impl Encoder {
    pub fn new(spec: &HuffSpec) -> Result<Self, SpliceError> {
        let codes = canonical(spec)?;
        let mut code = [0u16; 256];
        let mut len = [0u8; 256];
        for (&(c, l), &s) in codes.iter().zip(&spec.symbols) {
            code[usize::from(s)] = c;
            len[usize::from(s)] = l;
        }
        Ok(Self { code, len })
    }
}

/// Reads the entropy-coded bytes of a scan: stuffed `0xFF 0x00` pairs are one `0xFF`, and a
/// marker ends the data (zeros are read past it, as T.81 F.2.2.5 lets a decoder do).
pub struct BitReader<'a> {
    data: &'a [u8],
    pos: usize,
    acc: u64,
    bits: u32,
    /// Set once the reader has reached a marker.
    at_marker: bool,
    /// Zero bytes put in the buffer past a marker or the data's end (not in the stream).
    padding: u32,
}

impl<'a> BitReader<'a> {
    pub fn new(data: &'a [u8]) -> Self {
        Self {
            data,
            pos: 0,
            acc: 0,
            bits: 0,
            at_marker: false,
            padding: 0,
        }
    }

    /// Where the next unread bit is: the offset of its byte in the data, how many of that byte's
    /// (top) bits are read already, and the byte's value; `None` if the reader has read into
    /// the zeros past a marker. (The byte is found by walking back over the buffered bytes: in
    /// entropy-coded data every 0xFF is followed by a stuffed 0x00.)
    pub fn resume_point(&self) -> Option<(usize, u32, u8)> {
        let real = self.bits.checked_sub(8 * self.padding)?;
        let mut back = real.div_ceil(8);
        let mut at = self.pos;
        while back > 0 {
            at = at.checked_sub(1)?;
            if self.data.get(at) == Some(&0x00) && at > 0 && self.data.get(at - 1) == Some(&0xFF) {
                at -= 1;
            }
            back -= 1;
        }
        let read = (8 - real % 8) % 8;
        Some((at, read, self.data.get(at).copied().unwrap_or(0)))
    }

    fn fill(&mut self) {
        // Whole bytes that fit; when none of them is 0xFF, in one go.
        let room = ((64 - self.bits) / 8) as usize;
        if !self.at_marker && self.pos + room <= self.data.len() {
            let chunk = &self.data[self.pos..self.pos + room];
            if !chunk.contains(&0xFF) {
                let w = chunk.iter().fold(0u64, |w, &b| (w << 8) | u64::from(b));
                let n = 8 * room as u32;
                if n > 0 {
                    self.acc |= w << (64 - self.bits - n);
                    self.bits += n;
                    self.pos += room;
                }
                return;
            }
        }
        while self.bits <= 56 {
            let mut byte = None;
            if !self.at_marker && self.pos < self.data.len() {
                let b = self.data[self.pos];
                if b == 0xFF {
                    match self.data.get(self.pos + 1) {
                        Some(0x00) => {
                            byte = Some(0xFF);
                            self.pos += 2;
                        }
                        _ => self.at_marker = true,
                    }
                } else {
                    byte = Some(b);
                    self.pos += 1;
                }
            }
            if byte.is_none() {
                self.padding += 1;
            }
            self.acc |= u64::from(byte.unwrap_or(0)) << (56 - self.bits);
            self.bits += 8;
        }
    }

    #[inline(always)]
    fn consume(&mut self, n: u32) {
        self.acc <<= n;
        self.bits -= n;
    }

    /// Decodes one Huffman symbol. Leaves at least 16 bits buffered for its extra bits.
    #[inline(always)]
    fn decode(&mut self, t: &Decoder) -> Result<u8, SpliceError> {
        // A symbol and its extra bits take at most 16 + 11 bits.
        if self.bits < 32 {
            self.fill();
        }
        let (l, s) = t.fast[(self.acc >> (64 - FAST_BITS)) as usize];
        if l > 0 {
            self.consume(u32::from(l));
            return Ok(s);
        }
        let word = (self.acc >> (64 - MAX_CODE_LEN)) as i32;
        for len in (FAST_BITS as usize + 1)..=MAX_CODE_LEN {
            let code = word >> (MAX_CODE_LEN - len);
            if code <= t.max_code[len] {
                self.consume(len as u32);
                let i = (code + t.val_offset[len]) as usize;
                return t
                    .symbols
                    .get(i)
                    .copied()
                    .ok_or_else(|| SpliceError::Corrupt("a Huffman code out of its table".into()));
            }
        }
        Err(SpliceError::Corrupt(
            "an invalid Huffman code in the scan".into(),
        ))
    }

    /// A `size`-bit magnitude category's value (T.81 F.2.2.1 EXTEND), `size` ≤ 16, right after
    /// [`BitReader::decode`] (which left the bits buffered).
    #[inline(always)]
    fn receive_extend(&mut self, size: u8) -> i32 {
        let s = u32::from(size);
        if s == 0 {
            return 0;
        }
        let v = (self.acc >> (64 - s)) as i32;
        self.consume(s);
        if v < (1 << (s - 1)) {
            v - (1 << s) + 1
        } else {
            v
        }
    }

    /// Decodes one block's coefficients; `pred` is the component's DC prediction. Returns the
    /// block's [`nonzero_mask`].
    pub fn block(
        &mut self,
        dc: &Decoder,
        ac: &Decoder,
        pred: &mut i32,
        out: &mut [i16; 64],
    ) -> Result<u64, SpliceError> {
        let mut mask = 1u64;
        *out = [0; 64];
        let s = self.decode(dc)?;
        if s > 11 {
            return Err(SpliceError::Corrupt(
                "a DC difference category above 11".into(),
            ));
        }
        *pred += self.receive_extend(s);
        out[0] = clamp_i16(*pred)?;
        let mut k = 1usize;
        while k < 64 {
            let rs = self.decode(ac)?;
            let (r, s) = (usize::from(rs >> 4), rs & 15);
            if s == 0 {
                if r == 15 {
                    k += 16;
                    continue;
                }
                break;
            }
            k += r;
            if k > 63 || s > 10 {
                return Err(SpliceError::Corrupt(
                    "an AC coefficient out of its block".into(),
                ));
            }
            // Category ≤ 10: |value| ≤ 1023.
            out[k] = self.receive_extend(s) as i16;
            mask |= 1 << k;
            k += 1;
        }
        Ok(mask)
    }

    /// At a restart interval's end: drops the padding bits and reads `RSTm`, `m` the expected
    /// index (0–7).
    pub fn restart(&mut self, m: u8) -> Result<(), SpliceError> {
        // Drop the buffered bits: the padding, and whole bytes read ahead before the marker.
        self.acc = 0;
        self.bits = 0;
        self.at_marker = false;
        self.padding = 0;
        // Fill bytes (0xFF) may precede the marker.
        while self.data.get(self.pos) == Some(&0xFF) && self.data.get(self.pos + 1) == Some(&0xFF) {
            self.pos += 1;
        }
        match (self.data.get(self.pos), self.data.get(self.pos + 1)) {
            (Some(0xFF), Some(&b)) if b == 0xD0 + m => {
                self.pos += 2;
                Ok(())
            }
            _ => Err(SpliceError::Corrupt(format!(
                "restart marker RST{m} missing at byte {}",
                self.pos
            ))),
        }
    }
}

fn clamp_i16(v: i32) -> Result<i16, SpliceError> {
    i16::try_from(v).map_err(|_| SpliceError::Corrupt("a coefficient out of range".into()))
}

/// Magnitude category of a value: the number of bits of |v| (T.81 F.1.2.1).
fn category(v: i32) -> u32 {
    32 - v.unsigned_abs().leading_zeros()
}

/// The bits that follow a category: `v` itself, or `v − 1` in two's complement for negatives.
fn magnitude_bits(v: i32, size: u32) -> u32 {
    let b = if v < 0 { v - 1 } else { v };
    (b as u32) & ((1u32 << size) - 1)
}

/// Bit `k` set where coefficient `k` is not zero (bit 0, the DC term, always set).
pub fn nonzero_mask(c: &[i16; 64]) -> u64 {
    c.iter()
        .enumerate()
        .fold(1u64, |m, (k, &v)| m | (u64::from(v != 0) << k))
}

/// Walks what a block codes, in order (T.81 F.1.2): `$emit!(is_dc, symbol, extra bits, extra
/// length)` for the DC difference, each AC run and value (runs of 16 zeros as ZRL) and the EOB;
/// the AC terms by the set bits of `$mask` ([`nonzero_mask`]). A macro, so that the writer's
/// bit buffer stays in registers.
macro_rules! for_each_symbol {
    ($dc_diff:expr, $c:expr, $mask:expr, $emit:ident) => {{
        let d: i32 = $dc_diff;
        let s = category(d);
        $emit!(true, s as u8, magnitude_bits(d, s), s);
        let mut m: u64 = $mask & !1;
        let mut prev = 0u32;
        while m != 0 {
            let k = m.trailing_zeros();
            let mut run = k - prev - 1;
            while run >= 16 {
                $emit!(false, 0xF0u8, 0u32, 0u32);
                run -= 16;
            }
            let v = i32::from($c[k as usize]);
            let s = category(v);
            $emit!(false, ((run as u8) << 4) | s as u8, magnitude_bits(v, s), s);
            prev = k;
            m &= m - 1;
        }
        if prev < 63 {
            $emit!(false, 0u8, 0u32, 0u32);
        }
    }};
}

/// Counts the symbols of a block into `dc` and `ac` (the statistics of optimal tables).
pub fn count_block(
    dc_diff: i32,
    c: &[i16; 64],
    mask: u64,
    dc: &mut [u32; 256],
    ac: &mut [u32; 256],
) {
    macro_rules! count {
        ($is_dc:expr, $sym:expr, $extra:expr, $len:expr) => {{
            let t = if $is_dc { &mut *dc } else { &mut *ac };
            t[usize::from($sym)] += 1;
        }};
    }
    for_each_symbol!(dc_diff, c, mask, count);
}

/// Writes entropy-coded data with byte stuffing.
pub struct BitWriter {
    pub out: Vec<u8>,
    acc: u64,
    bits: u32,
}

impl BitWriter {
    pub fn new(capacity: usize) -> Self {
        Self {
            out: Vec::with_capacity(capacity),
            acc: 0,
            bits: 0,
        }
    }

    /// Starts the output with `copied`, a stretch of the photo's coded data taken as it is,
    /// and the top `read` bits of `byte`, the byte it stops in ([`BitReader::resume_point`]).
    pub fn resume(&mut self, copied: &[u8], read: u32, byte: u8) {
        self.out.extend_from_slice(copied);
        self.acc = u64::from(byte) >> (8 - read.min(8));
        self.bits = read;
    }

    /// Codes one block (`mask`: its [`nonzero_mask`]); a symbol without a code is an error (the
    /// caller then builds tables). This loop is the splice's hottest: the bit buffer is kept in
    /// locals.
    pub fn block(
        &mut self,
        dc_diff: i32,
        c: &[i16; 64],
        mask: u64,
        dc: &Encoder,
        ac: &Encoder,
    ) -> Result<(), SpliceError> {
        let (mut acc, mut bits) = (self.acc, self.bits);
        // One symbol and its extra bits (≤ 16 + 11 bits); whole 32-bit words go out.
        macro_rules! symbol {
            ($is_dc:expr, $sym:expr, $extra:expr, $extra_len:expr) => {{
                let t = if $is_dc { dc } else { ac };
                let (sym, extra_len): (usize, u32) = (usize::from($sym), $extra_len);
                let l = u32::from(t.len[sym]);
                if l == 0 {
                    self.acc = acc;
                    self.bits = bits;
                    return Err(SpliceError::MissingCode);
                }
                let code = (u64::from(t.code[sym]) << extra_len) | u64::from($extra);
                acc = (acc << (l + extra_len)) | code;
                bits += l + extra_len;
                if bits >= 32 {
                    bits -= 32;
                    self.word(((acc >> bits) as u32).to_be_bytes());
                }
            }};
        }
        for_each_symbol!(dc_diff, c, mask, symbol);
        self.acc = acc;
        self.bits = bits;
        Ok(())
    }

    /// Appends four coded bytes, each 0xFF followed by a stuffed 0x00.
    #[inline(always)]
    fn word(&mut self, word: [u8; 4]) {
        if word.contains(&0xFF) {
            for b in word {
                self.out.push(b);
                if b == 0xFF {
                    self.out.push(0x00);
                }
            }
        } else {
            self.out.extend_from_slice(&word);
        }
    }

    /// Writes out the pending bits, the last byte padded with 1-bits (T.81 F.1.2.3).
    pub fn flush(&mut self) {
        let pad = (8 - self.bits % 8) % 8;
        self.acc = (self.acc << pad) | ((1u64 << pad) - 1);
        self.bits += pad;
        while self.bits >= 8 {
            self.bits -= 8;
            let b = (self.acc >> self.bits) as u8;
            self.out.push(b);
            if b == 0xFF {
                self.out.push(0x00);
            }
        }
    }

    /// Pads and writes `RSTm`.
    pub fn restart(&mut self, m: u8) {
        self.flush();
        self.out.extend_from_slice(&[0xFF, 0xD0 + (m & 7)]);
    }
}

/// Optimal code lengths for symbol counts, no code longer than 16 bits and none all 1-bits
/// (T.81 Annex K.2, Figures K.1–K.4): the table's DHT form.
pub fn optimal_table(counts: &[u32; 256]) -> HuffSpec {
    // 257 entries: a reserved symbol with count 1 keeps any code from being all 1-bits.
    let mut freq: Vec<u64> = counts.iter().map(|&c| u64::from(c)).collect();
    freq.push(1);
    let n = freq.len();
    let mut codesize = vec![0usize; n];
    let mut others: Vec<Option<usize>> = vec![None; n];
    loop {
        // The two least frequent (non-zero) entries; ties to the larger index (K.2's rule).
        let mut v1: Option<usize> = None;
        let mut v2: Option<usize> = None;
        for i in 0..n {
            if freq[i] == 0 {
                continue;
            }
            if v1.is_none_or(|a| freq[i] <= freq[a]) {
                v2 = v1;
                v1 = Some(i);
            } else if v2.is_none_or(|b| freq[i] <= freq[b]) {
                v2 = Some(i);
            }
        }
        let (Some(a), Some(b)) = (v1, v2) else { break };
        // Merge b into a.
        freq[a] += freq[b];
        freq[b] = 0;
        let mut i = a;
        codesize[i] += 1;
        while let Some(j) = others[i] {
            i = j;
            codesize[i] += 1;
        }
        others[i] = Some(b);
        let mut i = b;
        codesize[i] += 1;
        while let Some(j) = others[i] {
            i = j;
            codesize[i] += 1;
        }
    }
    // K.2 sizes BITS for 32 lengths; a tree over 257 leaves is at most 256 deep.
    let deepest = codesize
        .iter()
        .copied()
        .max()
        .unwrap_or(0)
        .max(MAX_CODE_LEN);
    let mut bits = vec![0u32; deepest + 1];
    for &cs in &codesize {
        if cs > 0 {
            bits[cs] += 1;
        }
    }
    // Limit lengths to 16 (K.2, Figure K.3).
    let mut i = deepest;
    while i > MAX_CODE_LEN {
        while bits[i] > 0 {
            let mut j = i - 2;
            while bits[j] == 0 {
                j -= 1;
            }
            bits[i] -= 2;
            bits[i - 1] += 1;
            bits[j + 1] += 2;
            bits[j] -= 1;
        }
        i -= 1;
    }
    // Drop the reserved code (the longest).
    let mut i = MAX_CODE_LEN;
    while bits[i] == 0 {
        i -= 1;
    }
    bits[i] -= 1;
    // Symbols by increasing code size (K.2, Figure K.4), the reserved one left out.
    let mut symbols = Vec::new();
    for size in 1..=deepest {
        for (s, &cs) in codesize.iter().enumerate().take(256) {
            if cs == size {
                symbols.push(s as u8);
            }
        }
    }
    let mut c = [0u8; MAX_CODE_LEN];
    for (k, slot) in c.iter_mut().enumerate() {
        *slot = bits[k + 1] as u8;
    }
    HuffSpec { counts: c, symbols }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn categories_and_magnitudes() {
        assert_eq!(category(0), 0);
        assert_eq!(category(1), 1);
        assert_eq!(category(-1), 1);
        assert_eq!(category(255), 8);
        assert_eq!(category(-1024), 11);
        assert_eq!(magnitude_bits(-1, 1), 0);
        assert_eq!(magnitude_bits(-3, 2), 0);
        assert_eq!(magnitude_bits(3, 2), 3);
    }

    #[test]
    fn blocks_round_trip_through_optimal_tables() {
        let mut blocks = Vec::new();
        for i in 0..40i32 {
            let mut b = [0i16; 64];
            b[0] = (i * 37 % 200 - 100) as i16;
            for (k, v) in b.iter_mut().enumerate().skip(1) {
                if (i as usize + k).is_multiple_of(3 + i as usize % 7) {
                    *v = ((i * k as i32) % 61 - 30) as i16;
                }
            }
            if i % 5 == 0 {
                b[63] = -7;
            }
            blocks.push(b);
        }
        let (mut dcc, mut acc) = ([0u32; 256], [0u32; 256]);
        let mut pred = 0;
        for b in &blocks {
            count_block(
                i32::from(b[0]) - pred,
                b,
                nonzero_mask(b),
                &mut dcc,
                &mut acc,
            );
            pred = i32::from(b[0]);
        }
        let (dcs, acs) = (optimal_table(&dcc), optimal_table(&acc));
        assert!(dcs.counts.iter().zip(1..).all(|(&n, l)| n == 0 || l <= 16));
        let (dce, ace) = (Encoder::new(&dcs).unwrap(), Encoder::new(&acs).unwrap());
        let covers =
            |e: &Encoder, c: &[u32; 256]| c.iter().zip(&e.len).all(|(&n, &l)| n == 0 || l > 0);
        assert!(covers(&dce, &dcc) && covers(&ace, &acc));
        let mut w = BitWriter::new(0);
        let mut pred = 0;
        for b in &blocks {
            w.block(i32::from(b[0]) - pred, b, nonzero_mask(b), &dce, &ace)
                .unwrap();
            pred = i32::from(b[0]);
        }
        w.flush();
        let (dcd, acd) = (Decoder::new(&dcs).unwrap(), Decoder::new(&acs).unwrap());
        let mut r = BitReader::new(&w.out);
        let mut pred = 0;
        for b in &blocks {
            let mut got = [0i16; 64];
            let mask = r.block(&dcd, &acd, &mut pred, &mut got).unwrap();
            assert_eq!(&got, b);
            assert_eq!(mask, nonzero_mask(b));
        }
    }

    #[test]
    fn one_symbol_tables_still_have_a_code() {
        let mut counts = [0u32; 256];
        counts[0] = 100;
        let spec = optimal_table(&counts);
        assert_eq!(spec.symbols, vec![0]);
        assert_eq!(spec.counts[0], 1);
    }
}
