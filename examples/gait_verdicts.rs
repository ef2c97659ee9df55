//! Verdicts of `fit-gait --method likelihood` (issue 10 item 4): how many model tracks
//! are fitted over the paper's two regimes (so that rejection does not strike tracks
//! the model describes), and what the control tracks that do not follow the model get:
//! pure Brownian motion, straight runs with localisation noise, and model tracks with
//! a stalled stretch (the head stands still for a third of the track).
//!
//! cargo run --release --example gait_verdicts -- [COUNT=10] [SEED=3]
use std::f64::consts::TAU;
use std::io::Write;
use tanglekit::gait::{self, synth::*, tracks, FitOptions, Methods};

/// Positions x, y of one track.
type Xy = (Vec<f64>, Vec<f64>);

fn trackset(trs: &[Xy], fps: f64) -> tracks::TrackSet {
    tracks::TrackSet {
        source: "synthetic".into(),
        dt: 1.0 / fps,
        dt_inferred: false,
        warnings: vec![],
        tracks: trs
            .iter()
            .enumerate()
            .map(|(k, (x, y))| tracks::Track {
                id: k as i64,
                n_spots: x.len(),
                duration: (x.len() - 1) as f64 / fps,
                segments: vec![tracks::Segment {
                    start_frame: 0,
                    x: x.clone(),
                    y: y.clone(),
                }],
                warnings: vec![],
                usable: true,
            })
            .collect(),
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let count: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(10);
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(3);
    let opts = FitOptions {
        methods: Methods::parse("likelihood").unwrap(),
        ..Default::default()
    };
    let mut out = std::io::stdout().lock();
    let tally = |fits: &[gait::TrackFit]| {
        let mut m = std::collections::BTreeMap::<String, usize>::new();
        for f in fits {
            let v = f.likelihood_verdict.as_ref().unwrap();
            let k = format!(
                "{:?}{}{}",
                v.status,
                v.rejection.map(|r| format!(" ({r})")).unwrap_or_default(),
                if f.stalls.is_empty() {
                    ""
                } else {
                    ", stall cut"
                }
            );
            *m.entry(k).or_default() += 1;
        }
        m.iter()
            .map(|(k, v)| format!("{v} {k}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let _ = writeln!(out, "{count} tracks per row, seed {seed}\n");
    let _ = writeln!(
        out,
        "| tracks | verdicts | median alpha / truth - 1 | median v / truth - 1 |"
    );
    let _ = writeln!(out, "|---|---|---|---|");
    for (name, fps, alpha, speed) in [
        ("untangling 1067 fps", 1067.0, 30.0, 100.0),
        ("tangling 30 fps", 30.0, 0.8, 3.0),
    ] {
        for gamma in [0.68, 0.36] {
            for dr in [0.0, 0.1, 0.4] {
                for pn in [0.0, 0.03, 0.33] {
                    for loops in [100.0, 400.0] {
                        let p = SynthParams {
                            alpha,
                            lambda: alpha / (TAU * gamma),
                            speed,
                            rot_noise: dr * alpha,
                            trans_noise: 0.0,
                            pos_noise: pn * speed / fps,
                            fps,
                            duration: loops / alpha,
                        };
                        let trs: Vec<_> = simulate_tracks(&p, count, seed)
                            .into_iter()
                            .map(|t| (t.x, t.y))
                            .collect();
                        let fits = gait::fit_trackset(&trackset(&trs, fps), &opts);
                        let med = |g: &dyn Fn(&gait::Estimate) -> f64| {
                            gait::median(
                                &fits
                                    .iter()
                                    .filter_map(|f| Some(g(&f.likelihood.as_ref()?.0)))
                                    .collect::<Vec<_>>(),
                            )
                            .map_or("-".into(), |m| format!("{:+.1} %", 100.0 * m))
                        };
                        let _ = writeln!(
                            out,
                            "| model, {name}, gamma {gamma}, D_R/alpha {dr}, sigma {pn} step, {loops} rad | {} | {} | {} |",
                            tally(&fits),
                            med(&|e| e.alpha / alpha - 1.0),
                            med(&|e| e.speed / speed - 1.0)
                        );
                    }
                }
            }
        }
    }
    // Controls at 30 frames/s, 120 s.
    let fps = 30.0;
    let base = SynthParams {
        alpha: 0.0,
        lambda: 0.0,
        speed: 0.0,
        rot_noise: 0.0,
        trans_noise: 0.01,
        pos_noise: 0.0,
        fps,
        duration: 120.0,
    };
    let model = SynthParams {
        alpha: 0.8,
        lambda: 0.19,
        speed: 1.0,
        rot_noise: 0.08,
        trans_noise: 0.0,
        pos_noise: 0.003,
        ..base
    };
    let rows: Vec<(&str, Vec<Xy>, f64, f64)> = vec![
        (
            "Brownian, D_T = 0.01 mm^2/s",
            simulate_tracks(&base, count, seed)
                .into_iter()
                .map(|t| (t.x, t.y))
                .collect(),
            f64::NAN,
            f64::NAN,
        ),
        (
            "Brownian + 3 um noise",
            simulate_tracks(
                &SynthParams {
                    pos_noise: 0.003,
                    ..base
                },
                count,
                seed,
            )
            .into_iter()
            .map(|t| (t.x, t.y))
            .collect(),
            f64::NAN,
            f64::NAN,
        ),
        (
            "straight, v = 1 mm/s, sigma 10 um",
            simulate_tracks(
                &SynthParams {
                    speed: 1.0,
                    trans_noise: 0.0,
                    pos_noise: 0.01,
                    ..base
                },
                count,
                seed,
            )
            .into_iter()
            .map(|t| (t.x, t.y))
            .collect(),
            f64::NAN,
            f64::NAN,
        ),
        (
            "straight + D_R = 0.05 rad^2/s",
            simulate_tracks(
                &SynthParams {
                    speed: 1.0,
                    trans_noise: 0.0,
                    pos_noise: 0.01,
                    rot_noise: 0.05,
                    ..base
                },
                count,
                seed,
            )
            .into_iter()
            .map(|t| (t.x, t.y))
            .collect(),
            f64::NAN,
            f64::NAN,
        ),
        (
            "model (alpha 0.8, lambda 0.19, v 1)",
            simulate_tracks(&model, count, seed)
                .into_iter()
                .map(|t| (t.x, t.y))
                .collect(),
            0.8,
            1.0,
        ),
        (
            "same, still for the middle 40 s",
            simulate_tracks(&model, count, seed)
                .iter()
                .enumerate()
                .map(|(k, t)| {
                    let n = t.x.len();
                    let s = with_stall(t, n / 3, 2 * n / 3, 0.003, k as u64);
                    (s.x, s.y)
                })
                .collect(),
            0.8,
            1.0,
        ),
    ];
    for (name, trs, alpha, speed) in rows {
        let fits = gait::fit_trackset(&trackset(&trs, fps), &opts);
        let med = |g: &dyn Fn(&gait::Estimate) -> f64| {
            gait::median(
                &fits
                    .iter()
                    .filter_map(|f| Some(g(&f.likelihood.as_ref()?.0)))
                    .collect::<Vec<_>>(),
            )
            .filter(|m| m.is_finite())
            .map_or("-".into(), |m| format!("{:+.1} %", 100.0 * m))
        };
        let _ = writeln!(
            out,
            "| control: {name} | {} | {} | {} |",
            tally(&fits),
            med(&|e| e.alpha / alpha - 1.0),
            med(&|e| e.speed / speed - 1.0)
        );
    }
}
