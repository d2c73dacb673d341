//! Little-endian views of sample buffers. On little-endian machines (all that fvr targets
//! today) these are zero-copy casts (`bytemuck`, no `unsafe` here); elsewhere they convert.

use rustfft::num_complex::Complex32;
use std::borrow::Cow;

/// The little-endian bytes of complex values (re, im as f32).
pub fn complex_le(v: &[Complex32]) -> Cow<'_, [u8]> {
    if cfg!(target_endian = "little") {
        Cow::Borrowed(bytemuck::cast_slice(v))
    } else {
        let mut b = Vec::with_capacity(v.len() * 8);
        for c in v {
            b.extend_from_slice(&c.re.to_le_bytes());
            b.extend_from_slice(&c.im.to_le_bytes());
        }
        Cow::Owned(b)
    }
}

/// Fills `v` by `read` (which must fill the byte slice it is given with little-endian
/// complex values).
pub fn read_complex_le<E>(
    v: &mut [Complex32],
    read: impl FnOnce(&mut [u8]) -> Result<(), E>,
) -> Result<(), E> {
    read(bytemuck::cast_slice_mut(v))?;
    if cfg!(target_endian = "big") {
        for c in v.iter_mut() {
            *c = Complex32::new(
                f32::from_bits(c.re.to_bits().swap_bytes()),
                f32::from_bits(c.im.to_bits().swap_bytes()),
            );
        }
    }
    Ok(())
}
