//! Fallible allocation of large buffers: a size that a file's header or a request drives is
//! an error naming what was asked for and how much, never an abort.

use std::fmt;

/// A buffer this machine cannot provide.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct OutOfMemory {
    /// What was being allocated ("the samples", "the gradient volumes", ...).
    pub what: String,
    /// Bytes asked for.
    pub bytes: u64,
    /// This machine's physical memory, if known.
    pub physical: Option<u64>,
}

impl fmt::Display for OutOfMemory {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} need {} of memory", self.what, fmt_bytes(self.bytes))?;
        match self.physical {
            Some(p) => write!(
                f,
                ", more than this machine can give (it has {})",
                fmt_bytes(p)
            ),
            None => write!(f, ", more than the allocator could give"),
        }
    }
}

impl std::error::Error for OutOfMemory {}

/// "512 B", "3.0 MiB", "4.0 GiB".
pub fn fmt_bytes(b: u64) -> String {
    const K: f64 = 1024.0;
    let x = b as f64;
    if x < K {
        format!("{b} B")
    } else if x < K * K {
        format!("{:.1} KiB", x / K)
    } else if x < K * K * K {
        format!("{:.1} MiB", x / (K * K))
    } else {
        format!("{:.1} GiB", x / (K * K * K))
    }
}

/// This machine's physical memory in bytes (Linux: `MemTotal` of `/proc/meminfo`), if known.
pub fn physical_memory() -> Option<u64> {
    meminfo("MemTotal")
}

/// A field of `/proc/meminfo` in bytes (Linux; `None` elsewhere or if absent).
pub fn meminfo(field: &str) -> Option<u64> {
    #[cfg(target_os = "linux")]
    {
        let text = std::fs::read_to_string("/proc/meminfo").ok()?;
        let line = text.lines().find(|l| l.split(':').next() == Some(field))?;
        let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
        Some(kib.saturating_mul(1024))
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = field;
        None
    }
}

/// Refuses, before any work, a computation whose buffers will together need `bytes`: more
/// than this machine's physical memory is [`OutOfMemory`] (nothing is allocated here; the
/// buffers themselves are then allocated with [`try_buffer`] or [`try_filled`]).
pub fn ensure_fits(bytes: u64, what: &str) -> Result<(), OutOfMemory> {
    match physical_memory() {
        Some(m) if bytes > m => Err(OutOfMemory {
            what: what.to_string(),
            bytes,
            physical: Some(m),
        }),
        _ => Ok(()),
    }
}

/// An empty vector with room for `n` values of `T`, or [`OutOfMemory`] when `n` values are
/// more than the address space, more than this machine's physical memory (where an
/// overcommitting kernel would grant the allocation and kill the process on first touch), or
/// more than the allocator gives.
pub fn try_buffer<T>(n: u64, what: &str) -> Result<Vec<T>, OutOfMemory> {
    let mut v = Vec::new();
    try_grow(&mut v, n, what)?;
    Ok(v)
}

/// A vector of `n` copies of `value`, fallibly as [`try_buffer`].
pub fn try_filled<T: Clone>(n: u64, value: T, what: &str) -> Result<Vec<T>, OutOfMemory> {
    let mut v = try_buffer(n, what)?;
    v.resize(n as usize, value);
    Ok(v)
}

/// Makes room in `v` for `extra` more values, fallibly as [`try_buffer`] (the size checked
/// is the whole buffer's).
pub fn try_grow<T>(v: &mut Vec<T>, extra: u64, what: &str) -> Result<(), OutOfMemory> {
    let size = std::mem::size_of::<T>() as u64;
    let bytes = (v.len() as u64).saturating_add(extra).saturating_mul(size);
    let refuse = || OutOfMemory {
        what: what.to_string(),
        bytes,
        physical: physical_memory(),
    };
    if extra == 0 {
        return Ok(());
    }
    if physical_memory().is_some_and(|m| bytes > m) {
        return Err(refuse());
    }
    let extra = usize::try_from(extra).map_err(|_| refuse())?;
    v.try_reserve_exact(extra).map_err(|_| refuse())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_buffer_beyond_the_machine_is_an_error_naming_it() {
        let e = try_buffer::<f32>(1 << 61, "the samples").unwrap_err();
        assert_eq!(e.bytes, (1u64 << 61) * 4);
        let text = e.to_string();
        assert!(text.starts_with("the samples need "), "{text}");
        let e = try_buffer::<u64>(u64::MAX, "x").unwrap_err();
        assert_eq!(e.bytes, u64::MAX);
    }

    #[test]
    fn small_buffers_are_granted_and_filled() {
        let v = try_filled(1000u64, 2.5f64, "a test").unwrap();
        assert_eq!(v.len(), 1000);
        assert!(v.iter().all(|&x| x == 2.5));
        let mut w: Vec<u8> = try_buffer(10, "a test").unwrap();
        assert!(w.capacity() >= 10 && w.is_empty());
        w.extend([1, 2, 3]);
        try_grow(&mut w, 100, "a test").unwrap();
        assert!(w.capacity() >= 103);
    }

    #[test]
    fn ensure_fits_refuses_more_than_the_machine_and_passes_less() {
        let Some(m) = physical_memory() else {
            eprintln!("skipping: physical memory unknown here");
            return;
        };
        assert!(ensure_fits(m / 2, "half").is_ok());
        let e = ensure_fits(m + 1, "the planes").unwrap_err();
        assert_eq!((e.bytes, e.physical), (m + 1, Some(m)));
    }

    #[test]
    fn sizes_print_in_binary_units() {
        assert_eq!(fmt_bytes(512), "512 B");
        assert_eq!(fmt_bytes(3 << 20), "3.0 MiB");
        assert_eq!(fmt_bytes(34393292800), "32.0 GiB");
    }
}
