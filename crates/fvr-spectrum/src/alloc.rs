//! Allocation of large spectra on transparent huge pages.
//!
//! The slicer's reads jump between rows of a spectrum tens to thousands of megabytes long; with
//! 4 KiB pages nearly every kernel tap row is a TLB miss. Asking the kernel for 2 MiB pages
//! (`madvise(MADV_HUGEPAGE)`, honoured where transparent huge pages are in `madvise` or
//! `always` mode) before the memory is first touched removes most of them.

use crate::SpectrumError;
use rustfft::num_complex::Complex32;

/// Size of a transparent huge page on x86-64 and most aarch64 kernels.
const HUGE_PAGE: usize = 2 << 20;

/// A zeroed vector of `len` complex values, backed by huge pages where the system allows.
///
/// The memory comes from the allocator's zeroed path (calloc: fresh, untouched pages for large
/// sizes), so the advice lands before the first write; `vec![zero; len]` would write every
/// element first and the kernel would then keep the 4 KiB pages.
///
/// Fallible: a size beyond the address space, beyond this machine's physical memory (where the
/// allocation might succeed under overcommit and the process be killed on first touch), or one
/// the allocator refuses is [`SpectrumError::OutOfMemory`], never an abort.
pub fn zeroed_spectrum(len: usize, what: &str) -> Result<Vec<Complex32>, SpectrumError> {
    if len == 0 {
        return Ok(Vec::new());
    }
    let bytes = (len as u64).saturating_mul(std::mem::size_of::<Complex32>() as u64);
    let refuse = || SpectrumError::OutOfMemory {
        what: what.to_string(),
        bytes,
        physical: physical_memory(),
    };
    if physical_memory().is_some_and(|m| bytes > m) {
        return Err(refuse());
    }
    let layout = std::alloc::Layout::array::<Complex32>(len).map_err(|_| refuse())?;
    // SAFETY: `layout` has a non-zero size. `alloc_zeroed` returns memory valid for `len`
    // values of Complex32, all bits zero, which is 0.0 + 0.0i; a null pointer is handled by
    // `handle_alloc_error`. The Vec takes ownership with the same layout (the global allocator,
    // capacity `len`), so it frees it correctly.
    let v = unsafe {
        let ptr = std::alloc::alloc_zeroed(layout).cast::<Complex32>();
        if ptr.is_null() {
            return Err(refuse());
        }
        advise_huge_pages(std::slice::from_raw_parts(ptr, len));
        Vec::from_raw_parts(ptr, len, len)
    };
    Ok(v)
}

pub use fvr_core::physical_memory;

#[cfg(target_os = "linux")]
fn advise_huge_pages(v: &[Complex32]) {
    let bytes = std::mem::size_of_val(v);
    if bytes < 4 * HUGE_PAGE {
        return;
    }
    let start = v.as_ptr() as usize;
    let aligned = start.div_ceil(HUGE_PAGE) * HUGE_PAGE;
    let end = (start + bytes) / HUGE_PAGE * HUGE_PAGE;
    if end <= aligned {
        return;
    }
    // SAFETY: [aligned, end) lies inside the live allocation behind `v`; MADV_HUGEPAGE only
    // changes how the kernel backs those pages, never their contents or validity, and its
    // failure (e.g. THP disabled) is harmless, so the return value is ignored.
    unsafe {
        libc::madvise(
            aligned as *mut libc::c_void,
            end - aligned,
            libc::MADV_HUGEPAGE,
        );
    }
}

#[cfg(not(target_os = "linux"))]
fn advise_huge_pages(_: &[Complex32]) {}

#[cfg(test)]
mod tests {
    #[test]
    fn zeroed_spectrum_is_zero() {
        let v = super::zeroed_spectrum(3 << 20, "a test").unwrap();
        assert_eq!(v.len(), 3 << 20);
        assert!(v.iter().step_by(4099).all(|c| c.re == 0.0 && c.im == 0.0));
    }
}
