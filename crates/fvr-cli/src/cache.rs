//! `fvr cache`: list, clear and trim the store cache.

use anyhow::Result;
use fvr_spectrum::Band;
use fvr_store::{cache_dir, format_size, hex, parse_size};
use std::time::{Duration, SystemTime};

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
    List {
        /// One JSON array of objects (name, path, kind, bytes, last_used_unix, unused_seconds,
        /// and for stores dims, spacing, pad, kernel, precision, codec, bands, modes,
        /// input_hash, fvr_version, format_version, source, created_unix).
        #[arg(long)]
        json: bool,
    },
    /// Remove every store and quarantined store, and the temporary files of prepares that are
    /// no longer running (a running prepare's are kept; where that cannot be told, those older
    /// than an hour).
    Clear,
    /// Remove quarantined stores and the temporary files of prepares no longer running (as
    /// clear), stores not used within --max-age, then least recently used stores until the
    /// stores total at most --max-size; prints each file removed and why.
    Gc {
        /// Total size of the stores kept, e.g. 20GiB, 500MiB, or `none`.
        #[arg(long, default_value = "20GiB", value_parser = size_limit)]
        max_size: Limit<u64>,
        /// Remove stores not used for longer than this: e.g. 30d, 12h, 90min, or `none`.
        #[arg(long, default_value = "30d", value_parser = age_limit)]
        max_age: Limit<Duration>,
        /// Print what would be removed; remove nothing.
        #[arg(long)]
        dry_run: bool,
    },
}

/// A limit of `cache gc`, or none.
#[derive(Clone, Copy, Debug)]
pub struct Limit<T>(Option<T>);

fn size_limit(s: &str) -> Result<Limit<u64>, String> {
    if s.trim().eq_ignore_ascii_case("none") {
        return Ok(Limit(None));
    }
    parse_size(s).map(|v| Limit(Some(v)))
}

/// `30d`, `12h`, `90min`, `45s` (or `none`).
fn age_limit(s: &str) -> Result<Limit<Duration>, String> {
    let t = s.trim();
    if t.eq_ignore_ascii_case("none") {
        return Ok(Limit(None));
    }
    let split = t.find(|c: char| !c.is_ascii_digit()).unwrap_or(t.len());
    let (n, unit) = t.split_at(split);
    let n: u64 = n.parse().map_err(|_| {
        format!("{s:?}: expected a whole number and a unit (30d, 12h, 90min, 45s) or none")
    })?;
    let secs = match unit.trim() {
        "d" => 86_400,
        "h" => 3600,
        "min" | "m" => 60,
        "s" => 1,
        u => return Err(format!("{s:?}: unknown unit {u:?} (d, h, min, s)")),
    };
    n.checked_mul(secs)
        .map(|v| Limit(Some(Duration::from_secs(v))))
        .ok_or_else(|| format!("{s:?}: too long"))
}

/// The modes a store's bands serve.
fn modes_of(bands: &[Band]) -> Vec<&'static str> {
    let mut modes = Vec::new();
    if bands.contains(&Band::Density) {
        modes.push("xray");
    }
    if bands.iter().any(|b| matches!(b, Band::Moment { .. })) {
        modes.push("xray depth-cue");
    }
    if bands.iter().any(|b| matches!(b, Band::Sh { .. })) {
        modes.extend(["contour", "shaded"]);
    }
    if bands.iter().any(|b| matches!(b, Band::Combined { .. })) {
        modes.push("combined views (a turntable or view list)");
    }
    modes
}

fn unix_seconds(t: SystemTime) -> u64 {
    t.duration_since(SystemTime::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0)
}

/// One `cache list --json` entry.
fn entry_json(e: &fvr_store::CacheEntry) -> serde_json::Value {
    let name = e
        .path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let kind = match (&e.manifest, e.temporary) {
        _ if e.quarantined => "quarantined",
        (_, true) => "temporary",
        (None, false) => "unreadable",
        (Some(_), false) => "store",
    };
    let unused = SystemTime::now()
        .duration_since(e.modified)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let mut v = serde_json::json!({
        "name": name,
        "path": e.path.display().to_string(),
        "kind": kind,
        "bytes": e.bytes,
        "last_used_unix": unix_seconds(e.modified),
        "unused_seconds": unused,
    });
    if let Some(m) = &e.manifest {
        v["dims"] = serde_json::json!(m.dims);
        v["spacing"] = serde_json::json!(m.spacing);
        v["pad"] = serde_json::json!(m.pad);
        v["kernel"] = serde_json::json!(format!("{}:{}", m.kernel.family, m.kernel.width));
        v["precision"] = serde_json::json!(m.precision.to_string());
        v["codec"] = serde_json::json!(m.codec.to_string());
        v["bands"] = serde_json::json!(bands_summary(m));
        v["band_count"] = serde_json::json!(m.bands.len());
        v["modes"] = serde_json::json!(modes_of(&m.bands));
        v["input_hash"] = serde_json::json!(hex(&m.content_hash));
        v["fvr_version"] = serde_json::json!(m.fvr_version);
        v["format_version"] = serde_json::json!(m.format_version);
        // Version 4 on: where the volume came from and when the store was made.
        v["source"] = serde_json::json!((!m.source.is_empty()).then_some(&m.source));
        v["created_unix"] = serde_json::json!((m.created_unix != 0).then_some(m.created_unix));
    }
    v
}

/// `, from FILE (made DATE)` of a store that records them (format version 4 on).
fn source_note(m: &fvr_store::Manifest) -> String {
    let mut s = String::new();
    if !m.source.is_empty() {
        s.push_str(&format!(", from {}", m.source));
    }
    if m.created_unix != 0 {
        s.push_str(&format!(
            " (made {})",
            fvr_core::utc_iso8601(m.created_unix)
        ));
    }
    s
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

/// A store's bands in short: "density + 15 SH (L = 4)"; for a store shaped by its views
/// "9 combined of 45 SH (L = 8), for a set of views".
pub(crate) fn bands_summary(m: &fvr_store::Manifest) -> String {
    match &m.combination {
        Some(c) => format!(
            "{} combined of {}, for a set of views",
            c.rank(),
            sources_summary(&c.sources)
        ),
        None => sources_summary(&m.bands),
    }
}

/// Bands of the density, SH and moment kinds in short: "density + 15 SH (L = 4)".
fn sources_summary(bands: &[Band]) -> String {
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
        CacheAction::List { json: true } => {
            let entries = fvr_store::list_cache(&dir)?;
            let all: Vec<serde_json::Value> = entries.iter().map(entry_json).collect();
            println!("{}", serde_json::to_string_pretty(&all)?);
        }
        CacheAction::List { json: false } => {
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
                            "{}x{}x{} pad {} {}:{} {} {}{}, {} ({}), input {}{}",
                            m.dims[0],
                            m.dims[1],
                            m.dims[2],
                            m.pad,
                            m.kernel.family,
                            m.kernel.width,
                            m.precision,
                            m.codec,
                            if m.shuffle { "+shuffle" } else { "" },
                            bands_summary(m),
                            modes_of(&bands).join(", "),
                            &hex(&m.content_hash)[..16],
                            source_note(m),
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
        CacheAction::Gc {
            max_size,
            max_age,
            dry_run,
        } => {
            let policy = fvr_store::GcPolicy {
                max_bytes: max_size.0,
                max_unused: max_age.0,
                dry_run,
                ..Default::default()
            };
            let report = fvr_store::gc_cache_with(&dir, &policy)?;
            let verb = if dry_run { "would remove" } else { "removed" };
            for (path, bytes, why) in &report.files {
                let name = path.file_name().unwrap_or_default().to_string_lossy();
                println!("{verb} {name}  {:>10}  {why}", format_size(*bytes));
            }
            let r = &report.removed;
            println!(
                "{verb} {} file(s), {}{}; {} of stores left in {} (limits: {}, unused {})",
                r.files,
                format_size(r.bytes),
                idle_locks(r),
                format_size(r.kept_bytes),
                dir.display(),
                max_size.0.map_or("no size limit".into(), |b| format!(
                    "at most {}",
                    format_size(b)
                )),
                max_age.0.map_or("at any age".into(), |d| format!(
                    "at most {} d",
                    d.as_secs_f64() / 86_400.0
                )),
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
