//! The gait report: `gait.json` (per-track estimates of both methods, summaries, the
//! cut-off scan), `gait.csv` (one row per track and method) and four figures.
//!
//! JSON never holds `null`: a quantity that does not exist for a track (gamma with no
//! observed switch, R without l, an interval the information matrix cannot give) is
//! left out, and its absence is explained in the track's `warnings`.

use super::tracks::TrackSet;
use super::{median, paper, quantile, Estimate, FitOptions, TrackFit};
use crate::error::Result;
use crate::plot::{padded_range, plot_err, render_png, worm_color, FONT};
use plotters::prelude::*;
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

/// Per segment: x, y, smoothed theta and whether the head turns left, frame by frame.
type SegmentDirections = (Vec<f64>, Vec<f64>, Vec<f64>, Vec<bool>);

/// A panel of the cut-off figure: area, quantity name, value of a scan row, reference.
type Panel<'a, 'b> = (
    &'a DrawingArea<BitMapBackend<'b>, plotters::coord::Shift>,
    &'static str,
    Box<dyn Fn(&ScanRow) -> Option<f64>>,
    Option<f64>,
);

const LEFT: RGBColor = RGBColor(214, 39, 40);
const RIGHT: RGBColor = RGBColor(31, 119, 180);

/// Per-frame turning direction of a track for plotting: the likelihood posterior when
/// available (P(left) > 1/2), else the sign of the paper's smoothed theta'.
/// Returns, per used segment, (x, y, theta, left?) at each frame with a theta.
fn directions(
    set: &TrackSet,
    f: &TrackFit,
    opts: &FitOptions,
    cutoff: f64,
) -> Vec<SegmentDirections> {
    let Some(track) = set.tracks.iter().find(|t| t.id == f.track_id) else {
        return Vec::new();
    };
    let segs: Vec<_> = track
        .segments
        .iter()
        .filter(|s| s.len() >= opts.min_frames)
        .collect();
    let mut out = Vec::new();
    for (k, s) in segs.iter().enumerate() {
        let Some(sm) = paper::smooth_segment(s, set.dt, cutoff, opts.filter) else {
            continue;
        };
        // theta[i] belongs to frame i + 1.
        let n = sm.theta.len();
        let mut left = Vec::with_capacity(n);
        for i in 0..n {
            let frame = i + 1;
            let l = match &f.likelihood {
                Some((_, lf)) if lf.state_prob.get(k).is_some_and(|p| !p.is_empty()) => {
                    let p = &lf.state_prob[k];
                    let j = ((frame as f64 / lf.spacing as f64).round() as usize).min(p.len() - 1);
                    p[j] > 0.5
                }
                _ => sm
                    .omega
                    .get(i.min(sm.omega.len().saturating_sub(1)))
                    .is_some_and(|w| *w > 0.0),
            };
            left.push(l);
        }
        out.push((
            s.x[1..1 + n].to_vec(),
            s.y[1..1 + n].to_vec(),
            sm.theta,
            left,
        ));
    }
    out
}

/// Tracks to show in the per-track figures: the longest fitted ones, at most `k`.
fn shown(fits: &[TrackFit], k: usize) -> Vec<&TrackFit> {
    let mut v: Vec<&TrackFit> = fits
        .iter()
        .filter(|f| f.paper.is_some() || f.likelihood.is_some())
        .collect();
    v.sort_by(|a, b| b.n_spots.cmp(&a.n_spots).then(a.track_id.cmp(&b.track_id)));
    v.truncate(k);
    v
}

/// Fig. 3A,B-style panels: each track's positions coloured by turning direction.
pub fn plot_tracks(
    path: &Path,
    set: &TrackSet,
    fits: &[TrackFit],
    opts: &FitOptions,
) -> Result<()> {
    let cutoff = opts.cutoff.unwrap_or_else(|| super::default_cutoff(set.dt));
    let sel = shown(fits, 6);
    render_png(path, (1200, 800), |root| {
        let (title, body) = root.split_vertically(40);
        title
            .titled(
                "Head tracks coloured by turning direction (red: left, theta' > 0; blue: right)",
                (FONT, 20),
            )
            .map_err(plot_err)?;
        let panels = body.split_evenly((2, 3));
        for (p, f) in panels.iter().zip(sel.iter()) {
            let dirs = directions(set, f, opts, cutoff);
            let xs: Vec<f64> = dirs.iter().flat_map(|d| d.0.iter().copied()).collect();
            let ys: Vec<f64> = dirs.iter().flat_map(|d| d.1.iter().copied()).collect();
            let (x0, x1) = padded_range(xs.iter().copied());
            let (y0, y1) = padded_range(ys.iter().copied());
            // Equal aspect: widen the narrower range.
            let half = 0.5 * (x1 - x0).max(y1 - y0);
            let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
            let g = f
                .likelihood
                .as_ref()
                .and_then(|l| l.0.gamma)
                .or_else(|| f.paper.as_ref().and_then(|p| p.0.gamma));
            let cap = match g {
                Some(g) => format!("track {} (gamma = {g:.2})", f.track_id),
                None => format!("track {}", f.track_id),
            };
            let mut chart = ChartBuilder::on(p)
                .caption(cap, (FONT, 16))
                .margin(8)
                .x_label_area_size(30)
                .y_label_area_size(45)
                .build_cartesian_2d(cx - half..cx + half, cy - half..cy + half)
                .map_err(plot_err)?;
            chart
                .configure_mesh()
                .x_desc("x (mm)")
                .y_desc("y (mm)")
                .label_style((FONT, 11))
                .axis_desc_style((FONT, 12))
                .draw()
                .map_err(plot_err)?;
            for (x, y, _, left) in &dirs {
                let step = (x.len() / 4000).max(1);
                chart
                    .draw_series((0..x.len()).step_by(step).map(|i| {
                        Circle::new(
                            (x[i], y[i]),
                            1,
                            if left[i] {
                                LEFT.filled()
                            } else {
                                RIGHT.filled()
                            },
                        )
                    }))
                    .map_err(plot_err)?;
            }
        }
        Ok(())
    })
}

/// Heading theta (unwrapped, smoothed, from 0) against the dimensionless time alpha t
/// (Fig. 3A,B right), coloured by turning direction.
pub fn plot_theta(path: &Path, set: &TrackSet, fits: &[TrackFit], opts: &FitOptions) -> Result<()> {
    let cutoff = opts.cutoff.unwrap_or_else(|| super::default_cutoff(set.dt));
    let sel = shown(fits, 6);
    let mut series = Vec::new();
    for f in &sel {
        let alpha = f
            .likelihood
            .as_ref()
            .map(|l| l.0.alpha)
            .or_else(|| f.paper.as_ref().map(|p| p.0.alpha))
            .unwrap_or(1.0);
        let dirs = directions(set, f, opts, cutoff);
        if let Some((_, _, th, left)) = dirs.into_iter().max_by_key(|d| d.2.len()) {
            let t0 = th[0];
            let pts: Vec<(f64, f64, bool)> = th
                .iter()
                .zip(&left)
                .enumerate()
                .map(|(i, (t, l))| (alpha * i as f64 * set.dt, t - t0, *l))
                .collect();
            series.push((f.track_id, pts));
        }
    }
    let (x0, x1) = padded_range(series.iter().flat_map(|s| s.1.iter().map(|p| p.0)));
    let (y0, y1) = padded_range(series.iter().flat_map(|s| s.1.iter().map(|p| p.1)));
    render_png(path, crate::plot::SIZE, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(
                format!(
                    "Heading against alpha t, {} longest tracks (red: turning left, blue: right)",
                    series.len()
                ),
                (FONT, 18),
            )
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc("alpha t (rad)")
            .y_desc("theta - theta(0) (rad)")
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .draw()
            .map_err(plot_err)?;
        for (_, pts) in series.iter() {
            chart
                .draw_series(LineSeries::new(
                    pts.iter().map(|p| (p.0, p.1)),
                    RGBColor(150, 150, 150).stroke_width(1),
                ))
                .map_err(plot_err)?;
            let step = (pts.len() / 1500).max(1);
            chart
                .draw_series(pts.iter().step_by(step).map(|p| {
                    Circle::new(
                        (p.0, p.1),
                        2,
                        if p.2 { LEFT.filled() } else { RIGHT.filled() },
                    )
                }))
                .map_err(plot_err)?;
        }
        Ok(())
    })
}

/// The robustness figure: paper's median gamma and R (or v / alpha) against cut-off,
/// the likelihood median as a reference line, the 3x range shaded.
pub fn plot_cutoff(path: &Path, fits: &[TrackFit], opts: &FitOptions, dt: f64) -> Result<()> {
    let cutoff = opts.cutoff.unwrap_or_else(|| super::default_cutoff(dt));
    let rows = cutoff_scan(fits, cutoff, &opts.cutoff_scan);
    let has_ell = opts.ell.is_some();
    let like_g = median(
        &fits
            .iter()
            .filter_map(|f| f.likelihood.as_ref()?.0.gamma)
            .collect::<Vec<_>>(),
    );
    let like_r = median(
        &fits
            .iter()
            .filter_map(|f| {
                let e = &f.likelihood.as_ref()?.0;
                if has_ell {
                    e.loop_number
                } else {
                    Some(e.speed / e.alpha)
                }
            })
            .collect::<Vec<_>>(),
    );
    let vg = max_rel_change(&rows, |r| r.median_gamma);
    let vr = max_rel_change(&rows, |r| {
        if has_ell {
            r.median_loop_number
        } else {
            r.median_loop_size
        }
    });
    let pct = |v: Option<f64>| {
        v.map(|v| format!("{:.0} %", 100.0 * v))
            .unwrap_or("-".into())
    };
    let note = format!(
        "Over the shaded 3x range the recipe's median gamma changes by up to {}, {} by up to {}. Large changes mean noise below the cut-off: theta' then changes sign spuriously and lambda follows the cut-off.",
        pct(vg),
        if has_ell { "R" } else { "v / alpha" },
        pct(vr)
    );
    render_png(path, (1200, 590), |root| {
        let (charts, foot) = root.split_vertically(550);
        foot.draw_text(&note, &(FONT, 13).into_text_style(&foot), (12, 10))
            .map_err(plot_err)?;
        let (l, r) = charts.split_horizontally(600);
        let panels: [Panel; 2] = [
            (
                &l,
                "chirality number gamma",
                Box::new(|r: &ScanRow| r.median_gamma),
                like_g,
            ),
            (
                &r,
                if has_ell {
                    "loop number R = v / (alpha l)"
                } else {
                    "loop size v / alpha (mm)"
                },
                Box::new(move |r: &ScanRow| {
                    if has_ell {
                        r.median_loop_number
                    } else {
                        r.median_loop_size
                    }
                }),
                like_r,
            ),
        ];
        for (area, name, get, reference) in panels {
            let pts: Vec<(f64, f64)> = rows
                .iter()
                .filter_map(|r| Some((r.cutoff, get(r)?)))
                .collect();
            let (x0, x1) = padded_range(pts.iter().map(|p| p.0));
            let (y0, y1) = padded_range(pts.iter().map(|p| p.1).chain(reference).chain([0.0]));
            let mut chart = ChartBuilder::on(area)
                .caption(format!("{name} vs cut-off"), (FONT, 18))
                .margin(12)
                .x_label_area_size(45)
                .y_label_area_size(60)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(plot_err)?;
            chart
                .configure_mesh()
                .x_desc("cut-off period (s)")
                .y_desc(format!("median {name}"))
                .label_style((FONT, 13))
                .axis_desc_style((FONT, 14))
                .draw()
                .map_err(plot_err)?;
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(cutoff * ROBUST_RANGE.0, y0), (cutoff * ROBUST_RANGE.1, y1)],
                    RGBColor(230, 230, 230).filled(),
                )))
                .map_err(plot_err)?
                .label("3x range around the chosen cut-off")
                .legend(|(x, y)| {
                    Rectangle::new(
                        [(x, y - 5), (x + 20, y + 5)],
                        RGBColor(200, 200, 200).filled(),
                    )
                });
            chart
                .draw_series(LineSeries::new(pts.clone(), worm_color(1).stroke_width(2)))
                .map_err(plot_err)?
                .label("paper recipe (median over tracks)")
                .legend(|(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], worm_color(1).stroke_width(2))
                });
            chart
                .draw_series(
                    pts.iter()
                        .map(|&p| Circle::new(p, 4, worm_color(1).filled())),
                )
                .map_err(plot_err)?;
            if let Some(v) = reference {
                chart
                    .draw_series(LineSeries::new(
                        vec![(x0, v), (x1, v)],
                        worm_color(0).stroke_width(2),
                    ))
                    .map_err(plot_err)?
                    .label("likelihood (no cut-off)")
                    .legend(|(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], worm_color(0).stroke_width(2))
                    });
            }
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(cutoff, y0), (cutoff, y1)],
                    BLACK.stroke_width(1),
                )))
                .map_err(plot_err)?;
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::LowerRight)
                .label_font((FONT, 12))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()
                .map_err(plot_err)?;
        }
        Ok(())
    })
}

/// (gamma, R) per track for both methods, ready to lay over the phase diagram; with
/// no l the vertical axis is the loop size v / alpha in mm.
///
/// Log-log axes, as the phase diagram's default. The range covers the 2nd to 98th
/// percentile of each axis (padded), so that a few degenerate fits (alpha -> 0, hence
/// gamma -> 0 and R -> infinity, which the likelihood fit flags in its warnings) do not
/// squash the cloud into a corner; points outside are drawn hollow on the edge. Each
/// method's median is the large outlined marker.
pub fn plot_scatter(path: &Path, fits: &[TrackFit], opts: &FitOptions) -> Result<()> {
    let has_ell = opts.ell.is_some();
    let y_of = |e: &Estimate| {
        if has_ell {
            e.loop_number
        } else {
            Some(e.speed / e.alpha)
        }
    };
    let pts = |which: bool| -> Vec<(f64, f64)> {
        fits.iter()
            .filter_map(|f| {
                let e = if which {
                    &f.likelihood.as_ref()?.0
                } else {
                    &f.paper.as_ref()?.0
                };
                Some((e.gamma?, y_of(e)?))
            })
            .filter(|(a, b)| a.is_finite() && b.is_finite() && *a > 0.0 && *b > 0.0)
            .collect()
    };
    let (lp, pp) = (pts(true), pts(false));
    let range = |v: Vec<f64>| -> (f64, f64) {
        let (Some(lo), Some(hi)) = (quantile(&v, 0.02), quantile(&v, 0.98)) else {
            return (0.1, 10.0);
        };
        let (lo, hi) = if hi > lo * 1.01 {
            (lo, hi)
        } else {
            (lo / 2.0, hi * 2.0)
        };
        (lo / 1.5, hi * 1.5)
    };
    let (x0, x1) = range(lp.iter().chain(&pp).map(|p| p.0).collect());
    let (y0, y1) = range(lp.iter().chain(&pp).map(|p| p.1).collect());
    let clamp = |p: (f64, f64)| -> ((f64, f64), bool) {
        let c = (p.0.clamp(x0, x1), p.1.clamp(y0, y1));
        (c, c != p)
    };
    let median_point = |v: &[(f64, f64)]| -> Option<(f64, f64)> {
        let col = |f: fn(&(f64, f64)) -> f64| median(&v.iter().map(f).collect::<Vec<_>>());
        Some((col(|p| p.0)?, col(|p| p.1)?))
    };
    let ylabel = if has_ell {
        "loop number R = v / (alpha l)"
    } else {
        "loop size v / alpha (mm)"
    };
    render_png(path, crate::plot::SIZE, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption("Gait points per track", (FONT, 22))
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(x0.log10()..x1.log10(), y0.log10()..y1.log10())
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_labels(12)
            .y_labels(12)
            .x_label_formatter(&|v| crate::plot::short_number(10f64.powf(*v)))
            .y_label_formatter(&|v| crate::plot::short_number(10f64.powf(*v)))
            .x_desc("chirality number gamma = alpha / (2 pi lambda)")
            .y_desc(ylabel)
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .draw()
            .map_err(plot_err)?;
        let style = |p: (f64, f64), c: RGBColor| {
            let (q, out) = clamp(p);
            let q = (q.0.log10(), q.1.log10());
            (q, if out { c.stroke_width(1) } else { c.filled() })
        };
        if !lp.is_empty() {
            let c = worm_color(0);
            chart
                .draw_series(lp.iter().map(|&p| {
                    let (q, st) = style(p, c);
                    Circle::new(q, 5, st)
                }))
                .map_err(plot_err)?
                .label("likelihood")
                .legend(move |(x, y)| Circle::new((x + 10, y), 5, c.filled()));
            if let Some(m) = median_point(&lp).map(|m| (m.0.log10(), m.1.log10())) {
                chart
                    .draw_series([
                        Circle::new(m, 11, c.filled()),
                        Circle::new(m, 11, BLACK.stroke_width(2)),
                    ])
                    .map_err(plot_err)?;
            }
        }
        if !pp.is_empty() {
            let c = worm_color(1);
            chart
                .draw_series(pp.iter().map(|&p| {
                    let (q, st) = style(p, c);
                    TriangleMarker::new(q, 6, st)
                }))
                .map_err(plot_err)?
                .label("paper recipe")
                .legend(move |(x, y)| TriangleMarker::new((x + 10, y), 6, c.filled()));
            if let Some(m) = median_point(&pp).map(|m| (m.0.log10(), m.1.log10())) {
                chart
                    .draw_series([
                        TriangleMarker::new(m, 14, BLACK.filled()),
                        TriangleMarker::new(m, 10, c.filled()),
                    ])
                    .map_err(plot_err)?;
            }
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .label_font((FONT, 14))
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(plot_err)?;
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
    plot_tracks(&dir.join("tracks.png"), set, fits, opts)?;
    plot_theta(&dir.join("theta.png"), set, fits, opts)?;
    if opts.methods.paper && !opts.cutoff_scan.is_empty() {
        plot_cutoff(&dir.join("cutoff.png"), fits, opts, set.dt)?;
    }
    plot_scatter(&dir.join("scatter.png"), fits, opts)?;
    Ok(v)
}
