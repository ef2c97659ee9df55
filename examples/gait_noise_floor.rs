//! Issue 10 item 3's floor for the likelihood fit under localisation noise: 30 frames/s,
//! v = 1 mm/s, alpha = 2 rad/s, D_R / alpha = 0.1, tracks of 120 s, localisation noise
//! sigma up to a third of a frame's step v dt, the SI's two gaits. Median relative
//! error over COUNT tracks and the share of 95 % intervals covering the truth.
//!
//! cargo run --release --example gait_noise_floor -- [COUNT=12] [SEED=1] [MODEL=auto|chords|state-space] [floor]
//!
//! `floor` runs only the floor point's rows (sigma a third of a step).
//!
//! `state-space fits` counts the fits the state-space likelihood gave (all or none
//! unless MODEL is auto); `profile CI` the fits whose intervals are profile-likelihood
//! ones (the observed information was not negative definite); `no CI` the fits
//! without an alpha, lambda or gamma interval. Each fit with profile or no intervals,
//! or with a note (a restart from a profile point or out of the no-turning basin, a
//! parameter at its floor), is
//! listed on stderr (gait, noise, track index, the fit's note, the likelihood
//! evaluations its profile searches took); the track index k is that of
//! `simulate_tracks(&p, COUNT, SEED)`, so a test can rebuild the track.
use rayon::prelude::*;
use std::io::Write;
use tanglekit::gait::{self, likelihood, synth::*, tracks::Segment};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let count: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(12);
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let model = args
        .get(3)
        .map(|s| likelihood::LikelihoodModel::parse(s).expect("MODEL: auto, chords or state-space"))
        .unwrap_or_default();
    let only_floor = args.get(4).is_some_and(|s| s == "floor");
    let opts = likelihood::LikelihoodOptions {
        model,
        ..Default::default()
    };
    let t0 = std::time::Instant::now();
    let (fps, alpha, speed, dr) = (30.0, 2.0, 1.0, 0.1);
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{count} tracks of 120 s at {fps} frames/s, v = {speed} mm/s, alpha = {alpha} rad/s, D_R/alpha = {dr}, seed {seed}\n");
    let _ = writeln!(out, "likelihood model: {}\n", model.name());
    let _ = writeln!(out, "| gamma | sigma / (v dt) | alpha | gamma | v | sigma | alpha CI covers | lambda CI covers | gamma CI covers | v CI covers | no fit | state-space fits | profile CI | no CI |");
    let _ = writeln!(
        out,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for gamma in [0.68, 0.36] {
        for frac in [0.0, 0.1, 0.2, 1.0 / 3.0] {
            if only_floor && frac < 0.3 {
                continue;
            }
            let lambda = tanglekit::numbers::switching_rate(alpha, gamma);
            let sigma = frac * speed / fps;
            let p = SynthParams {
                alpha,
                lambda,
                speed,
                rot_noise: dr * alpha,
                trans_noise: 0.0,
                pos_noise: sigma,
                fps,
                duration: 120.0,
            };
            let trs = simulate_tracks(&p, count, seed);
            let mut r: [Vec<f64>; 4] = Default::default();
            let mut cover = [0usize; 4];
            let mut failed = 0;
            let (mut n_ss, mut n_prof, mut no_ci) = (0usize, 0usize, 0usize);
            let inside = |ci: Option<(f64, f64)>, t: f64| ci.is_some_and(|(a, b)| a <= t && t <= b);
            // Fitted in parallel; each fit is deterministic, so the table is too.
            let fits: Vec<_> = trs
                .par_iter()
                .map(|tr| {
                    let seg = [Segment {
                        start_frame: 0,
                        x: tr.x.clone(),
                        y: tr.y.clone(),
                    }];
                    likelihood::fit_likelihood(&seg, 1.0 / fps, &opts)
                })
                .collect();
            for (k, f) in fits.into_iter().enumerate() {
                let Some(f) = f else {
                    failed += 1;
                    continue;
                };
                r[0].push(f.alpha / alpha - 1.0);
                r[1].push(f.gamma / gamma - 1.0);
                r[2].push(f.speed / speed - 1.0);
                if sigma > 0.0 {
                    r[3].push(f.pos_noise / sigma - 1.0);
                }
                cover[0] += inside(f.alpha_ci, alpha) as usize;
                cover[1] += inside(f.lambda_ci, lambda) as usize;
                cover[2] += inside(f.gamma_ci, gamma) as usize;
                cover[3] += inside(f.speed_ci, speed) as usize;
                n_ss += (f.model == likelihood::LikelihoodModel::StateSpace) as usize;
                no_ci += (f.alpha_ci.is_none() || f.lambda_ci.is_none() || f.gamma_ci.is_none())
                    as usize;
                n_prof += (f.intervals.method == gait::kalman::IntervalMethod::Profile) as usize;
                if f.intervals.method != gait::kalman::IntervalMethod::Information
                    || f.intervals.note.is_some()
                    || f.model_note.is_some()
                {
                    eprintln!(
                        "gamma {gamma} sigma {frac:.2} track {k}: {} ({}; {} profile evaluations; model note: {}); alpha {:?} lambda {:?} gamma {:?}",
                        f.intervals.method.name(),
                        f.intervals.note.as_deref().unwrap_or(""),
                        f.intervals.profile_evaluations,
                        f.model_note.as_deref().unwrap_or("none"),
                        f.alpha_ci,
                        f.lambda_ci,
                        f.gamma_ci
                    );
                }
            }
            let m = |v: &Vec<f64>| {
                gait::median(v).map_or("-".to_string(), |x| format!("{:+.1} %", x * 100.0))
            };
            let c = |k: usize| format!("{} / {count}", cover[k]);
            let _ = writeln!(
                out,
                "| {gamma} | {frac:.2} | {} | {} | {} | {} | {} | {} | {} | {} | {failed} | {n_ss} | {n_prof} | {no_ci} |",
                m(&r[0]),
                m(&r[1]),
                m(&r[2]),
                m(&r[3]),
                c(0),
                c(1),
                c(2),
                c(3)
            );
        }
    }
    eprintln!("{:.1} s wall", t0.elapsed().as_secs_f64());
}
