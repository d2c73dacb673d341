//! A store file larger than the process may write (the file-size limit, which here stands
//! for a full disk): the in-core prepare that transforms into the mapped file and the one that
//! writes its bricks both fail with an error naming the file, leave nothing behind, and never
//! fault. Its own test binary, since the limit holds for the whole process.

mod common;

#[cfg(target_os = "linux")]
#[test]
fn a_store_over_the_file_size_limit_is_an_error_not_a_fault() {
    use common::*;
    use fvr_store::{Precision, PrepareOptions, Transform};
    // Without this, exceeding the limit is the signal SIGXFSZ, which ends the process.
    // SAFETY: setting a signal's disposition to "ignore" has no handler to run.
    unsafe { libc::signal(libc::SIGXFSZ, libc::SIG_IGN) };
    let mut old = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: the calls read and lower this process's own limit through a valid pointer.
    assert_eq!(unsafe { libc::getrlimit(libc::RLIMIT_FSIZE, &mut old) }, 0);
    let tmp = TempDir::new("fsize");
    // pad 2: 80³ padded, a half spectrum of ~2.2 MB, over the limit of 1 MiB.
    let vol = volume([40, 40, 40], [1.0; 3], 2);
    let limit = libc::rlimit {
        rlim_cur: 1 << 20,
        rlim_max: old.rlim_max,
    };
    assert_eq!(unsafe { libc::setrlimit(libc::RLIMIT_FSIZE, &limit) }, 0);
    let plain = PrepareOptions {
        transform: Transform::InCore,
        ..Default::default()
    };
    let f16 = PrepareOptions {
        precision: Precision::F16,
        ..plain.clone()
    };
    let mut results = Vec::new();
    for (name, o) in [("mapped", plain), ("written", f16)] {
        let path = tmp.path().join(format!("{name}.fvrs"));
        results.push((name, path.clone(), fvr_store::prepare(&vol, &o, &path)));
    }
    // SAFETY: as above; the old limit is restored before any assertion can fail.
    assert_eq!(unsafe { libc::setrlimit(libc::RLIMIT_FSIZE, &old) }, 0);
    for (name, path, r) in results {
        let e = match r {
            Ok(_) => panic!("{name}: a store over the file-size limit was written"),
            Err(e) => e.to_string(),
        };
        assert!(e.contains(&*path.to_string_lossy()), "{name}: {e}");
        assert!(!path.exists(), "{name}: {} exists", path.display());
    }
    let left: Vec<_> = std::fs::read_dir(tmp.path()).unwrap().collect();
    assert!(left.is_empty(), "files left behind: {left:?}");
}
