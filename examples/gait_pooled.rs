//! Pooled against per-track likelihood fits (issue 10 item 5): COUNT tracks of LOOPS
//! radians each drawn from one gait, fitted one by one (median relative error over
//! tracks, as `gait_recovery`) and jointly (one likelihood over all of them with
//! shared parameters, `gait::fit_group`), with whether the pooled 95 % interval
//! covers the truth.
//!
//! cargo run --release --example gait_pooled -- [COUNT=20] [LOOPS=100] [SEED=1]
use std::f64::consts::TAU;
use std::io::Write;
use tanglekit::gait::{self, synth::*, tracks, FitOptions, Methods};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let count: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(20);
    let loops: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(100.0);
    let seed: u64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(1);
    let mut opts = FitOptions {
        methods: Methods::parse("likelihood").unwrap(),
        ..Default::default()
    };
    opts.likelihood.block = std::env::var("BLOCK").ok().and_then(|b| b.parse().ok());
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{count} tracks of {loops} rad each, seed {seed}; per track: median of (estimate / truth - 1) over the tracks fitted; pooled: one joint fit (in brackets: does its 95 % interval cover the truth)\n");
    let _ = writeln!(out, "| regime | gamma | D_R/alpha | pos. noise | per-track alpha | per-track gamma | per-track v | pooled alpha | pooled lambda | pooled gamma | pooled v | tracks pooled |");
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|---|---|");
    for (name, fps, alpha, speed) in [
        ("untangling 1067 fps", 1067.0, 30.0, 100.0),
        ("tangling 30 fps", 30.0, 0.8, 3.0),
    ] {
        for gamma in [0.68, 0.36] {
            for dr in [0.1, 0.2, 0.4] {
                for pn in [0.0, 0.03] {
                    let lambda = alpha / (TAU * gamma);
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
                    let trs = simulate_tracks(&p, count, seed);
                    let set = tracks::TrackSet {
                        source: "synthetic".into(),
                        dt: 1.0 / fps,
                        dt_inferred: false,
                        warnings: vec![],
                        tracks: trs
                            .iter()
                            .enumerate()
                            .map(|(k, t)| tracks::Track {
                                id: k as i64,
                                n_spots: t.x.len(),
                                duration: (t.x.len() - 1) as f64 / fps,
                                segments: vec![tracks::Segment {
                                    start_frame: 0,
                                    x: t.x.clone(),
                                    y: t.y.clone(),
                                }],
                                warnings: vec![],
                                usable: true,
                            })
                            .collect(),
                    };
                    let fits = gait::fit_trackset(&set, &opts);
                    let per = |g: &dyn Fn(&gait::Estimate) -> Option<f64>| {
                        gait::median(
                            &fits
                                .iter()
                                .filter_map(|f| g(&f.likelihood.as_ref()?.0))
                                .collect::<Vec<_>>(),
                        )
                        .map_or("-".into(), |m| format!("{:+.1} %", 100.0 * m))
                    };
                    let members: Vec<(usize, Option<String>)> =
                        (0..fits.len()).map(|i| (i, None)).collect();
                    let g = gait::fit_group("synthetic", "all", &members, &fits, set.dt, &opts);
                    let pooled = |est: Option<f64>, ci: Option<(f64, f64)>, truth: f64| match est {
                        Some(e) => format!(
                            "{:+.1} % ({})",
                            100.0 * (e / truth - 1.0),
                            match ci {
                                Some((a, b)) if a <= truth && truth <= b => "yes",
                                Some(_) => "no",
                                None => "-",
                            }
                        ),
                        None => "-".into(),
                    };
                    let l = g.likelihood.as_ref().map(|x| &x.1);
                    let _ = writeln!(
                        out,
                        "| {name} | {gamma} | {dr} | {pn} | {} | {} | {} | {} | {} | {} | {} | {} |",
                        per(&|e| Some(e.alpha / alpha - 1.0)),
                        per(&|e| Some(e.gamma? / gamma - 1.0)),
                        per(&|e| Some(e.speed / speed - 1.0)),
                        pooled(l.map(|l| l.alpha), l.and_then(|l| l.alpha_ci), alpha),
                        pooled(l.map(|l| l.lambda), l.and_then(|l| l.lambda_ci), lambda),
                        pooled(l.map(|l| l.gamma), l.and_then(|l| l.gamma_ci), gamma),
                        pooled(l.map(|l| l.speed), l.and_then(|l| l.speed_ci), speed),
                        g.track_ids.len()
                    );
                }
            }
        }
    }
}
