//! `tanglekit fit-gait FILE --out DIR`: gait parameters from worm-head tracks.

use std::path::PathBuf;
use tanglekit::gait::{self, tracks, FitOptions, Methods};

#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    /// Tracks: TrackMate spots CSV (1 or 4 header rows), plain track,t,x,y CSV, TrackMate session XML (File > Save) or "Export tracks to XML" file; several files are fitted together (same frame interval)
    #[arg(required = true, num_args = 1..)]
    pub files: Vec<PathBuf>,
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
    /// Likelihood of `--method likelihood`: auto (state-space where the localisation noise estimated from the positions' second differences is at least 5 % of a frame's step, else chords; gait.json's likelihood.model says which), chords (two-state HMM on chord-heading increments; fast, for localisation noise below a tenth of a frame's step) or state-space (the model on the positions with localisation noise sigma fitted, per track or per --group-by group; slower, about a second per 3600 frames)
    #[arg(long, default_value = "auto")]
    pub likelihood_model: String,
    /// Pooled fits: one joint likelihood fit over the tracks sharing a value of this CSV column (an experiment, a worm), or `file` for one group a file; reported beside the per-track fits
    #[arg(long)]
    pub group_by: Option<String>,
}

pub fn run(a: &Args) -> anyhow::Result<()> {
    let methods = Methods::parse(&a.method)
        .ok_or_else(|| anyhow::anyhow!("--method '{}': use paper, likelihood or both", a.method))?;
    let likelihood_model = gait::likelihood::LikelihoodModel::parse(&a.likelihood_model)
        .ok_or_else(|| {
            anyhow::anyhow!(
                "--likelihood-model '{}': use auto, chords or state-space",
                a.likelihood_model
            )
        })?;
    let filter = gait::filter::Filter::parse(&a.filter)
        .ok_or_else(|| anyhow::anyhow!("--filter '{}': use fir or butterworth", a.filter))?;
    let cutoff = match &a.cutoff {
        Some(s) => Some(gait::parse_duration(s).ok_or_else(|| {
            anyhow::anyhow!("--cutoff '{s}': give a positive period such as 15ms or 1.5s")
        })?),
        None => None,
    };
    FitOptions {
        ell: a.ell,
        ..Default::default()
    }
    .validate()?;
    let read = tracks::ReadOptions {
        pixel_size: a.pixel_size,
        frame_interval: a.frame_interval,
    };
    read.validate()?;
    let ell = match &a.tangle {
        Some(path) => Some(spacing_from_tangle(path)?),
        None => a.ell,
    };
    if a.group_by.is_some() && !methods.likelihood {
        anyhow::bail!(
            "--group-by pools tracks in the likelihood fit: use --method likelihood or both"
        );
    }
    let several = a.files.len() > 1;
    let mut set: Option<tracks::TrackSet> = None;
    let mut track_files: Vec<Option<String>> = Vec::new();
    for file in &a.files {
        let mut s = tracks::read_tracks(file, &read)?;
        for w in &s.warnings {
            eprintln!("warning: {}: {w}", file.display());
        }
        let name = file.display().to_string();
        if several {
            // File-level warnings of gait.json say which file they are about.
            s.warnings = s.warnings.iter().map(|w| format!("{name}: {w}")).collect();
        }
        track_files.extend(s.tracks.iter().map(|_| several.then(|| name.clone())));
        set = Some(match set {
            None => s,
            Some(mut all) => {
                // One frame grid for all: the fits (and a pooled fit's chords) assume it.
                if ((s.dt - all.dt) / all.dt).abs() > 1e-6 {
                    anyhow::bail!(
                        "{}: frame interval {} s differs from {} s of {}: fit them separately, or give --frame-interval if one of them is wrong",
                        file.display(),
                        s.dt,
                        all.dt,
                        a.files[0].display()
                    );
                }
                all.source = format!("{}, {}", all.source.display(), name).into();
                all.dt_inferred |= s.dt_inferred;
                all.warnings.extend(s.warnings);
                all.tracks.extend(s.tracks);
                all
            }
        });
    }
    let set = set.expect("at least one file");
    let opts = FitOptions {
        methods,
        cutoff,
        ell,
        min_frames: a.min_frames.max(4),
        filter,
        likelihood: gait::likelihood::LikelihoodOptions {
            model: likelihood_model,
            ..Default::default()
        },
        ..Default::default()
    };
    let fits = gait::fit_trackset(&set, &opts);
    let shown = |i: usize| match &track_files[i] {
        Some(f) => f.clone(),
        None => a.files[0].display().to_string(),
    };
    for (i, f) in fits.iter().enumerate() {
        for w in &f.warnings {
            eprintln!("warning: {}: track {}: {w}", shown(i), f.track_id);
        }
    }
    let mut grouping = gait::report::Grouping {
        track_files: track_files.clone(),
        ..Default::default()
    };
    if let Some(by) = &a.group_by {
        let mut labels: Vec<Option<String>> = Vec::with_capacity(fits.len());
        if by == "file" {
            labels = (0..fits.len()).map(|i| Some(shown(i))).collect();
        } else {
            let mut k = 0usize;
            for file in &a.files {
                let col = tracks::read_group_column(file, by)?;
                let n = if several {
                    track_files
                        .iter()
                        .filter(|t| t.as_deref() == Some(&file.display().to_string()))
                        .count()
                } else {
                    fits.len()
                };
                for f in &fits[k..k + n] {
                    labels.push(col.get(&f.track_id).cloned());
                }
                k += n;
            }
            let none = labels.iter().filter(|l| l.is_none()).count();
            if none > 0 {
                eprintln!("warning: {none} tracks have no {by} value and are in no group");
            }
        }
        let order = gait::groups_from_labels(&labels, &track_files);
        grouping.groups = gait::fit_groups(by, &order, &fits, set.dt, &opts);
        grouping.track_groups = labels;
        for g in &grouping.groups {
            if let Some(r) = &g.verdict.reason {
                eprintln!("warning: group {} ({by}): pooled fit: {r}", g.group);
            }
        }
    }
    let fitted = fits
        .iter()
        .filter(|f| f.paper.is_some() || f.likelihood.is_some())
        .count();
    if fitted == 0 {
        anyhow::bail!(
            "{}: no track could be fitted ({} read; see the warnings above): give tracks of at least {} consecutive frames",
            set.source.display(),
            set.tracks.len(),
            opts.min_frames
        );
    }
    let report =
        tanglekit::output::gait::write_report_grouped(&a.out, &set, &fits, &opts, &grouping)?;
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
    for g in &report.groups {
        if let Some(l) = &g.likelihood {
            let e = &l.estimate;
            let ci = |c: Option<[f64; 2]>| {
                c.map(|c| format!(" [{:.3}, {:.3}]", c[0], c[1]))
                    .unwrap_or_default()
            };
            let _ = writeln!(
                out,
                "pooled {} ({} tracks): alpha = {:.4}{}, gamma = {}{}",
                g.group,
                g.n_tracks,
                e.alpha.unwrap_or(f64::NAN),
                ci(l.alpha_ci),
                e.gamma.map_or("-".into(), |g| format!("{g:.3}")),
                ci(l.gamma_ci)
            );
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
