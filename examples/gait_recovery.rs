//! Recovery of alpha, lambda, v and gamma by both estimators on synthetic tracks in the
//! paper's two regimes: median relative error (estimate / truth - 1) over COUNT tracks of
//! LOOPS radians of turning each, as a markdown table.
//!
//! cargo run --release --example gait_recovery -- [COUNT=20] [LOOPS=400]
use std::io::Write;
use tanglekit::gait::{self, synth::*, tracks::Segment};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let count: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(20);
    let loops: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(400.0);
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{count} tracks of {loops} rad (alpha t) each; localisation noise as a fraction of a frame's step v dt; median error over tracks\n");
    let _ = writeln!(out, "| regime | gamma | D_R/alpha | pos. noise | ML alpha | ML lambda | ML v | ML gamma | paper alpha | paper lambda | paper v | paper gamma |");
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|---|---|");
    let t0 = std::time::Instant::now();
    let mut n_tracks = 0usize;
    for (name, fps, alpha, cutoff, speed) in [
        ("untangling 1067 fps, 15 ms", 1067.0, 30.0, 0.015, 100.0),
        ("tangling 30 fps, 1.5 s", 30.0, 0.8, 1.5, 3.0),
    ] {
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
                    let mut r: [Vec<f64>; 8] = Default::default();
                    for tr in &trs {
                        let seg = [Segment {
                            start_frame: 0,
                            x: tr.x.clone(),
                            y: tr.y.clone(),
                        }];
                        let f = gait::likelihood::fit_likelihood(&seg, dt, &Default::default())
                            .unwrap();
                        let q =
                            gait::paper::fit_paper(&seg, dt, cutoff, Default::default()).unwrap();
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
                        for (k, v) in vals.iter().enumerate() {
                            r[k].push(v - 1.0);
                        }
                        n_tracks += 1;
                    }
                    let m = |v: &Vec<f64>| format!("{:+.1} %", gait::median(v).unwrap() * 100.0);
                    let _ = writeln!(out, "| {name} | {gamma} | {dr} | {pn} | {} | {} | {} | {} | {} | {} | {} | {} |",
                        m(&r[0]), m(&r[1]), m(&r[2]), m(&r[3]), m(&r[4]), m(&r[5]), m(&r[6]), m(&r[7]));
                }
            }
        }
    }
    let _ = writeln!(
        out,
        "\n{n_tracks} tracks simulated and fitted by both methods in {:.1} s (1 thread)",
        t0.elapsed().as_secs_f64()
    );
}
