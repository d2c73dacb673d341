//! `mpirun -n R fvr prepare|render …` (feature `mpi`): the flags mapped onto the library's
//! distributed prepare ([`fvr::prepare_distributed`]) and a render's share of the views, what
//! rank 0 reports, and how an error ends the job.
//!
//! An error every rank has (agreed collectively) is printed once, by rank 0, and every rank
//! exits with status 1 after a barrier (so no rank exits before rank 0 has said it) and
//! finalising MPI. An error only one rank knows (its input cannot
//! be read, a frame cannot be written) is printed naming the rank, and that rank aborts the
//! job (`MPI_Abort`), since the others may be waiting for it in a collective.

use crate::prepare::PrepareArgs;
use crate::render::{RenderArgs, Share};
use anyhow::{anyhow, Result};
use fvr_mpi::Mpi;
use fvr_store::{format_size, Communicator, DistReport, StoreError};
use std::time::Instant;

/// How an error ends the job.
enum Failure {
    /// Every rank has it.
    Collective(anyhow::Error),
    /// Only this rank has it.
    Local(anyhow::Error),
}

/// An error the ranks agreed on (every rank returns it).
#[derive(Debug)]
struct Agreed(String);

impl std::fmt::Display for Agreed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Agreed {}

fn end(comm: Mpi, r: Result<(), Failure>) -> Result<()> {
    match r {
        Ok(()) => Ok(()),
        Err(Failure::Collective(e)) => {
            // Rank 0 says it before any rank exits: a rank that exits non-zero first makes
            // mpirun end the others, rank 0 with its message unsaid (and, in a prepare, its
            // temporary file not yet removed: the library has removed it by now).
            if comm.rank() == 0 {
                crate::print_error(&e);
            }
            comm.barrier();
            drop(comm);
            std::process::exit(1)
        }
        Err(Failure::Local(e)) => {
            eprintln!(
                "fvr: error: rank {} of {}: {}",
                comm.rank(),
                comm.size(),
                crate::error_chain(&e)
            );
            comm.abort(1)
        }
    }
}

/// `mpirun -n R fvr prepare INPUT … -o STORE`.
pub fn prepare(a: PrepareArgs) -> Result<()> {
    let comm = Mpi::init()?;
    let r = prepare_on(&comm, a);
    end(comm, r)
}

fn prepare_on(comm: &Mpi, mut a: PrepareArgs) -> Result<(), Failure> {
    let (rank, ranks) = (comm.rank(), comm.size());
    a.quiet |= rank > 0;
    let out = a.output.clone().ok_or_else(|| {
        Failure::Collective(anyhow!(
            "under mpirun, prepare writes the store named by -o, in a directory every rank \
             sees (the cache of one machine is not shared)"
        ))
    })?;
    if a.transform != fvr_store::Transform::Auto || a.temp_dir.is_some() {
        return Err(Failure::Collective(anyhow!(
            "--transform and --temp-dir do not apply under mpirun: the transform is \
             slab-decomposed over the ranks, in their memory"
        )));
    }
    let opts = a.options().map_err(Failure::Collective)?;
    if !a.quiet {
        for mode in a.modes().map_err(Failure::Collective)? {
            if let Some(d) = &mode.degree {
                crate::common::log_degree(mode.request.kind.name(), d);
            }
        }
    }
    crate::common::check_output_path(&out).map_err(Failure::Collective)?;
    let start = Instant::now();
    let source =
        fvr::open_with(&a.input, &a.read.input_options()).map_err(|e| Failure::Local(e.into()))?;
    crate::common::print_input_notes(&a.input, &source, a.quiet);
    let d = source.dims();
    if !a.quiet {
        eprintln!(
            "fvr: read {} ({}x{}x{}): {:.2} s; {} band(s) on {ranks} rank(s), budget {} per rank",
            a.input.display(),
            d[0],
            d[1],
            d[2],
            start.elapsed().as_secs_f64(),
            opts.bands.len(),
            format_size(opts.memory)
        );
    }
    // Rank 0's progress (its share of each step): plain lines, mpirun's stderr being a pipe.
    let bars = crate::progress::Bars::new(a.quiet).map_err(Failure::Collective)?;
    let prepared = fvr_volume::with_progress(bars, || {
        fvr::prepare_distributed(comm, &source, &opts, &out)
    });
    match prepared {
        Ok(r) => {
            if rank == 0 {
                if !a.quiet {
                    log_report(&r, (d[0] * d[1] * d[2]) as u64);
                }
                println!("{}", out.display());
            }
            Ok(())
        }
        Err(fvr::Error::Store(StoreError::Distributed(m))) => Err(Failure::Collective(anyhow!(m))),
        Err(e) => Err(Failure::Local(e.into())),
    }
}

fn log_report(r: &DistReport, voxels: u64) {
    let m = &r.manifest;
    let p = &r.plan;
    eprintln!(
        "fvr: prepared {} band(s) of {}x{}x{} (padded {}x{}x{}) on {} rank(s), slab-decomposed: \
         {:.2} s, {:.1} Mvoxel/s",
        m.bands.len(),
        m.dims[0],
        m.dims[1],
        m.dims[2],
        m.padded[0],
        m.padded[1],
        m.padded[2],
        p.ranks,
        r.total_seconds,
        voxels as f64 / r.total_seconds / 1e6
    );
    for (k, s) in r.seconds.iter().enumerate() {
        eprintln!(
            "fvr:   rank {k}: planes {:?}, rows {:?}, ~{}: fill {:.2} s, xy FFT {:.2} s, pack \
             {:.2} s, all-to-all {:.2} s, z FFT {:.2} s, encode {:.2} s, write {:.2} s",
            p.planes[k],
            p.rows[k],
            format_size(p.rank_bytes[k]),
            s.fill,
            s.plane_fft,
            s.pack,
            s.exchange,
            s.z_fft,
            s.encode,
            s.write
        );
    }
    let max = |f: fn(&fvr_store::PhaseSeconds) -> f64| r.seconds.iter().map(f).fold(0.0, f64::max);
    eprintln!(
        "fvr: slowest rank: compute {:.2} s, all-to-all {:.2} s ({} between ranks), I/O {:.2} s",
        max(|s| s.compute()),
        max(|s| s.exchange),
        format_size(p.exchange_bytes_per_band * p.bands as u64),
        max(|s| s.write)
    );
    eprintln!(
        "fvr: store {}: {}, {} precision, {}{}, bricks {}x{}",
        r.path.display(),
        format_size(r.file_bytes),
        m.precision,
        m.codec,
        if m.shuffle { " + shuffle" } else { "" },
        m.brick[0],
        m.brick[1]
    );
}

/// `mpirun -n R fvr render STORE --turntable N | --views FILE …`.
pub fn render(a: RenderArgs) -> Result<()> {
    let comm = Mpi::init()?;
    let agree = |local: Result<()>| -> Result<()> {
        let msg = match &local {
            Ok(()) => Vec::new(),
            Err(e) => crate::error_chain(e).into_bytes(),
        };
        let all = comm.all_gather(&msg)?;
        let failed: Vec<String> = all
            .iter()
            .enumerate()
            .filter(|(_, m)| !m.is_empty())
            .map(|(r, m)| format!("rank {r}: {}", String::from_utf8_lossy(m)))
            .collect();
        match failed.as_slice() {
            [] => Ok(()),
            // The same error everywhere (a bad argument, a missing file): said once.
            [first, ..] if all.iter().all(|m| m == &all[0]) => Err(Agreed(
                first
                    .split_once(": ")
                    .map_or(first.clone(), |(_, m)| m.to_string()),
            )
            .into()),
            _ => Err(Agreed(failed.join("; ")).into()),
        }
    };
    let share = Share {
        rank: comm.rank(),
        ranks: comm.size(),
        agree: &agree,
    };
    let r = crate::render::run_render_shared(a, Some(&share)).map_err(|e| {
        if e.downcast_ref::<Agreed>().is_some() {
            Failure::Collective(e)
        } else {
            Failure::Local(e)
        }
    });
    end(comm, r)
}
