//! The column codecs of the blobs (`docs/FORMAT.md`, "Blob encoding"): arrays of
//! fixed-width integers, each stored **byte-planar** (all the least significant bytes
//! first, then all the second bytes, ...), optionally **delta** coded first (the wrapping
//! difference to the previous value, zigzag mapped); a whole payload is one zstd frame.
//!
//! Coordinates are f64 stored as their IEEE-754 bit patterns, so they come back bit for bit.
//! On smooth data (a grid row, a sorted id list) the deltas are small numbers whose high
//! byte planes are all zero, which zstd then stores in a few bytes.

/// The zstd level of every blob: 3 is zstd's default, fast to write; decoding speed does
/// not depend on it.
const ZSTD_LEVEL: i32 = 3;

/// An integer width the codecs store: u16, u32 or u64.
pub(crate) trait Word: Copy {
    const BYTES: usize;
    fn to_u64(self) -> u64;
    fn from_u64(v: u64) -> Self;
}

macro_rules! word {
    ($($t:ty),*) => {$(
        impl Word for $t {
            const BYTES: usize = std::mem::size_of::<$t>();
            fn to_u64(self) -> u64 {
                self as u64
            }
            fn from_u64(v: u64) -> Self {
                v as $t
            }
        }
    )*};
}

word!(u16, u32, u64);

/// `d mod 2^bits` zigzag mapped: 0, -1, 1, -2, ... become 0, 1, 2, 3, ...
fn zigzag(d: u64, bits: u32) -> u64 {
    let shift = 64 - bits;
    let s = ((d << shift) as i64) >> shift; // sign-extended from `bits`
    ((s << 1) ^ (s >> 63)) as u64 & mask(bits)
}

fn unzigzag(z: u64) -> u64 {
    (z >> 1) ^ (z & 1).wrapping_neg()
}

fn mask(bits: u32) -> u64 {
    if bits == 64 {
        u64::MAX
    } else {
        (1 << bits) - 1
    }
}

/// Appends the byte planes of `values`.
fn put_planar(out: &mut Vec<u8>, values: impl ExactSizeIterator<Item = u64> + Clone, width: usize) {
    let n = values.len();
    let start = out.len();
    out.resize(start + n * width, 0);
    for (i, v) in values.enumerate() {
        for j in 0..width {
            out[start + j * n + i] = (v >> (8 * j)) as u8;
        }
    }
}

/// Appends `values` byte-planar as they are.
pub(crate) fn put_plain<W: Word>(out: &mut Vec<u8>, values: &[W]) {
    put_planar(out, values.iter().map(|v| v.to_u64()), W::BYTES);
}

/// Appends `values` delta coded (`zigzag(v[i] - v[i-1])`, `v[-1] = 0`, wrapping at the
/// width), byte-planar.
pub(crate) fn put_delta<W: Word>(out: &mut Vec<u8>, values: &[W]) {
    let bits = 8 * W::BYTES as u32;
    let deltas = values.iter().enumerate().map(|(i, v)| {
        let prev = if i == 0 { 0 } else { values[i - 1].to_u64() };
        zigzag(v.to_u64().wrapping_sub(prev), bits)
    });
    put_planar(out, deltas, W::BYTES);
}

/// Appends one u32, little-endian.
pub(crate) fn put_u32(out: &mut Vec<u8>, v: u32) {
    out.extend_from_slice(&v.to_le_bytes());
}

/// The f64 values as bit patterns, for [`put_delta`].
pub(crate) fn bits(values: impl Iterator<Item = f64>) -> Vec<u64> {
    values.map(f64::to_bits).collect()
}

/// A payload being read front to back; every read fails cleanly on a short payload.
pub(crate) struct Reader<'a> {
    data: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    pub(crate) fn new(data: &'a [u8]) -> Self {
        Reader { data, at: 0 }
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let end = self
            .at
            .checked_add(n)
            .filter(|&e| e <= self.data.len())
            .ok_or_else(|| {
                format!(
                    "payload of {} bytes ends before byte {} + {n}",
                    self.data.len(),
                    self.at
                )
            })?;
        let s = &self.data[self.at..end];
        self.at = end;
        Ok(s)
    }

    pub(crate) fn u32(&mut self) -> Result<u32, String> {
        let b = self.take(4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    /// `n` values of `W::BYTES` byte planes, as u64s.
    fn planar<W: Word>(&mut self, n: usize) -> Result<Vec<u64>, String> {
        let len = n
            .checked_mul(W::BYTES)
            .ok_or_else(|| format!("{n} values overflow"))?;
        let planes = self.take(len)?;
        let mut out = vec![0u64; n];
        // Plane by plane: a loop the compiler vectorizes.
        for (j, plane) in planes.chunks_exact(n.max(1)).enumerate() {
            for (o, &b) in out.iter_mut().zip(plane) {
                *o |= (b as u64) << (8 * j);
            }
        }
        Ok(out)
    }

    /// `n` values written by [`put_plain`].
    pub(crate) fn plain<W: Word>(&mut self, n: usize) -> Result<Vec<W>, String> {
        Ok(self.planar::<W>(n)?.into_iter().map(W::from_u64).collect())
    }

    /// `n` values written by [`put_delta`].
    pub(crate) fn delta<W: Word>(&mut self, n: usize) -> Result<Vec<W>, String> {
        let m = mask(8 * W::BYTES as u32);
        let mut prev = 0u64;
        Ok(self
            .planar::<W>(n)?
            .into_iter()
            .map(|z| {
                prev = prev.wrapping_add(unzigzag(z)) & m;
                W::from_u64(prev)
            })
            .collect())
    }

    /// `n` f64 values written by [`put_delta`] of their [`bits`].
    pub(crate) fn f64s(&mut self, n: usize) -> Result<Vec<f64>, String> {
        Ok(self
            .delta::<u64>(n)?
            .into_iter()
            .map(f64::from_bits)
            .collect())
    }

    /// Fails unless every byte was read.
    pub(crate) fn end(&self) -> Result<(), String> {
        if self.at == self.data.len() {
            Ok(())
        } else {
            Err(format!(
                "{} bytes left over after the payload",
                self.data.len() - self.at
            ))
        }
    }
}

/// One zstd frame of `payload`, in a vector of its own size.
pub(crate) fn compress(payload: &[u8]) -> Vec<u8> {
    // One compression context per thread, reused (the frame does not depend on it): making
    // one and its workspace for every blob cost more than compressing a small block. The
    // frame is made in a buffer of the thread's too, of zstd's bound on its size, and copied
    // out: a blob held until the writer stores it then holds its own bytes, not the bound
    // (a point chunk's is about ten times its frame, and reused memory is resident).
    thread_local! {
        static CCTX: std::cell::RefCell<Option<zstd::bulk::Compressor<'static>>> =
            const { std::cell::RefCell::new(None) };
        static FRAME: std::cell::RefCell<Vec<u8>> = const { std::cell::RefCell::new(Vec::new()) };
    }
    CCTX.with(|c| {
        let mut c = c.borrow_mut();
        let c = match &mut *c {
            Some(c) => c,
            none => none.insert(
                zstd::bulk::Compressor::new(ZSTD_LEVEL).expect("a zstd compression context"),
            ),
        };
        FRAME.with(|f| {
            let mut frame = f.borrow_mut();
            frame.clear();
            frame.reserve(zstd::zstd_safe::compress_bound(payload.len()));
            c.compress_to_buffer(payload, &mut *frame)
                .expect("zstd compresses any input into a buffer of its bound");
            frame.to_vec()
        })
    })
}

/// The payload of a zstd frame. The frame must state its content size (the writer's do),
/// which is also the bound of what a corrupt blob can make this allocate.
pub(crate) fn decompress(blob: &[u8]) -> Result<Vec<u8>, String> {
    let size = zstd::zstd_safe::get_frame_content_size(blob)
        .map_err(|e| format!("not a zstd frame: {e:?}"))?
        .ok_or("zstd frame without its content size")?;
    // Far above any payload the writer makes: a guard against a corrupt header.
    if size > 1 << 30 {
        return Err(format!("zstd frame claims {size} bytes"));
    }
    // One decompression context per thread, reused: making one costs more than
    // decompressing a block.
    thread_local! {
        static DCTX: std::cell::RefCell<Option<zstd::bulk::Decompressor<'static>>> =
            const { std::cell::RefCell::new(None) };
    }
    DCTX.with(|d| {
        let mut d = d.borrow_mut();
        if d.is_none() {
            *d = Some(zstd::bulk::Decompressor::new().map_err(|e| format!("zstd: {e}"))?);
        }
        let d = d.as_mut().expect("made above");
        d.decompress(blob, size as usize)
            .map_err(|e| format!("zstd: {e}"))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_round_trip_at_every_width() {
        let u16s: Vec<u16> = vec![0, 1, 65535, 3, 3, 40000, 2];
        let u32s: Vec<u32> = vec![7, 0, u32::MAX, 12, 13, 14, 1 << 31];
        let f: Vec<f64> = vec![
            0.1,
            -0.0,
            0.0,
            f64::MAX,
            -f64::MAX,
            1e-310,
            2_600_000.5,
            2_600_030.5,
            f64::MIN_POSITIVE,
        ];
        let mut out = Vec::new();
        put_plain(&mut out, &u16s);
        put_delta(&mut out, &u16s);
        put_plain(&mut out, &u32s);
        put_delta(&mut out, &u32s);
        put_delta(&mut out, &bits(f.iter().copied()));
        put_u32(&mut out, 99);
        let blob = compress(&out);
        let back = decompress(&blob).unwrap();
        let mut r = Reader::new(&back);
        assert_eq!(r.plain::<u16>(u16s.len()).unwrap(), u16s);
        assert_eq!(r.delta::<u16>(u16s.len()).unwrap(), u16s);
        assert_eq!(r.plain::<u32>(u32s.len()).unwrap(), u32s);
        assert_eq!(r.delta::<u32>(u32s.len()).unwrap(), u32s);
        let g = r.f64s(f.len()).unwrap();
        assert!(f.iter().zip(&g).all(|(a, b)| a.to_bits() == b.to_bits()));
        assert_eq!(r.u32().unwrap(), 99);
        r.end().unwrap();
        assert!(r.u32().is_err());
    }

    #[test]
    fn small_deltas_have_empty_high_planes() {
        // 0, 1, 2, ... delta codes to 0, 2, 2, ...: only the low plane is not zero.
        let v: Vec<u32> = (0..100).collect();
        let mut out = Vec::new();
        put_delta(&mut out, &v);
        assert!(out[100..].iter().all(|&b| b == 0));
        assert_eq!(&out[..3], &[0, 2, 2]);
    }

    #[test]
    fn corrupt_blobs_are_errors() {
        assert!(decompress(b"not zstd").is_err());
        let blob = compress(&[1, 2, 3, 4]);
        assert!(decompress(&blob[..blob.len() - 1]).is_err());
    }
}
