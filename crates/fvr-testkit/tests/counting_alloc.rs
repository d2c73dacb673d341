//! `CountingAlloc` and `allocations`: what they count, and what they do not.

use fvr_testkit::{allocations, CountingAlloc};

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

#[test]
fn counts_the_calling_threads_requests() {
    let (len, seen) = allocations(|| {
        let big = std::hint::black_box(vec![1u8; 3 << 20]);
        let small: Vec<Vec<u8>> = (0..100).map(|_| vec![0u8; 1000]).collect();
        big.len() + small.len()
    });
    assert_eq!(len, (3 << 20) + 100);
    assert!(seen.largest >= 3 << 20, "{seen:?}");
    assert!(seen.total >= (3 << 20) + 100 * 1000, "{seen:?}");
    // A growing vector counts its reallocations' new sizes.
    let (_, grown) = allocations(|| {
        let mut v = Vec::<u8>::new();
        for i in 0..(1 << 20) {
            v.push(i as u8);
        }
        std::hint::black_box(v)
    });
    assert!(grown.largest >= 1 << 20, "{grown:?}");
    // Nothing allocated: nothing counted.
    let (_, none) = allocations(|| std::hint::black_box(1 + 1));
    assert_eq!((none.largest, none.total), (0, 0));
}

#[test]
fn other_threads_and_nested_calls() {
    let (_, seen) = allocations(|| {
        std::thread::scope(|s| {
            s.spawn(|| std::hint::black_box(vec![0u8; 8 << 20]).len());
        });
    });
    assert!(
        seen.largest < 8 << 20,
        "another thread's request counted: {seen:?}"
    );
    let (_, outer) = allocations(|| {
        let (_, inner) = allocations(|| std::hint::black_box(vec![0u8; 2 << 20]).len());
        assert!(inner.largest >= 2 << 20);
        std::hint::black_box(vec![0u8; 1000]).len()
    });
    // The outer call sees what the nested one counted.
    assert!(outer.largest >= 2 << 20, "{outer:?}");
    assert!(outer.total >= (2 << 20) + 1000, "{outer:?}");
}
