//! The content hash of a volume: the identity of the spectra prepared from it.

use crate::Volume;
use rayon::prelude::*;

/// Domain prefix of the content hash (part of `formats/volume.md` and of every cache key).
pub const HASH_DOMAIN: &[u8] = b"fvr-volume-content-v1\0";

/// BLAKE3 of [`HASH_DOMAIN`], the dims (3 × u64), the spacing (3 × f64) and the samples
/// (f32), all little-endian. Independent of the file format the volume came from: the same
/// volume ingested from different formats has the same hash. Computed on all threads.
pub fn content_hash(volume: &Volume) -> [u8; 32] {
    let mut h = ContentHasher::new(volume.dims(), volume.spacing());
    h.samples(volume.data());
    h.finish()
}

/// [`content_hash`] fed piece by piece (samples in x-fastest order, in any number of calls):
/// for volumes streamed from a file.
pub struct ContentHasher {
    h: blake3::Hasher,
    bytes: Vec<u8>,
}

impl ContentHasher {
    /// Starts the hash of a volume of `dims` voxels of `spacing`.
    pub fn new(dims: [usize; 3], spacing: [f64; 3]) -> Self {
        let mut h = blake3::Hasher::new();
        h.update(HASH_DOMAIN);
        for d in dims {
            h.update(&(d as u64).to_le_bytes());
        }
        for s in spacing {
            h.update(&s.to_le_bytes());
        }
        ContentHasher {
            h,
            bytes: Vec::new(),
        }
    }

    /// Adds the next samples.
    pub fn samples(&mut self, data: &[f32]) {
        for chunk in data.chunks(1 << 20) {
            self.bytes.resize(chunk.len() * 4, 0);
            self.bytes
                .par_chunks_mut(4 << 12)
                .zip(chunk.par_chunks(1 << 12))
                .for_each(|(b, v)| {
                    for (o, x) in b.chunks_exact_mut(4).zip(v) {
                        o.copy_from_slice(&x.to_le_bytes());
                    }
                });
            self.h.update_rayon(&self.bytes);
        }
    }

    /// The hash.
    pub fn finish(self) -> [u8; 32] {
        *self.h.finalize().as_bytes()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streamed_equals_whole_and_depends_on_everything() {
        let v = Volume::from_fn([7, 5, 3], [1.0, 2.0, 0.5], |i, j, k| {
            (i * 31 + j * 7 + k) as f32
        })
        .unwrap();
        let whole = content_hash(&v);
        let mut h = ContentHasher::new(v.dims(), v.spacing());
        for part in v.data().chunks(11) {
            h.samples(part);
        }
        assert_eq!(h.finish(), whole);
        let w = Volume::new([7, 5, 3], [1.0, 2.0, 0.25], v.data().to_vec()).unwrap();
        assert_ne!(content_hash(&w), whole);
        let mut d = v.data().to_vec();
        d[50] += 1.0;
        assert_ne!(
            content_hash(&Volume::new([7, 5, 3], v.spacing(), d).unwrap()),
            whole
        );
    }
}
