//! fvr past one machine: MPI as the transport of the distributed prepare
//! ([`fvr_store::prepare_distributed`]) and the split of a render's views over ranks.
//!
//! The `mpi` feature (the `mpi` crate over the system's MPI, e.g. Debian's
//! `libopenmpi-dev`) adds `Mpi`, a [`fvr_store::Communicator`] over `MPI_COMM_WORLD`.
//! Without it the crate needs no MPI and holds only [`launched_by_mpi`] and [`view_share`].

use std::ops::Range;

/// Whether this process was started by an MPI launcher (`mpirun`/`mpiexec` of Open MPI,
/// MPICH or Intel MPI, or Slurm's PMI): the variables the launchers set for their ranks.
/// A binary with MPI run by hand stays a single process and never initialises MPI.
pub fn launched_by_mpi() -> bool {
    [
        "OMPI_COMM_WORLD_SIZE",
        "PMI_SIZE",
        "PMIX_RANK",
        "MPI_LOCALNRANKS",
    ]
    .iter()
    .any(|v| std::env::var_os(v).is_some())
}

/// The views of `count` that rank `rank` of `ranks` renders: a contiguous run, the runs of
/// consecutive ranks consecutive and together every view once, sizes differing by at most
/// one.
pub fn view_share(count: usize, ranks: usize, rank: usize) -> Range<usize> {
    let ranks = ranks.max(1);
    count * rank / ranks..count * (rank + 1) / ranks
}

#[cfg(feature = "mpi")]
mod transport;

#[cfg(feature = "mpi")]
pub use transport::Mpi;

#[cfg(test)]
mod tests {
    use super::view_share;

    #[test]
    fn the_shares_cover_every_view_once_in_order() {
        for count in [0, 1, 5, 8, 72] {
            for ranks in 1..=9 {
                let all: Vec<usize> = (0..ranks)
                    .flat_map(|r| view_share(count, ranks, r))
                    .collect();
                assert_eq!(all, (0..count).collect::<Vec<_>>(), "{count} over {ranks}");
                let sizes: Vec<usize> = (0..ranks)
                    .map(|r| view_share(count, ranks, r).len())
                    .collect();
                let (lo, hi) = (sizes.iter().min().unwrap(), sizes.iter().max().unwrap());
                assert!(hi - lo <= 1, "{sizes:?}");
            }
        }
    }
}
