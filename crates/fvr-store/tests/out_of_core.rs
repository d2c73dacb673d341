//! The out-of-core transform against the in-core one.

mod common;

use common::*;
use fvr_spectrum::{Band, KernelChoice, PaddedLayout};
use fvr_store::{Codec, OocPlan, Precision, PrepareOptions, Transform};

fn ooc_opts(bands: Vec<Band>, memory: u64, pad: f64, kernel: KernelChoice) -> PrepareOptions {
    PrepareOptions {
        pad,
        kernel,
        bands,
        precision: Precision::F32,
        zstd_level: 0,
        memory,
        brick: [3, 2],
        transform: Transform::OutOfCore,
        ..Default::default()
    }
}

/// dims, pad, kernel, bands, largest budget tried.
type Case = ([usize; 3], f64, KernelChoice, Vec<Band>, u64);

/// Odd and non-power-of-two sizes, budgets that force many slabs and pencil blocks (and a
/// reduced brick height), with the density and SH bands: every stored value, halo included,
/// equals the in-core transform.
#[test]
fn equals_in_core_for_odd_sizes_and_tiny_budgets() {
    let tmp = TempDir::new("ooc");
    let cases: [Case; 5] = [
        (
            [13, 10, 9],
            2.0,
            KernelChoice::ExpSemicircle { width: 7 },
            vec![Band::Density],
            60_000,
        ),
        (
            [11, 7, 15],
            1.5,
            KernelChoice::Linear,
            vec![Band::Density],
            25_000,
        ),
        (
            [9, 12, 7],
            2.0,
            KernelChoice::ExpSemicircle { width: 5 },
            [vec![Band::Density], sh_bands(2)].concat(),
            400_000,
        ),
        (
            [1, 6, 5],
            2.0,
            KernelChoice::ExpSemicircle { width: 7 },
            vec![Band::Density],
            8_000,
        ),
        // An odd number of bands: pairs through one complex FFT and a last band on its own.
        (
            [8, 5, 6],
            1.5,
            KernelChoice::ExpSemicircle { width: 5 },
            [vec![Band::Density], sh_bands(1)].concat(),
            200_000,
        ),
    ];
    for (dims, pad, kernel, bands, memory) in cases {
        let vol = volume(dims, [1.0, 0.9, 1.2], 7);
        let layout = PaddedLayout::new(dims, pad).unwrap();
        let k = kernel.kernel(pad);
        let radius = (bands.len() > 1).then_some(1);
        // The largest budget (from `memory` down) that forces at least three slabs and
        // blocks, or the smallest workable one.
        let mut memory = memory;
        let mut last = None;
        let plan = loop {
            match OocPlan::new(layout, &k, bands.len(), radius, 0, memory, [3, 2]) {
                Ok(p) if p.slabs() >= 3 && p.blocks() >= 3 => break p,
                Ok(p) => last = Some((p, memory)),
                Err(_) => {
                    let (p, m) = last.expect("some budget works");
                    memory = m;
                    break p;
                }
            }
            memory = memory * 4 / 5;
        };
        assert!(plan.slabs() * plan.blocks() >= 6, "{dims:?}: {plan:?}");
        let opts = ooc_opts(bands.clone(), memory, pad, kernel);
        let store = open_bytes(store_bytes(&vol, &opts, tmp.path()), 1 << 24);
        assert_eq!(store.manifest().transform, "out-of-core");
        assert_eq!(store.manifest().brick, plan.brick.map(|v| v as u32));
        let reference = in_core(&vol, &opts);
        let err = max_rel_diff(&store, &reference);
        eprintln!(
            "{dims:?} pad {pad} {kernel}, {} bands, budget {memory}: {} slabs, {} blocks, \
             brick {:?}: max relative difference {err:e}",
            bands.len(),
            plan.slabs(),
            plan.blocks(),
            plan.brick
        );
        assert!(
            err <= 1e-6,
            "{dims:?} pad {pad} {kernel}: max relative error {err:e}"
        );
    }
    // The temporary files were unlinked at once: nothing is left.
    assert_eq!(std::fs::read_dir(tmp.path()).unwrap().count(), 0);
}

/// The plan respects the budget, and refuses one it cannot meet.
#[test]
fn plan_fits_the_budget() {
    let layout = PaddedLayout::new([100, 90, 80], 2.0).unwrap();
    let k = KernelChoice::ExpSemicircle { width: 7 }.kernel(2.0);
    for budget in [4u64 << 20, 16 << 20, 64 << 20, 1 << 30] {
        let p = OocPlan::new(layout, &k, 3, Some(1), 0, budget, [8, 8]).unwrap();
        assert!(p.pass1_bytes <= budget && p.pass2_bytes <= budget, "{p:?}");
        assert!(
            p.block_rows == 180 || p.block_rows % p.brick[0] == 0,
            "{p:?}"
        );
    }
    let err = OocPlan::new(layout, &k, 3, Some(1), 0, 10_000, [8, 8]).unwrap_err();
    assert!(err.to_string().contains("too small"), "{err}");
    // The in-core choice follows the same budget.
    let vol = volume([20, 20, 20], [1.0; 3], 1);
    let mut opts = PrepareOptions {
        memory: 1 << 30,
        ..Default::default()
    };
    assert_eq!(
        fvr_store::choose_transform(vol.dims(), &opts).unwrap(),
        Transform::InCore
    );
    opts.memory = 100_000;
    assert_eq!(
        fvr_store::choose_transform(vol.dims(), &opts).unwrap(),
        Transform::OutOfCore
    );
    assert_eq!(opts.codec(), Codec::None);
    opts.zstd_level = 1;
    assert_eq!(opts.codec(), Codec::Zstd { level: 1 });
}

/// A `.fvol` input streamed slab by slab (with the gradient's halo planes) gives exactly the
/// store of the same volume in memory, in and out of core; its header hash is the one
/// `content_hash` computes.
#[test]
fn streamed_fvol_input_equals_the_volume_in_memory() {
    let tmp = TempDir::new("fvol");
    let vol = volume([14, 11, 13], [1.0, 0.8, 1.1], 21);
    let path = tmp.path().join("v.fvol");
    fvr_volume::fvol::write(&path, &vol, &Default::default()).unwrap();
    let reader = fvr_volume::fvol::FvolReader::open(&path).unwrap();
    let input = fvr_store::Input::Fvol(&reader);
    assert_eq!(input.content_hash(), fvr_core::content_hash(&vol));
    assert_eq!(fvr_core::content_hash(&vol), reader.header().content_hash);
    let bands = [
        vec![
            Band::Density,
            Band::Moment { axis: 0 },
            Band::Moment { axis: 2 },
        ],
        sh_bands(2),
    ]
    .concat();
    for (transform, memory) in [
        (Transform::InCore, 1 << 30),
        (Transform::OutOfCore, 400_000),
    ] {
        let opts = PrepareOptions {
            bands: bands.clone(),
            gradient: fvr_sh::GradientOperator::Gaussian { sigma: 0.8 },
            zstd_level: 0,
            memory,
            brick: [4, 4],
            transform,
            ..Default::default()
        };
        let built =
            fvr_store::prepare_into(&input, &opts, input.content_hash(), tmp.path(), Vec::new())
                .unwrap();
        if let Some(p) = &built.plan {
            assert!(p.slabs() >= 3, "{p:?}");
        }
        let streamed = open_bytes(built.out, 1 << 26);
        let reference = in_core(&vol, &opts);
        assert_eq!(max_rel_diff(&streamed, &reference), 0.0, "{transform}");
    }
    // A corrupt sample is caught by the volume store's checksum before any work.
    let mut b = std::fs::read(&path).unwrap();
    let n = b.len();
    b[n - 100] ^= 1;
    std::fs::write(&path, b).unwrap();
    let f = fvr_volume::fvol::FvolReader::open(&path).unwrap(); // the header is fine
    let err = f.verify().unwrap_err();
    assert!(err.to_string().contains("checksum"), "{err}");
    let opts = PrepareOptions {
        memory: 1 << 30,
        ..Default::default()
    };
    let input = fvr_store::Input::Fvol(&f);
    let err = fvr_store::prepare_into(&input, &opts, [0; 32], tmp.path(), Vec::new())
        .err()
        .unwrap();
    assert!(err.to_string().contains("checksum"), "{err}");
}
