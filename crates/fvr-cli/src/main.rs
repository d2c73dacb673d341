//! `fvr`: Fourier volume rendering from the command line. A thin layer over the library
//! crates: argument parsing, file handling, progress and timing messages.

mod bench;
mod cache;
mod coeffs;
mod common;
mod demo;
mod info;
mod ingest;
#[cfg(feature = "mpi")]
mod mpi;
mod phantom;
mod prepare;
mod progress;
mod render;
mod view;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// `fvr --version`: the version and the optional features built in (the MPI tests look for
/// `features: mpi`).
const LONG_VERSION: &str = if cfg!(feature = "mpi") {
    concat!(env!("CARGO_PKG_VERSION"), "\nfeatures: mpi")
} else {
    concat!(env!("CARGO_PKG_VERSION"), "\nfeatures: none")
};

#[derive(Parser)]
#[command(
    name = "fvr",
    version,
    long_version = LONG_VERSION,
    about = "Fourier volume rendering: X-ray-like projections and contours of CT/MRI volumes"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render projections of a volume through its Fourier transform.
    Render(render::RenderArgs),
    /// Render the same view by marching rays through the volume (the spatial-domain check).
    Reference(render::ReferenceArgs),
    /// Write a test volume with a known answer.
    Phantom(phantom::PhantomArgs),
    /// Render the built-in Shepp–Logan phantom as a turntable: no input needed.
    Demo(demo::DemoArgs),
    /// Print the spherical-harmonic coefficients of a transfer function.
    Coeffs(coeffs::CoeffsArgs),
    /// Time views rendered from a prepared spectrum (per stage, frames per second).
    Bench(bench::BenchArgs),
    /// Read any supported volume (NRRD, NIfTI, MetaImage, DICOM, raw) into a .fvol store.
    Ingest(ingest::IngestArgs),
    /// Print the header of a volume, .fvol volume store, .fvrs spectrum store or EXR image.
    Info(info::InfoArgs),
    /// Compute a volume's spectra once into a store file (out of core within --memory).
    Prepare(prepare::PrepareArgs),
    /// List, clear or trim the cache of prepared stores.
    Cache(cache::CacheArgs),
    /// Turn a volume by hand in a window: draft frames while it moves, exact when still.
    View(view::ViewCmdArgs),
}

/// Restores the default action of SIGPIPE, which Rust's runtime sets to "ignore": then
/// `fvr info big.fvol | head` ends quietly when `head` closes the pipe, as Unix tools do,
/// instead of panicking on the failed write to stdout.
#[cfg(unix)]
fn default_sigpipe() {
    // SAFETY: called first thing in `main`, before any other thread exists; `signal` with
    // SIG_DFL installs no handler code, it only resets the disposition of one signal.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

#[cfg(not(unix))]
fn default_sigpipe() {}

fn main() -> ExitCode {
    default_sigpipe();
    // A render or prepare waiting for another process's prepare of the same cache key says so.
    fvr_store::set_lock_wait_hook(Some(|w| eprintln!("fvr: {w}")));
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Render(a) => render_command(a),
        Command::Reference(a) => render::run_reference(a),
        Command::Phantom(a) => phantom::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Coeffs(a) => coeffs::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Ingest(a) => ingest::run(a),
        Command::Info(a) => info::run(a),
        Command::Prepare(a) => prepare_command(a),
        Command::Cache(a) => cache::run(a),
        Command::View(a) => view::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            print_error(&e);
            ExitCode::FAILURE
        }
    }
}

/// `fvr prepare`, shared by the ranks when an MPI launcher started this process.
fn prepare_command(a: prepare::PrepareArgs) -> anyhow::Result<()> {
    #[cfg(feature = "mpi")]
    if fvr_mpi::launched_by_mpi() {
        return mpi::prepare(a);
    }
    prepare::run(a)
}

/// `fvr render`, shared by the ranks when an MPI launcher started this process.
fn render_command(a: render::RenderArgs) -> anyhow::Result<()> {
    #[cfg(feature = "mpi")]
    if fvr_mpi::launched_by_mpi() {
        return mpi::render(a);
    }
    render::run_render(a)
}

/// How an error ends the process: "fvr: error: " and its chain ([`error_chain`]) on stderr.
pub(crate) fn print_error(e: &anyhow::Error) {
    eprintln!("fvr: error: {}", error_chain(e));
}

/// The error and its causes joined by ": ", each cause left out when the text so far already
/// says it (errors such as `VolumeError::Io` print their source themselves and also return it
/// as the source, which `{:#}` would print twice).
pub(crate) fn error_chain(e: &anyhow::Error) -> String {
    let mut text = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !text.contains(&c) {
            text.push_str(": ");
            text.push_str(&c);
        }
    }
    text
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_cause_the_message_already_says_is_not_repeated() {
        let io = std::io::Error::other("No space left on device");
        let e = fvr_volume::VolumeError::io("/x/out.fvol", io);
        let e = anyhow::Error::new(e);
        assert_eq!(
            super::error_chain(&e),
            "/x/out.fvol: No space left on device"
        );
        let e = e.context("writing the store");
        assert_eq!(
            super::error_chain(&e),
            "writing the store: /x/out.fvol: No space left on device"
        );
    }
}
