//! Recovery of alpha, lambda, v and gamma by both estimators on synthetic tracks in the
//! paper's two regimes: median relative error (estimate / truth - 1) over COUNT tracks of
//! LOOPS radians of turning each, as a markdown table, with the likelihood model MODEL
//! (`chords`, `state-space` or `auto`; the default is the library's).
//!
//! cargo run --release --example gait_recovery -- [COUNT=20] [LOOPS=400] [MODEL] [REGIME]
//!
//! REGIME (`untangling` or `tangling`) runs only that regime's rows, so that a slow
//! model's table can be measured in parts. Each row's fit times go to stderr as it
//! finishes, so a run stopped early still says what its rows cost.
//!
//! Tracks are fitted in parallel (rayon); every fit is deterministic, so the table does
//! not depend on the thread count. The per-track time of the likelihood fit (wall time
//! of each fit, summed, so it counts each fit once whatever the thread count) is
//! printed at the end.
use rayon::prelude::*;
use std::io::Write;
use tanglekit::gait::{self, likelihood, synth::*, tracks::Segment};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let count: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(20);
    let loops: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(400.0);
    let model = args
        .get(3)
        .map(|s| likelihood::LikelihoodModel::parse(s).expect("MODEL: chords, state-space or auto"))
        .unwrap_or_default();
    let only_regime = args.get(4).cloned();
    let opts = likelihood::LikelihoodOptions {
        model,
        ..Default::default()
    };
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{count} tracks of {loops} rad (alpha t) each; localisation noise as a fraction of a frame's step v dt; median error over tracks; likelihood model {}\n", model.name());
    let _ = writeln!(out, "| regime | gamma | D_R/alpha | pos. noise | ML alpha | ML lambda | ML v | ML gamma | paper alpha | paper lambda | paper v | paper gamma |");
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|---|---|");
    let t0 = std::time::Instant::now();
    let mut n_tracks = 0usize;
    let mut fit_times: Vec<(&str, f64, usize)> = Vec::new();
    let mut used: Vec<(&str, &'static str)> = Vec::new();
    for (name, fps, alpha, cutoff, speed) in [
        ("untangling 1067 fps, 15 ms", 1067.0, 30.0, 0.015, 100.0),
        ("tangling 30 fps, 1.5 s", 30.0, 0.8, 1.5, 3.0),
    ] {
        if only_regime.as_deref().is_some_and(|r| !name.starts_with(r)) {
            continue;
        }
        for gamma in [0.68, 0.36] {
            for dr in [0.0, 0.1, 0.2, 0.4] {
                for pn in [0.0, 0.03] {
                    let lambda = tanglekit::numbers::switching_rate(alpha, gamma);
                    let p = SynthParams {
                        alpha,
                        lambda,
                        speed,
                        rot_noise: dr * alpha,
                        trans_noise: 0.0,
                        pos_noise: pn * speed / fps,
                        fps,
                        duration: loops / alpha,
                    };
                    let trs = simulate_tracks(&p, count, 1);
                    let dt = 1.0 / fps;
                    let rows: Vec<([f64; 8], f64, &'static str)> = trs
                        .par_iter()
                        .map(|tr| {
                            let seg = [Segment {
                                start_frame: 0,
                                x: tr.x.clone(),
                                y: tr.y.clone(),
                            }];
                            let t = std::time::Instant::now();
                            let f = likelihood::fit_likelihood(&seg, dt, &opts).unwrap();
                            let secs = t.elapsed().as_secs_f64();
                            let q = gait::paper::fit_paper(&seg, dt, cutoff, Default::default())
                                .unwrap();
                            let vals = [
                                f.alpha / alpha,
                                f.lambda / lambda,
                                f.speed / speed,
                                f.gamma / gamma,
                                q.alpha / alpha,
                                q.lambda / lambda,
                                q.speed / speed,
                                tanglekit::numbers::chirality_number(q.alpha, q.lambda) / gamma,
                            ];
                            (vals.map(|v| v - 1.0), secs, f.model.name())
                        })
                        .collect();
                    let mut r: [Vec<f64>; 8] = Default::default();
                    for (vals, secs, m) in &rows {
                        for (k, v) in vals.iter().enumerate() {
                            r[k].push(*v);
                        }
                        fit_times.push((name, *secs, trs[0].x.len()));
                        used.push((name, m));
                        n_tracks += 1;
                    }
                    let (sum, max) = rows
                        .iter()
                        .fold((0.0f64, 0.0f64), |(s, m), r| (s + r.1, m.max(r.1)));
                    eprintln!("{name} gamma {gamma} D_R/alpha {dr} noise {pn}: likelihood fits {sum:.1} s summed, max {max:.2} s");
                    let m = |v: &Vec<f64>| format!("{:+.1} %", gait::median(v).unwrap() * 100.0);
                    let _ = writeln!(out, "| {name} | {gamma} | {dr} | {pn} | {} | {} | {} | {} | {} | {} | {} | {} |",
                        m(&r[0]), m(&r[1]), m(&r[2]), m(&r[3]), m(&r[4]), m(&r[5]), m(&r[6]), m(&r[7]));
                }
            }
        }
    }
    let _ = writeln!(
        out,
        "\n{n_tracks} tracks simulated and fitted by both methods in {:.1} s wall ({} rayon threads)",
        t0.elapsed().as_secs_f64(),
        rayon::current_num_threads()
    );
    for regime in ["untangling 1067 fps, 15 ms", "tangling 30 fps, 1.5 s"] {
        let mut t: Vec<f64> = fit_times
            .iter()
            .filter(|(n, ..)| *n == regime)
            .map(|&(_, s, _)| s)
            .collect();
        if t.is_empty() {
            continue;
        }
        let frames = fit_times
            .iter()
            .find(|(n, ..)| *n == regime)
            .map_or(0, |&(.., f)| f);
        let n_ss = used
            .iter()
            .filter(|(n, m)| *n == regime && *m == "state_space")
            .count();
        t.sort_by(f64::total_cmp);
        let _ = writeln!(
            out,
            "{regime}: likelihood fit per track ({frames} frames) median {:.3} s, max {:.3} s; {n_ss} of {} fitted by the state-space model",
            gait::median(&t).unwrap_or(0.0),
            t.last().copied().unwrap_or(0.0),
            t.len()
        );
    }
}
