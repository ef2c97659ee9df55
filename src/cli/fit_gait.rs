//! `tanglekit fit-gait FILE --out DIR`: gait parameters from worm-head tracks.

use std::path::PathBuf;
use tanglekit::gait::{self, tracks, FitOptions, Methods};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Tracks: TrackMate spots CSV (1 or 4 header rows), plain track,t,x,y CSV, TrackMate session XML (File > Save) or "Export tracks to XML" file
    pub file: PathBuf,
    /// Output directory (gait.json, gait.csv, PNG figures)
    #[arg(long)]
    pub out: PathBuf,
    /// Estimator(s): paper, likelihood or both
    #[arg(long, default_value = "both")]
    pub method: String,
    /// Cut-off period of the paper's low-pass filter, e.g. 15ms or 1.5s (default: 15ms above 100 frames/s, else 1.5s)
    #[arg(long)]
    pub cutoff: Option<String>,
    /// Low-pass of the paper's recipe: fir (MATLAB lowpass's Kaiser-window FIR, pass edge 1/cutoff, steepness 0.85, 60 dB; the paper's) or butterworth (squared 4th-order Butterworth, -6 dB at 1/cutoff)
    #[arg(long, default_value = "fir")]
    pub filter: String,
    /// Tangle spacing l in mm, for the loop number R = v / (alpha l)
    #[arg(long, conflicts_with = "tangle")]
    pub ell: Option<f64>,
    /// Take l from a tangle (e.g. `reconstruct`'s tangle.json, in mm): the two-ended tangle spacing
    #[arg(long)]
    pub tangle: Option<PathBuf>,
    /// Millimetres per pixel, when positions are in pixels
    #[arg(long)]
    pub pixel_size: Option<f64>,
    /// Seconds per frame, when times are in frames (overrides the inferred interval)
    #[arg(long)]
    pub frame_interval: Option<f64>,
    /// Shortest run of consecutive frames that is fitted
    #[arg(long, default_value_t = 20)]
    pub min_frames: usize,
}

pub fn run(a: &Args) -> anyhow::Result<()> {
    let methods = Methods::parse(&a.method)
        .ok_or_else(|| anyhow::anyhow!("--method '{}': use paper, likelihood or both", a.method))?;
    let filter = gait::filter::Filter::parse(&a.filter)
        .ok_or_else(|| anyhow::anyhow!("--filter '{}': use fir or butterworth", a.filter))?;
    let cutoff = match &a.cutoff {
        Some(s) => Some(gait::parse_duration(s).ok_or_else(|| {
            anyhow::anyhow!("--cutoff '{s}': give a positive period such as 15ms or 1.5s")
        })?),
        None => None,
    };
    if let Some(l) = a.ell {
        anyhow::ensure!(
            l.is_finite() && l > 0.0,
            "--ell {l}: give the tangle spacing in mm (> 0)"
        );
    }
    for (name, v) in [
        ("--pixel-size", a.pixel_size),
        ("--frame-interval", a.frame_interval),
    ] {
        if let Some(v) = v {
            anyhow::ensure!(v.is_finite() && v > 0.0, "{name} {v}: must be positive");
        }
    }
    let ell = match &a.tangle {
        Some(path) => Some(spacing_from_tangle(path)?),
        None => a.ell,
    };
    let set = tracks::read_tracks(
        &a.file,
        &tracks::ReadOptions {
            pixel_size: a.pixel_size,
            frame_interval: a.frame_interval,
        },
    )?;
    let opts = FitOptions {
        methods,
        cutoff,
        ell,
        min_frames: a.min_frames.max(4),
        filter,
        ..Default::default()
    };
    for w in &set.warnings {
        eprintln!("warning: {}: {w}", a.file.display());
    }
    let fits = gait::fit_trackset(&set, &opts);
    for f in &fits {
        for w in &f.warnings {
            eprintln!("warning: {}: track {}: {w}", a.file.display(), f.track_id);
        }
    }
    let fitted = fits
        .iter()
        .filter(|f| f.paper.is_some() || f.likelihood.is_some())
        .count();
    if fitted == 0 {
        anyhow::bail!(
            "{}: no track could be fitted ({} read; see the warnings above): give tracks of at least {} consecutive frames",
            a.file.display(),
            set.tracks.len(),
            opts.min_frames
        );
    }
    let report = gait::report::write_report(&a.out, &set, &fits, &opts)?;
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    let s = &report.summary;
    for (m, s) in [("paper", &s.paper), ("likelihood", &s.likelihood)] {
        let Some(s) = s else { continue };
        if let Some(g) = s.median_gamma {
            let r = s
                .median_loop_number
                .map(|r| format!(", median R = {r:.3}"))
                .unwrap_or_default();
            // A closed stdout (piped into head) is not an error worth a panic.
            let _ = writeln!(out, "{m}: {} tracks, median gamma = {g:.3}{r}", s.n_tracks);
        }
    }
    eprintln!(
        "fitted {fitted} of {} tracks; wrote {}",
        set.tracks.len(),
        a.out.display()
    );
    Ok(())
}

/// The supplement's two-ended tangle spacing l of a tangle file, which must be in mm
/// like the tracks (R = v / (alpha l) is dimensionless only if both agree).
fn spacing_from_tangle(path: &std::path::Path) -> anyhow::Result<f64> {
    let t = tanglekit::io::load_tangle(path, &Default::default())?;
    let l = tanglekit::geometry::spacing::tangle_spacing_mm(&t, path)?;
    eprintln!("tangle spacing l = {l:.4} mm from {}", path.display());
    Ok(l)
}
