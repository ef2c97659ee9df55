//! The gait report: `gait.json` (per-track estimates of both methods, summaries, the
//! cut-off scan), `gait.csv` (one row per track and method) and four figures.
//!
//! JSON never holds `null`: a quantity that does not exist for a track (gamma with no
//! observed switch, R without l, an interval the information matrix cannot give) is
//! left out, and its absence is explained in the track's `warnings`.

use super::tracks::TrackSet;
use super::{median, quantile, Estimate, FitOptions, TrackFit};
use crate::error::Result;
use serde_json::{json, Map, Value};
use std::path::Path;

/// The cut-off multipliers spanning the "3x range around the chosen one" of the
/// robustness claim: 1/sqrt(3) .. sqrt(3).
pub const ROBUST_RANGE: (f64, f64) = (0.577, 1.733);

fn put(m: &mut Map<String, Value>, k: &str, v: Option<f64>) {
    if let Some(x) = v.filter(|x| x.is_finite()) {
        m.insert(k.into(), json!(x));
    }
}

fn put_ci(m: &mut Map<String, Value>, k: &str, v: Option<(f64, f64)>) {
    if let Some((a, b)) = v.filter(|(a, b)| a.is_finite() && b.is_finite()) {
        m.insert(k.into(), json!([a, b]));
    }
}

fn estimate_obj(e: &Estimate) -> Map<String, Value> {
    let mut m = Map::new();
    put(&mut m, "alpha", Some(e.alpha));
    put(&mut m, "lambda", Some(e.lambda));
    put(&mut m, "speed", Some(e.speed));
    put(&mut m, "gamma", e.gamma);
    put(&mut m, "loop_number", e.loop_number);
    m
}

/// The JSON object of one track.
pub fn track_json(f: &TrackFit, cutoff: f64, ell: Option<f64>) -> Value {
    let mut m = Map::new();
    m.insert("track_id".into(), json!(f.track_id));
    m.insert("n_spots".into(), json!(f.n_spots));
    m.insert("duration".into(), json!(f.duration));
    m.insert(
        "fitted".into(),
        json!(f.paper.is_some() || f.likelihood.is_some()),
    );
    if let Some((e, p)) = &f.paper {
        let mut o = estimate_obj(e);
        put(&mut o, "alpha_mean_abs", Some(p.alpha_mean_abs));
        o.insert("n_sign_changes".into(), json!(p.n_sign_changes));
        put(&mut o, "cutoff", Some(cutoff));
        m.insert("paper".into(), Value::Object(o));
    }
    if let Some((e, l)) = &f.likelihood {
        let mut o = estimate_obj(e);
        put_ci(&mut o, "alpha_ci", l.alpha_ci);
        put_ci(&mut o, "lambda_ci", l.lambda_ci);
        put_ci(&mut o, "speed_ci", l.speed_ci);
        put_ci(&mut o, "gamma_ci", l.gamma_ci);
        if let (Some(r), Some(sa), Some(sv)) = (e.loop_number, l.rel_se_alpha, l.rel_se_speed) {
            let s = (sa * sa + sv * sv).sqrt();
            put_ci(
                &mut o,
                "loop_number_ci",
                Some((r * (-1.96 * s).exp(), r * (1.96 * s).exp())),
            );
        }
        put(&mut o, "rot_noise", l.rot_noise);
        put(&mut o, "pos_noise", Some(l.pos_noise));
        o.insert("chord_frames".into(), json!(l.chord));
        o.insert("spacing_frames".into(), json!(l.spacing));
        o.insert("n_increments".into(), json!(l.n_increments));
        put(&mut o, "log_likelihood", Some(l.log_likelihood));
        o.insert("iterations".into(), json!(l.iterations));
        o.insert("converged".into(), json!(l.converged));
        m.insert("likelihood".into(), Value::Object(o));
    }
    let _ = ell;
    m.insert("warnings".into(), json!(f.warnings));
    Value::Object(m)
}

fn stats(m: &mut Map<String, Value>, name: &str, v: &[f64]) {
    let v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return;
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    put(m, &format!("mean_{name}"), Some(mean));
    put(m, &format!("median_{name}"), median(&v));
    if v.len() >= 2 {
        let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        put(m, &format!("sd_{name}"), Some(sd));
    }
    put(m, &format!("q25_{name}"), quantile(&v, 0.25));
    put(m, &format!("q75_{name}"), quantile(&v, 0.75));
}

/// Summary of one method over tracks: counts, mean / median / sd / quartiles.
pub fn summary_json(ests: &[&Estimate]) -> Value {
    let mut m = Map::new();
    let g: Vec<f64> = ests.iter().filter_map(|e| e.gamma).collect();
    m.insert("n_tracks".into(), json!(ests.len()));
    m.insert("n_tracks_with_gamma".into(), json!(g.len()));
    stats(&mut m, "gamma", &g);
    let r: Vec<f64> = ests.iter().filter_map(|e| e.loop_number).collect();
    stats(&mut m, "loop_number", &r);
    for (k, f) in [
        ("alpha", (|e: &Estimate| e.alpha) as fn(&Estimate) -> f64),
        ("lambda", |e: &Estimate| e.lambda),
        ("speed", |e: &Estimate| e.speed),
    ] {
        let v: Vec<f64> = ests.iter().map(|e| f(e)).collect();
        stats(&mut m, k, &v);
    }
    Value::Object(m)
}

/// One row of the cut-off scan: medians over tracks of the paper's estimates.
#[derive(Debug, Clone)]
pub struct ScanRow {
    pub multiplier: f64,
    pub cutoff: f64,
    pub median_gamma: Option<f64>,
    pub median_loop_number: Option<f64>,
    pub median_alpha: Option<f64>,
    pub median_lambda: Option<f64>,
    pub median_speed: Option<f64>,
    /// Median of v / alpha (mm), the loop size, plotted when l is unknown.
    pub median_loop_size: Option<f64>,
}

/// Medians over tracks of the paper's estimates at each cut-off multiplier.
pub fn cutoff_scan(fits: &[TrackFit], cutoff: f64, mults: &[f64]) -> Vec<ScanRow> {
    mults
        .iter()
        .map(|&m| {
            let es: Vec<&Estimate> = fits
                .iter()
                .filter_map(|f| {
                    f.cutoff_scan
                        .iter()
                        .find(|(k, _)| (*k - m).abs() < 1e-12)
                        .map(|(_, e)| e)
                })
                .collect();
            let col = |g: &dyn Fn(&Estimate) -> Option<f64>| {
                median(&es.iter().filter_map(|e| g(e)).collect::<Vec<_>>())
            };
            ScanRow {
                multiplier: m,
                cutoff: cutoff * m,
                median_gamma: col(&|e| e.gamma),
                median_loop_number: col(&|e| e.loop_number),
                median_alpha: col(&|e| Some(e.alpha)),
                median_lambda: col(&|e| Some(e.lambda)),
                median_speed: col(&|e| Some(e.speed)),
                median_loop_size: col(&|e| Some(e.speed / e.alpha)),
            }
        })
        .collect()
}

/// Largest relative change of a scanned median within [`ROBUST_RANGE`], relative to
/// its value at the chosen cut-off (multiplier 1).
pub fn max_rel_change(rows: &[ScanRow], get: impl Fn(&ScanRow) -> Option<f64>) -> Option<f64> {
    let base = rows
        .iter()
        .find(|r| (r.multiplier - 1.0).abs() < 1e-9)
        .and_then(&get)?;
    rows.iter()
        .filter(|r| r.multiplier >= ROBUST_RANGE.0 && r.multiplier <= ROBUST_RANGE.1)
        .filter_map(&get)
        .map(|v| (v / base - 1.0).abs())
        .fold(None, |a: Option<f64>, x| Some(a.map_or(x, |a| a.max(x))))
}

/// Build the whole gait.json value.
pub fn gait_json(set: &TrackSet, fits: &[TrackFit], opts: &FitOptions) -> Value {
    let cutoff = opts.cutoff.unwrap_or_else(|| super::default_cutoff(set.dt));
    let mut top = Map::new();
    top.insert("format".into(), json!("tanglekit-gait"));
    top.insert("version".into(), json!(1));
    top.insert("source".into(), json!(set.source.display().to_string()));
    top.insert(
        "units".into(),
        json!({"length": "mm", "time": "s", "alpha": "rad/s", "lambda": "1/s", "speed": "mm/s", "rot_noise": "rad^2/s", "pos_noise": "mm"}),
    );
    top.insert("frame_interval".into(), json!(set.dt));
    top.insert(
        "frame_interval_source".into(),
        json!(if set.dt_inferred {
            "inferred from the times"
        } else {
            "given"
        }),
    );
    top.insert("cutoff".into(), json!(cutoff));
    top.insert(
        "cutoff_source".into(),
        json!(if opts.cutoff.is_some() {
            "given"
        } else {
            "default for the frame rate"
        }),
    );
    if opts.methods.paper {
        let mut fm = Map::new();
        fm.insert("kind".into(), json!(opts.filter.name()));
        match opts.filter {
            super::filter::Filter::Fir => match super::filter::FirDesign::new(set.dt, cutoff) {
                Some(d) => {
                    fm.insert("pass_edge_hz".into(), json!(d.pass_edge));
                    fm.insert("stop_edge_hz".into(), json!(d.stop_edge));
                    fm.insert("order".into(), json!(d.order));
                    fm.insert("kaiser_beta".into(), json!(d.beta));
                    fm.insert("steepness".into(), json!(super::filter::STEEPNESS));
                    fm.insert(
                        "stopband_attenuation_db".into(),
                        json!(super::filter::STOPBAND_DB),
                    );
                }
                None => {
                    fm.insert("note".into(), json!("cut-off above Nyquist: not filtered"));
                }
            },
            super::filter::Filter::Butterworth => {
                fm.insert("cutoff_hz".into(), json!(1.0 / cutoff));
                fm.insert("order".into(), json!(super::filter::ORDER));
            }
        }
        top.insert("filter".into(), Value::Object(fm));
    }
    if let Some(l) = opts.ell {
        top.insert("ell".into(), json!(l));
    }
    top.insert("n_tracks_read".into(), json!(set.tracks.len()));
    top.insert("n_spots_read".into(), json!(set.n_spots()));
    top.insert("warnings".into(), json!(set.warnings));
    top.insert(
        "tracks".into(),
        Value::Array(
            fits.iter()
                .map(|f| track_json(f, cutoff, opts.ell))
                .collect(),
        ),
    );
    let mut summary = Map::new();
    let pe: Vec<&Estimate> = fits
        .iter()
        .filter_map(|f| f.paper.as_ref().map(|p| &p.0))
        .collect();
    let le: Vec<&Estimate> = fits
        .iter()
        .filter_map(|f| f.likelihood.as_ref().map(|p| &p.0))
        .collect();
    if opts.methods.paper {
        summary.insert("paper".into(), summary_json(&pe));
    }
    if opts.methods.likelihood {
        summary.insert("likelihood".into(), summary_json(&le));
    }
    if opts.methods.paper && opts.methods.likelihood {
        // How far the paper's recipe is from the likelihood fit, track by track.
        let mut cmp = Map::new();
        let pairs: Vec<(&Estimate, &Estimate)> = fits
            .iter()
            .filter_map(|f| Some((&f.paper.as_ref()?.0, &f.likelihood.as_ref()?.0)))
            .collect();
        cmp.insert("n_tracks".into(), json!(pairs.len()));
        for (k, g) in [
            (
                "alpha",
                (|e: &Estimate| Some(e.alpha)) as fn(&Estimate) -> Option<f64>,
            ),
            ("lambda", |e: &Estimate| Some(e.lambda)),
            ("speed", |e: &Estimate| Some(e.speed)),
            ("gamma", |e: &Estimate| e.gamma),
        ] {
            let r: Vec<f64> = pairs
                .iter()
                .filter_map(|(p, l)| Some(g(p)? / g(l)?))
                .collect();
            put(&mut cmp, &format!("median_ratio_{k}"), median(&r));
        }
        summary.insert("paper_over_likelihood".into(), Value::Object(cmp));
    }
    top.insert("summary".into(), Value::Object(summary));
    if opts.methods.paper && !opts.cutoff_scan.is_empty() {
        let rows = cutoff_scan(fits, cutoff, &opts.cutoff_scan);
        let arr: Vec<Value> = rows
            .iter()
            .map(|r| {
                let mut m = Map::new();
                put(&mut m, "multiplier", Some(r.multiplier));
                put(&mut m, "cutoff", Some(r.cutoff));
                put(&mut m, "median_gamma", r.median_gamma);
                put(&mut m, "median_loop_number", r.median_loop_number);
                put(&mut m, "median_alpha", r.median_alpha);
                put(&mut m, "median_lambda", r.median_lambda);
                put(&mut m, "median_speed", r.median_speed);
                Value::Object(m)
            })
            .collect();
        top.insert("cutoff_scan".into(), Value::Array(arr));
        let mut rob = Map::new();
        rob.insert("range".into(), json!([ROBUST_RANGE.0, ROBUST_RANGE.1]));
        put(
            &mut rob,
            "max_rel_change_gamma",
            max_rel_change(&rows, |r| r.median_gamma),
        );
        put(
            &mut rob,
            "max_rel_change_loop_number",
            max_rel_change(&rows, |r| r.median_loop_number),
        );
        put(
            &mut rob,
            "max_rel_change_alpha",
            max_rel_change(&rows, |r| r.median_alpha),
        );
        put(
            &mut rob,
            "max_rel_change_lambda",
            max_rel_change(&rows, |r| r.median_lambda),
        );
        put(
            &mut rob,
            "max_rel_change_speed",
            max_rel_change(&rows, |r| r.median_speed),
        );
        top.insert("cutoff_robustness".into(), Value::Object(rob));
    }
    Value::Object(top)
}

/// `gait.csv`: one row per track and method.
pub fn write_csv(path: &Path, fits: &[TrackFit]) -> Result<()> {
    crate::io::write_atomic(path, |w| {
        writeln!(w, "track_id,method,n_spots,duration,alpha,alpha_lo,alpha_hi,lambda,lambda_lo,lambda_hi,speed,speed_lo,speed_hi,gamma,gamma_lo,gamma_hi,loop_number,warnings")?;
        let o = |v: Option<f64>| {
            v.filter(|x| x.is_finite())
                .map(|x| format!("{x:.6}"))
                .unwrap_or_default()
        };
        let lo = |c: Option<(f64, f64)>| o(c.map(|c| c.0));
        let hi = |c: Option<(f64, f64)>| o(c.map(|c| c.1));
        for f in fits {
            let warn = f.warnings.join("; ").replace('"', "'");
            if let Some((e, _)) = &f.paper {
                writeln!(
                    w,
                    "{},paper,{},{},{},,,{},,,{},,,{},,,{},\"{}\"",
                    f.track_id,
                    f.n_spots,
                    f.duration,
                    o(Some(e.alpha)),
                    o(Some(e.lambda)),
                    o(Some(e.speed)),
                    o(e.gamma),
                    o(e.loop_number),
                    warn
                )?;
            }
            if let Some((e, l)) = &f.likelihood {
                writeln!(
                    w,
                    "{},likelihood,{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},\"{}\"",
                    f.track_id,
                    f.n_spots,
                    f.duration,
                    o(Some(e.alpha)),
                    lo(l.alpha_ci),
                    hi(l.alpha_ci),
                    o(Some(e.lambda)),
                    lo(l.lambda_ci),
                    hi(l.lambda_ci),
                    o(Some(e.speed)),
                    lo(l.speed_ci),
                    hi(l.speed_ci),
                    o(e.gamma),
                    lo(l.gamma_ci),
                    hi(l.gamma_ci),
                    o(e.loop_number),
                    warn
                )?;
            }
            if f.paper.is_none() && f.likelihood.is_none() {
                writeln!(
                    w,
                    "{},none,{},{},,,,,,,,,,,,,,\"{}\"",
                    f.track_id, f.n_spots, f.duration, warn
                )?;
            }
        }
        Ok(())
    })
}

/// Write gait.json, gait.csv and the figures into `dir`; returns the JSON value.
pub fn write_report(
    dir: &Path,
    set: &TrackSet,
    fits: &[TrackFit],
    opts: &FitOptions,
) -> Result<Value> {
    crate::io::ensure_dir(dir)?;
    let v = gait_json(set, fits, opts);
    crate::io::write_json(&dir.join("gait.json"), &v)?;
    write_csv(&dir.join("gait.csv"), fits)?;
    write_figures(dir, set, fits, opts)?;
    Ok(v)
}

/// Draw `tracks.png`, `theta.png`, `cutoff.png` (with the paper recipe and a scan) and
/// `scatter.png` into `dir` ([`crate::plot::gait`]).
pub fn write_figures(
    dir: &Path,
    set: &TrackSet,
    fits: &[TrackFit],
    opts: &FitOptions,
) -> Result<()> {
    use super::figure_data as fd;
    let (panels, fitted) = fd::track_panels(set, fits, opts);
    crate::plot::gait::tracks(&dir.join("tracks.png"), &panels, fitted)?;
    crate::plot::gait::theta(&dir.join("theta.png"), &fd::theta_series(set, fits, opts))?;
    if opts.methods.paper && !opts.cutoff_scan.is_empty() {
        crate::plot::gait::cutoff(
            &dir.join("cutoff.png"),
            &fd::cutoff_figure(fits, opts, set.dt),
        )?;
    }
    crate::plot::gait::scatter(&dir.join("scatter.png"), &fd::scatter_data(fits, opts))
}
