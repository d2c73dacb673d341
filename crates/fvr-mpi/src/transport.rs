//! [`Mpi`]: the distributed prepare's collectives over `MPI_COMM_WORLD`.

use fvr_store::{Communicator, Result, StoreError};
use mpi::datatype::{Partition, PartitionMut};
use mpi::topology::Communicator as _;
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use mpi::Count;

/// MPI, initialised for the life of the value (finalised when it is dropped).
pub struct Mpi {
    _universe: mpi::environment::Universe,
    world: SimpleCommunicator,
}

impl Mpi {
    /// Initialises MPI (once per process).
    pub fn init() -> Result<Mpi> {
        let universe = mpi::initialize().ok_or_else(|| {
            StoreError::Distributed("MPI was already initialised in this process".into())
        })?;
        let world = universe.world();
        Ok(Mpi {
            _universe: universe,
            world,
        })
    }

    /// Ends the job on every rank with `code` (what a rank that cannot go on does when the
    /// others may be waiting in a collective).
    pub fn abort(&self, code: i32) -> ! {
        self.world.abort(code)
    }

    /// Waits until every rank has reached this call.
    pub fn barrier(&self) {
        self.world.barrier()
    }
}

/// Counts as MPI's `int`, or an error naming the block that is too large for one message.
fn counts(c: &[usize], what: &str) -> Result<(Vec<Count>, Vec<Count>)> {
    let mut displs = Vec::with_capacity(c.len());
    let mut at: usize = 0;
    for _ in c {
        displs.push(Count::try_from(at).map_err(|_| too_large(at, what))?);
        at += c[displs.len() - 1];
    }
    Count::try_from(at).map_err(|_| too_large(at, what))?;
    let c = c
        .iter()
        .map(|&v| Count::try_from(v).map_err(|_| too_large(v, what)))
        .collect::<Result<_>>()?;
    Ok((c, displs))
}

fn too_large(n: usize, what: &str) -> StoreError {
    StoreError::Distributed(format!(
        "{what}: {n} values exceed MPI's count limit of {} per rank and exchange; use more \
         ranks",
        Count::MAX
    ))
}

impl Communicator for Mpi {
    fn rank(&self) -> usize {
        self.world.rank() as usize
    }

    fn size(&self) -> usize {
        self.world.size() as usize
    }

    fn all_to_all(
        &self,
        send: &[f32],
        send_counts: &[usize],
        recv: &mut [f32],
        recv_counts: &[usize],
    ) -> Result<()> {
        let (sc, sd) = counts(send_counts, "all-to-all send")?;
        let (rc, rd) = counts(recv_counts, "all-to-all receive")?;
        let s = Partition::new(send, sc, sd);
        let mut r = PartitionMut::new(recv, rc, rd);
        self.world.all_to_all_varcount_into(&s, &mut r);
        Ok(())
    }

    fn all_gather(&self, mine: &[u8]) -> Result<Vec<Vec<u8>>> {
        // One byte more than the message, so no buffer is ever empty (Open MPI refuses the
        // null pointer of an empty one).
        let mine = [mine, &[0]].concat();
        let n = Count::try_from(mine.len()).map_err(|_| too_large(mine.len(), "all-gather"))?;
        let mut lens = vec![0 as Count; self.size()];
        self.world.all_gather_into(&n, &mut lens[..]);
        let lens: Vec<usize> = lens.iter().map(|&l| l as usize).collect();
        let (c, d) = counts(&lens, "all-gather")?;
        let mut buf = vec![0u8; lens.iter().sum()];
        {
            let mut p = PartitionMut::new(&mut buf[..], c, d);
            self.world.all_gather_varcount_into(&mine[..], &mut p);
        }
        let mut out = Vec::with_capacity(lens.len());
        let mut at = 0;
        for l in lens {
            out.push(buf[at..at + l - 1].to_vec());
            at += l;
        }
        Ok(out)
    }
}
