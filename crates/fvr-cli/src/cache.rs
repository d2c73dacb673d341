//! `fvr cache`: list, clear and trim the store cache.

use anyhow::Result;
use fvr_spectrum::Band;
use fvr_store::{cache_dir, format_size, hex, parse_size};
use std::time::SystemTime;

#[derive(clap::Args)]
pub struct CacheArgs {
    #[command(subcommand)]
    pub action: CacheAction,
}

#[derive(clap::Subcommand)]
pub enum CacheAction {
    /// Print the cache directory.
    Dir,
    /// List the stores (oldest use first), any temporary files and quarantined stores.
    List,
    /// Remove every store and quarantined store, and the temporary files of prepares that are
    /// no longer running (a running prepare's are kept; where that cannot be told, those older
    /// than an hour).
    Clear,
    /// Remove quarantined stores and the temporary files of prepares no longer running (as
    /// clear), then least recently used stores until the stores total at most --max-size.
    Gc {
        /// e.g. 20GiB, 500MiB.
        #[arg(long, value_parser = parse_size)]
        max_size: u64,
    },
}

fn age(t: SystemTime) -> String {
    let s = SystemTime::now()
        .duration_since(t)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    match s {
        0..=119 => format!("{s} s"),
        120..=7199 => format!("{} min", s / 60),
        7200..=172_799 => format!("{} h", s / 3600),
        _ => format!("{} d", s / 86_400),
    }
}

/// A store's bands in short: "density + 15 SH (L = 4)".
pub(crate) fn bands_summary(bands: &[Band]) -> String {
    let density = bands.contains(&Band::Density);
    let lmax = bands
        .iter()
        .filter_map(|b| match b {
            Band::Sh { l, .. } => Some(*l),
            _ => None,
        })
        .max();
    let moments = bands
        .iter()
        .filter(|b| matches!(b, Band::Moment { .. }))
        .count();
    let mut parts = Vec::new();
    if density {
        parts.push("density".to_string());
    }
    if let Some(l) = lmax {
        let n = bands
            .iter()
            .filter(|b| matches!(b, Band::Sh { .. }))
            .count();
        parts.push(format!("{n} SH (L = {l})"));
    }
    if moments > 0 {
        parts.push(format!("{moments} moments"));
    }
    parts.join(" + ")
}

pub fn run(a: CacheArgs) -> Result<()> {
    let dir = cache_dir();
    match a.action {
        CacheAction::Dir => println!("{}", dir.display()),
        CacheAction::List => {
            let entries = fvr_store::list_cache(&dir)?;
            let mut total = 0;
            for e in &entries {
                total += e.bytes;
                let name = e
                    .path
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default();
                let what = match (&e.manifest, e.temporary) {
                    _ if e.quarantined => {
                        "quarantined (failed its checks; gc and clear remove it)".to_string()
                    }
                    (_, true) => "temporary (unfinished or running prepare)".to_string(),
                    (None, false) => "unreadable".to_string(),
                    (Some(m), false) => {
                        let bands: Vec<Band> = m.bands.clone();
                        format!(
                            "{}x{}x{} pad {} {}:{} {} {}{}, {}, input {}",
                            m.dims[0],
                            m.dims[1],
                            m.dims[2],
                            m.pad,
                            m.kernel.family,
                            m.kernel.width,
                            m.precision,
                            m.codec,
                            if m.shuffle { "+shuffle" } else { "" },
                            bands_summary(&bands),
                            &hex(&m.content_hash)[..16],
                        )
                    }
                };
                println!(
                    "{name}  {:>10}  used {:>7} ago  {what}",
                    format_size(e.bytes),
                    age(e.modified)
                );
            }
            println!(
                "{} file(s), {} in {}",
                entries.len(),
                format_size(total),
                dir.display()
            );
        }
        CacheAction::Clear => {
            let r = fvr_store::clear_cache(&dir, false)?;
            println!(
                "removed {} file(s), {}{} from {}",
                r.files,
                format_size(r.bytes),
                idle_locks(&r),
                dir.display()
            );
        }
        CacheAction::Gc { max_size } => {
            let r = fvr_store::gc_cache(&dir, max_size, fvr_store::STALE_TEMP_AGE)?;
            println!(
                "removed {} file(s), {}{}; {} of stores left in {}",
                r.files,
                format_size(r.bytes),
                idle_locks(&r),
                format_size(r.kept_bytes),
                dir.display()
            );
        }
    }
    Ok(())
}

/// ", and N idle lock file(s)" when a clean-up removed any.
fn idle_locks(r: &fvr_store::Removed) -> String {
    match r.locks {
        0 => String::new(),
        n => format!(" and {n} idle lock file(s)"),
    }
}
