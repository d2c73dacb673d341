//! The `.fvol` store: round trips, memory mapping, the byte layout of formats/volume.md, the
//! committed compatibility file, and every error.

mod common;

use std::path::{Path, PathBuf};

use common::*;
use fvr_volume::fvol::{self, StoreInfo};
use fvr_volume::{open, open_lps, ScalarType, Space, Volume, VolumeError};

fn tiny_expected() -> Volume {
    Volume::from_fn([3, 4, 5], [0.5, 1.0, 2.5], |i, j, k| {
        (i as f32) - 2.0 * (j as f32) + 0.25 * (k as f32 * k as f32)
    })
    .unwrap()
}

fn compat_file() -> PathBuf {
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/tiny-v1.fvol"
    ))
}

/// A store written by the first version of the format (committed): it must keep opening with
/// the same values.
#[test]
fn committed_version_1_store_still_opens() {
    let p = compat_file();
    let (h, vol) = fvol::read(&p).unwrap();
    assert_eq!(h.version, 1);
    assert_eq!(h.header_size, 4096);
    assert_eq!(h.dims, [3, 4, 5]);
    assert_eq!(h.spacing, [0.5, 1.0, 2.5]);
    assert!(h.frame_declared);
    assert_eq!(h.original_type, Some(ScalarType::I16));
    assert_eq!(h.original_range, [-6.0, 8.0]);
    assert_eq!(h.sample_range, [-6.0, 6.0]);
    assert_eq!(h.centre_lps, [1.5, -2.0, 30.0]);
    assert_eq!(
        h.hash_hex(),
        "79e3cee07791a424e9c069d0de037a1c7a50c83f45100948b9726f07b5bc3c8b"
    );
    assert_eq!(h.values("source").collect::<Vec<_>>(), ["tiny.nrrd"]);
    assert_eq!(h.values("reader").collect::<Vec<_>>(), ["nrrd"]);
    assert_eq!(vol, tiny_expected());
    assert_eq!(fvr_core::content_hash(&vol), h.content_hash);
    // Through the generic entry points too.
    let scan = open(&p).unwrap();
    assert_eq!(scan.reader, "fvol");
    assert_eq!(scan.space, Space::LPS);
    assert_eq!(scan.volume, tiny_expected());
    assert!((scan.centre_lps()[2] - 30.0).abs() < 1e-12);
    assert_eq!(open_lps(&p).unwrap(), tiny_expected());
    let m = fvol::open_mapped(&p, true).unwrap();
    assert_eq!(m.samples(), tiny_expected().data());
}

/// The header fields at the offsets of formats/volume.md, decoded by hand.
#[test]
fn byte_layout_matches_the_spec() {
    let b = std::fs::read(compat_file()).unwrap();
    let u32_at = |o: usize| u32::from_le_bytes(b[o..o + 4].try_into().unwrap());
    let u64_at = |o: usize| u64::from_le_bytes(b[o..o + 8].try_into().unwrap());
    let f64_at = |o: usize| f64::from_le_bytes(b[o..o + 8].try_into().unwrap());
    assert_eq!(&b[0..8], b"\x89FVOL\r\n\x1a");
    assert_eq!(u32_at(8), 1);
    assert_eq!(u32_at(12), 4096);
    assert_eq!([u64_at(16), u64_at(24), u64_at(32)], [3, 4, 5]);
    assert_eq!([f64_at(40), f64_at(48), f64_at(56)], [0.5, 1.0, 2.5]);
    assert_eq!(&b[64..68], b"LPS\0");
    assert_eq!(b[68], 1);
    assert_eq!(b[69], 3, "i16 is type code 3");
    assert_eq!(u64_at(160), 60);
    assert_eq!(u32_at(4092), crc32fast::hash(&b[..4092]));
    // Samples: f32 little-endian from 4096, x fastest.
    let s = |n: usize| f32::from_le_bytes(b[4096 + 4 * n..4100 + 4 * n].try_into().unwrap());
    let v = tiny_expected();
    assert_eq!(s(0), v.get(0, 0, 0));
    assert_eq!(s(1), v.get(1, 0, 0));
    assert_eq!(s(3), v.get(0, 1, 0));
    assert_eq!(s(59), v.get(2, 3, 4));
    // Footer.
    let f = 4096 + 240;
    assert_eq!(b.len(), f + 24);
    assert_eq!(u64_at(f), f as u64);
    assert_eq!(u32_at(f + 8), 1);
    assert_eq!(u32_at(f + 12), crc32fast::hash(&b[..f]));
    assert_eq!(&b[f + 16..], b"FVOLEND\n");
    // Content hash: BLAKE3 of the documented byte string.
    let mut h = Vec::new();
    h.extend_from_slice(b"fvr-volume-content-v1\0");
    for d in [3u64, 4, 5] {
        h.extend_from_slice(&d.to_le_bytes());
    }
    for sp in [0.5f64, 1.0, 2.5] {
        h.extend_from_slice(&sp.to_le_bytes());
    }
    h.extend_from_slice(&b[4096..f]);
    assert_eq!(&b[128..160], blake3::hash(&h).as_bytes());
}

#[test]
fn round_trip_with_large_metadata_and_mapping() {
    let t = TempDir::new("fvol-rt");
    let vol = Volume::from_fn([17, 9, 6], [0.7, 0.7, 3.0], |i, j, k| {
        (i * 31 + j * 7 + k) as f32 * 0.5 - 40.0
    })
    .unwrap();
    let mut info = StoreInfo {
        original_type: Some(ScalarType::U16),
        ..Default::default()
    };
    // Enough metadata to need a second header page.
    for k in 0..300 {
        info.metadata.push((
            "source".into(),
            format!("slice_{k:05}_with_a_long_name.dcm"),
        ));
    }
    let p = t.join("v.fvol");
    let written = fvol::write(&p, &vol, &info).unwrap();
    assert_eq!(written.header_size, 4 * 4096); // 176 + 300 records of 44 bytes
    let (h, back) = fvol::read(&p).unwrap();
    assert_eq!(h, written);
    assert_eq!(back, vol);
    assert_eq!(h.original_range, h.sample_range);
    assert_eq!(fvol::read_header(&p).unwrap(), written);
    let m = fvol::open_mapped(&p, false).unwrap();
    assert_eq!(m.header(), &written);
    assert_eq!(m.samples(), vol.data());
    assert_eq!(m.to_volume().unwrap(), vol);
    assert!(fvol::is_fvol(&p));
    // Rewriting replaces atomically and leaves no temporary file.
    fvol::write(&p, &vol, &StoreInfo::default()).unwrap();
    assert_eq!(t.listing(), ["v.fvol"]);
}

fn all_readers(p: &Path) -> Vec<Result<(), VolumeError>> {
    vec![
        fvol::read(p).map(|_| ()),
        fvol::open_mapped(p, true).map(|_| ()),
        open(p).map(|_| ()),
        fvr_volume::describe(p, &Default::default()).map(|_| ()),
    ]
}

/// `describe` (`fvr info`) of a store streams it: the same facts and summary as the whole
/// read, its checksum verified, and never the volume's size in memory at once.
#[test]
fn describe_streams_a_store() {
    let t = TempDir::new("fvol-describe");
    let vol = Volume::from_fn([128, 128, 64], [0.5, 0.75, 2.0], |i, j, k| {
        (i as f32).sin() * 100.0 + j as f32 - 3.0 * k as f32
    })
    .unwrap();
    let p = t.join("big.fvol");
    fvol::write(&p, &vol, &StoreInfo::default()).unwrap();
    let full = open(&p).unwrap();
    let (d, seen) = fvr_testkit::allocations(|| fvr_volume::describe(&p, &Default::default()));
    let d = d.unwrap();
    assert_eq!(
        d.volume.stats,
        fvr_core::SampleStats::of(full.volume.data())
    );
    assert_eq!(d.volume.stats.count, 128 * 128 * 64);
    assert_eq!(d.volume.value_range(), full.volume.value_range());
    assert_eq!(d.fields, full.fields);
    assert_eq!(d.index_to_world, full.index_to_world);
    assert_eq!(d.origin, full.origin);
    assert_eq!(d.reader, "fvol");
    let bytes = 4 * 128 * 128 * 64;
    assert!(
        seen.largest <= (1 << 20) && seen.total < bytes,
        "describe of a {bytes}-byte store requested {} bytes at once, {} in all",
        seen.largest,
        seen.total
    );
    // A flipped sample bit is found by the streamed checksum, as by the whole read.
    let mut b = std::fs::read(&p).unwrap();
    b[5000] ^= 1;
    let bad = t.write("flipped.fvol", &b);
    expect_format(
        fvr_volume::describe(&bad, &Default::default()),
        &bad,
        "checksum mismatch",
    );
    // NaNs with a matching checksum (written by something else): every reader of samples
    // refuses them (a verified mapping at once; an unverified one hands out the file's samples
    // as they are, and refuses them when copied into a volume), counting both though they lie
    // in different chunks of the streamed read.
    let mut b = std::fs::read(&p).unwrap();
    let header = fvol::read_header(&p).unwrap().header_size as usize;
    for i in [7usize, 300_000] {
        b[header + 4 * i..header + 4 * i + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    }
    let body = b.len() - fvol::FOOTER_LEN;
    let crc = crc32fast::hash(&b[..body]);
    b[body + 12..body + 16].copy_from_slice(&crc.to_le_bytes());
    let nan = t.write("nan.fvol", &b);
    for r in [
        fvol::read(&nan).map(|_| ()),
        open(&nan).map(|_| ()),
        fvr_volume::describe(&nan, &Default::default()).map(|_| ()),
        fvol::open_mapped(&nan, true).map(|_| ()),
        fvol::open_mapped(&nan, false).and_then(|m| m.to_volume().map(|_| ())),
    ] {
        expect_format(r, &nan, "fvr writes none");
    }
    let msg = fvr_volume::describe(&nan, &Default::default())
        .unwrap_err()
        .to_string();
    assert!(msg.contains("2 NaN"), "{msg}");
}

#[test]
fn errors_name_the_file_and_the_problem() {
    let t = TempDir::new("fvol-err");
    let good = std::fs::read(compat_file()).unwrap();
    let check = |name: &str, bytes: &[u8], needle: &str| {
        let p = t.write(name, bytes);
        for r in all_readers(&p) {
            expect_format(r, &p, needle);
        }
    };
    // Bad magic.
    let mut b = good.clone();
    b[1] = b'X';
    let p = t.write("magic.fvol", &b);
    expect_format(fvol::read(&p), &p, "bad magic");
    expect_format(fvol::open_mapped(&p, false), &p, "bad magic");
    // Newer version (the header checksum is fixed up so only the version is wrong).
    let mut b = good.clone();
    b[8..12].copy_from_slice(&2u32.to_le_bytes());
    let crc = crc32fast::hash(&b[..4092]);
    b[4092..4096].copy_from_slice(&crc.to_le_bytes());
    check("newer.fvol", &b, "newer");
    // Header checksum.
    let mut b = good.clone();
    b[45] ^= 0x10;
    check("hcrc.fvol", &b, "header checksum mismatch");
    // Body checksum (a flipped sample bit).
    let mut b = good.clone();
    b[4100] ^= 1;
    let p = t.write("crc.fvol", &b);
    expect_format(fvol::read(&p), &p, "checksum mismatch");
    expect_format(fvol::open_mapped(&p, true), &p, "checksum mismatch");
    // Unverified mapping opens it (documented), the content is what the file says.
    assert!(fvol::open_mapped(&p, false).is_ok());
    // Truncation: in the samples, in the footer, in the header.
    check("trunc.fvol", &good[..good.len() - 100], "truncated");
    check("trunc2.fvol", &good[..good.len() - 3], "truncated");
    check("trunc3.fvol", &good[..2000], "truncated");
    // Trailing garbage.
    let mut b = good.clone();
    b.extend_from_slice(b"junk");
    check("trail.fvol", &b, "trailing");
    // Dimensions claiming 10^12 voxels: refused before allocation.
    let mut b = good.clone();
    for o in [16, 24, 32] {
        b[o..o + 8].copy_from_slice(&10_000u64.to_le_bytes());
    }
    let crc = crc32fast::hash(&b[..4092]);
    b[4092..4096].copy_from_slice(&crc.to_le_bytes());
    check("huge.fvol", &b, "exceed");
    // Zero dimension.
    let mut b = good.clone();
    b[16..24].copy_from_slice(&0u64.to_le_bytes());
    let crc = crc32fast::hash(&b[..4092]);
    b[4092..4096].copy_from_slice(&crc.to_le_bytes());
    check("zero.fvol", &b, "dimension 0");
    // An empty file.
    let p = t.write("empty.fvol", b"");
    expect_format(fvol::read(&p), &p, "magic");
}

/// The streaming reader reads any range of planes (an empty one too), refuses ranges outside
/// the volume, and checks the footer when it opens (a flipped footer magic byte is refused
/// before any sample is read).
#[test]
fn the_streaming_reader_reads_planes_and_checks_the_footer_on_open() {
    let t = TempDir::new("fvol-reader");
    let vol = Volume::from_fn([5, 4, 6], [1.0, 2.0, 0.5], |i, j, k| {
        (i + 10 * j + 100 * k) as f32
    })
    .unwrap();
    let path = t.join("v.fvol");
    fvol::write(&path, &vol, &StoreInfo::default()).unwrap();
    let r = fvol::FvolReader::open(&path).unwrap();
    r.verify().unwrap();
    let mut planes = vec![0f32; 5 * 4 * 2];
    r.read_planes(2..4, &mut planes).unwrap();
    assert_eq!(planes, vol.data()[2 * 20..4 * 20]);
    r.read_planes(3..3, &mut []).unwrap();
    assert!(r.read_planes(5..7, &mut [0f32; 40]).is_err());
    assert!(r.read_planes(0..1, &mut [0f32; 3]).is_err());
    assert_eq!(r.read_volume().unwrap(), vol);
    let mut b = std::fs::read(&path).unwrap();
    let n = b.len();
    b[n - 3] ^= 1; // inside the footer magic
    std::fs::write(&path, &b).unwrap();
    let e = fvol::FvolReader::open(&path).unwrap_err().to_string();
    assert!(e.contains("v.fvol") && e.contains("footer"), "{e}");
}

/// The body checksum checked in parts (as the ranks of a distributed prepare do): any split
/// into consecutive parts verifies a good file, a flipped sample byte fails whichever part
/// holds it, and parts that do not cover the body are refused.
#[test]
fn the_body_checksum_verifies_in_parts() {
    let t = TempDir::new("fvol-parts");
    let vol = Volume::from_fn([7, 5, 9], [1.0; 3], |i, j, k| (i * j + k) as f32).unwrap();
    let path = t.join("v.fvol");
    fvol::write(&path, &vol, &StoreInfo::default()).unwrap();
    let crcs = |r: &fvol::FvolReader, n: usize| -> Vec<(u32, u64)> {
        (0..n)
            .map(|i| {
                let p = r.body_part(i, n);
                (r.body_crc(p.clone()).unwrap(), p.end - p.start)
            })
            .collect()
    };
    let r = fvol::FvolReader::open(&path).unwrap();
    for n in [1, 2, 3, 7, 5000] {
        r.verify_parts(&crcs(&r, n)).unwrap();
    }
    let mut short = crcs(&r, 3);
    short.pop();
    let e = r.verify_parts(&short).unwrap_err().to_string();
    assert!(e.contains("do not cover"), "{e}");
    let mut b = std::fs::read(&path).unwrap();
    let len = b.len();
    b[len - 200] ^= 1; // a sample byte
    std::fs::write(&path, &b).unwrap();
    let r = fvol::FvolReader::open(&path).unwrap();
    for n in [1, 2, 3] {
        let e = r.verify_parts(&crcs(&r, n)).unwrap_err().to_string();
        assert!(e.contains("checksum mismatch"), "{e}");
    }
}
