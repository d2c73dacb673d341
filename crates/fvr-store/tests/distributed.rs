//! The distributed prepare (threads as ranks) against the single-process out-of-core one.

mod common;

use common::*;
use fvr_core::content_hash;
use fvr_spectrum::{Band, KernelChoice};
use fvr_store::{
    prepare_distributed, thread_communicators, DistReport, Input, Precision, PrepareOptions,
    Result, SpectrumStore, StoreError, Transform, FOOTER_LEN, INDEX_ENTRY_LEN,
};
use fvr_volume::Volume;
use std::path::Path;

/// Runs the prepare on `ranks` threads; every rank's result.
fn run(ranks: usize, vol: &Volume, opts: &PrepareOptions, out: &Path) -> Vec<Result<DistReport>> {
    let comms = thread_communicators(ranks);
    std::thread::scope(|s| {
        let handles: Vec<_> = comms
            .iter()
            .map(|c| {
                s.spawn(move || {
                    prepare_distributed(c, &Input::Memory(vol), opts, content_hash(vol), out)
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    })
}

/// The bytes of the header, bricks and index (everything before the manifest).
fn bricks_and_index(bytes: &[u8]) -> &[u8] {
    let f = &bytes[bytes.len() - FOOTER_LEN..];
    let index = u64::from_le_bytes(f[0..8].try_into().unwrap()) as usize;
    let count = u64::from_le_bytes(f[8..16].try_into().unwrap()) as usize;
    &bytes[..index + count * INDEX_ENTRY_LEN]
}

/// Uncompressed f32 stores: for 1, 2, 3 and 7 ranks (more ranks than brick rows, so some
/// ranks hold no rows, and odd plane counts) the header, every brick and the index are byte
/// for byte those of the single-process out-of-core prepare; only the manifest's `transform`
/// differs.
#[test]
fn uncompressed_stores_equal_the_single_process_out_of_core_store_byte_for_byte() {
    let tmp = TempDir::new("dist");
    let cases: [([usize; 3], f64, KernelChoice, Vec<Band>); 2] = [
        (
            [13, 10, 9],
            2.0,
            KernelChoice::ExpSemicircle { width: 7 },
            vec![Band::Density],
        ),
        (
            [9, 12, 7],
            1.5,
            KernelChoice::ExpSemicircle { width: 5 },
            [vec![Band::Density], sh_bands(2)].concat(),
        ),
    ];
    for (dims, pad, kernel, bands) in cases {
        let vol = volume(dims, [1.0, 0.9, 1.2], 5);
        let opts = PrepareOptions {
            pad,
            kernel,
            bands,
            brick: [3, 2],
            memory: 1 << 30,
            transform: Transform::OutOfCore,
            ..Default::default()
        };
        let single = store_bytes(&vol, &opts, tmp.path());
        for ranks in [1, 2, 3, 7] {
            let out = tmp.join(format!("d{ranks}.fvrs"));
            let reports = run(ranks, &vol, &opts, &out);
            for (r, rep) in reports.iter().enumerate() {
                let rep = rep.as_ref().unwrap();
                assert_eq!(rep.rank, r);
                assert_eq!(rep.seconds.len(), ranks);
            }
            let plan = &reports[0].as_ref().unwrap().plan;
            assert_eq!(plan.planes.iter().map(|p| p.len()).sum::<usize>(), dims[2]);
            let bytes = std::fs::read(&out).unwrap();
            assert_eq!(
                bricks_and_index(&bytes),
                bricks_and_index(&single),
                "{dims:?} on {ranks} ranks"
            );
            let store = SpectrumStore::open_with_cache(&out, 1 << 24).unwrap();
            assert_eq!(store.manifest().transform, "distributed");
            assert_eq!(
                max_rel_diff(&store, &open_bytes(single.clone(), 1 << 24)),
                0.0
            );
        }
    }
    // Only the finished stores are left: no temporary file.
    let left: Vec<String> = tmp
        .listing()
        .into_iter()
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

/// Compressed f16 bricks (written at their zstd bound's slots, holes between) decode to the
/// same values as the single-process store's.
#[test]
fn compressed_f16_stores_decode_to_the_single_process_values() {
    let tmp = TempDir::new("dist-zstd");
    let vol = volume([12, 11, 10], [1.0; 3], 9);
    let opts = PrepareOptions {
        precision: Precision::F16,
        shuffle: true,
        zstd_level: 3,
        brick: [4, 3],
        memory: 1 << 30,
        transform: Transform::OutOfCore,
        ..Default::default()
    };
    let single = open_bytes(store_bytes(&vol, &opts, tmp.path()), 1 << 24);
    let out = tmp.join("z.fvrs");
    for r in run(2, &vol, &opts, &out) {
        r.unwrap();
    }
    let store = SpectrumStore::open_with_cache(&out, 1 << 24).unwrap();
    store.verify().unwrap();
    assert_eq!(max_rel_diff(&store, &single), 0.0);
}

/// A budget too small for a rank's share fails on every rank, naming the ranks, before any
/// file is made.
#[test]
fn a_budget_too_small_for_a_rank_fails_everywhere_and_writes_nothing() {
    let tmp = TempDir::new("dist-budget");
    let vol = volume([16, 16, 16], [1.0; 3], 2);
    let opts = PrepareOptions {
        memory: 100_000,
        ..Default::default()
    };
    let out = tmp.join("b.fvrs");
    for r in run(2, &vol, &opts, &out) {
        let e = r.unwrap_err();
        assert!(matches!(e, StoreError::Distributed(_)), "{e}");
        let msg = e.to_string();
        assert!(
            msg.contains("planning on 2 of 2 ranks") && msg.contains("rank 1: memory budget"),
            "{msg}"
        );
    }
    assert!(tmp.listing().is_empty(), "{:?}", tmp.listing());
}

/// From a `.fvol` each rank reads its planes and checksums its share of the file: the store
/// equals the single-process one from the same file; a flipped sample byte is refused by
/// every rank before anything is written.
#[test]
fn a_streamed_fvol_is_checked_in_shares_and_gives_the_same_store() {
    let tmp = TempDir::new("dist-fvol");
    let vol = volume([10, 9, 11], [1.0; 3], 3);
    let path = tmp.join("v.fvol");
    fvr_volume::fvol::write(&path, &vol, &Default::default()).unwrap();
    let opts = PrepareOptions {
        bands: [vec![Band::Density], sh_bands(2)].concat(),
        brick: [2, 3],
        memory: 1 << 30,
        transform: Transform::OutOfCore,
        ..Default::default()
    };
    let reader = fvr_volume::fvol::FvolReader::open(&path).unwrap();
    let hash = reader.header().content_hash;
    let single =
        fvr_store::prepare_into(&Input::Fvol(&reader), &opts, hash, tmp.path(), Vec::new())
            .unwrap()
            .out;
    let prepare = |out: &Path| -> Vec<Result<DistReport>> {
        let comms = thread_communicators(3);
        let reader = &reader;
        std::thread::scope(|s| {
            let h: Vec<_> = comms
                .iter()
                .map(|c| {
                    let opts = &opts;
                    s.spawn(move || prepare_distributed(c, &Input::Fvol(reader), opts, hash, out))
                })
                .collect();
            h.into_iter().map(|h| h.join().unwrap()).collect()
        })
    };
    let out = tmp.join("d.fvrs");
    for r in prepare(&out) {
        r.unwrap();
    }
    assert_eq!(
        bricks_and_index(&std::fs::read(&out).unwrap()),
        bricks_and_index(&single)
    );
    let mut b = std::fs::read(&path).unwrap();
    let at = b.len() - 300;
    b[at] ^= 0x10;
    std::fs::write(&path, &b).unwrap();
    let reader = fvr_volume::fvol::FvolReader::open(&path).unwrap();
    let bad = tmp.join("bad.fvrs");
    let comms = thread_communicators(3);
    let results: Vec<Result<DistReport>> = std::thread::scope(|s| {
        let h: Vec<_> = comms
            .iter()
            .map(|c| {
                let (reader, opts, bad) = (&reader, &opts, &bad);
                s.spawn(move || prepare_distributed(c, &Input::Fvol(reader), opts, hash, bad))
            })
            .collect();
        h.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for r in results {
        let e = r.unwrap_err().to_string();
        assert!(e.contains("checksum mismatch"), "{e}");
    }
    assert!(!bad.exists());
}
