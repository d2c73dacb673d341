//! Little-endian helpers shared by the file formats (`.fvol`, `.fvrs`): fixed-offset fields
//! of a header, and `f32` samples to and from bytes.
//!
//! The field readers index `b[o..o + n]`: the caller has checked that the header holds the
//! field (every format checks its header length before decoding fields).

use std::io::{self, Write};

/// The `u16` at byte offset `o`.
#[inline]
pub fn u16_at(b: &[u8], o: usize) -> u16 {
    u16::from_le_bytes([b[o], b[o + 1]])
}

/// The `u32` at byte offset `o`.
#[inline]
pub fn u32_at(b: &[u8], o: usize) -> u32 {
    u32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]])
}

/// The `u64` at byte offset `o`.
#[inline]
pub fn u64_at(b: &[u8], o: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[o..o + 8]);
    u64::from_le_bytes(a)
}

/// The `f64` at byte offset `o`.
#[inline]
pub fn f64_at(b: &[u8], o: usize) -> f64 {
    f64::from_bits(u64_at(b, o))
}

/// Decodes little-endian `f32` values from `bytes` (length a multiple of 4) into `out`.
pub fn f32s_from_le(bytes: &[u8], out: &mut [f32]) {
    debug_assert_eq!(bytes.len(), 4 * out.len());
    for (o, c) in out.iter_mut().zip(bytes.chunks_exact(4)) {
        *o = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
    }
}

/// Writes samples as little-endian `f32` bytes, in chunks.
pub fn write_f32s(w: &mut dyn Write, data: &[f32]) -> io::Result<()> {
    let mut buf = Vec::with_capacity(1 << 16);
    for chunk in data.chunks(1 << 14) {
        buf.clear();
        for v in chunk {
            buf.extend_from_slice(&v.to_le_bytes());
        }
        w.write_all(&buf)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_and_samples_round_trip() {
        let mut b = vec![0u8; 2];
        b.extend_from_slice(&0xdead_beefu32.to_le_bytes());
        b.extend_from_slice(&u64::MAX.wrapping_sub(5).to_le_bytes());
        b.extend_from_slice(&(-2.5f64).to_le_bytes());
        assert_eq!(u32_at(&b, 2), 0xdead_beef);
        assert_eq!(u64_at(&b, 6), u64::MAX - 5);
        assert_eq!(f64_at(&b, 14), -2.5);
        assert_eq!(u16_at(&b, 2), 0xbeef);
        let v = [1.0f32, -0.0, f32::MAX, 3.25e-39];
        let mut bytes = Vec::new();
        write_f32s(&mut bytes, &v).unwrap();
        let mut back = [0f32; 4];
        f32s_from_le(&bytes, &mut back);
        assert_eq!(v.map(f32::to_bits), back.map(f32::to_bits));
    }
}
