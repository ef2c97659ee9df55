//! Gait fitting on tracks drawn from the model with known parameters, the cut-off
//! robustness of the paper's recipe, and the fit-gait / synth-tracks commands.
// Helpers and imports shared with the tests that run the binary (feature `cli`).
#![cfg_attr(not(feature = "cli"), allow(unused))]

mod common;

use std::f64::consts::TAU;
use tanglekit::gait::{self, likelihood, paper, synth, tracks::Segment, FitOptions};

struct Recovery {
    alpha: f64,
    lambda: f64,
    speed: f64,
    gamma: f64,
    paper_gamma: f64,
}

/// The one segment of a synthetic track.
fn segment(t: &synth::SynthTrack) -> Segment {
    Segment {
        start_frame: 0,
        x: t.x.clone(),
        y: t.y.clone(),
    }
}

/// Synthetic tracks as a clean track set, one segment each.
fn trackset(tracks: &[synth::SynthTrack], fps: f64) -> gait::tracks::TrackSet {
    gait::tracks::TrackSet {
        source: "synthetic".into(),
        dt: 1.0 / fps,
        dt_inferred: false,
        warnings: vec![],
        tracks: tracks
            .iter()
            .enumerate()
            .map(|(k, t)| gait::tracks::Track {
                id: k as i64,
                n_spots: t.x.len(),
                duration: (t.x.len() - 1) as f64 / fps,
                segments: vec![segment(t)],
                warnings: vec![],
                usable: true,
            })
            .collect(),
    }
}

#[allow(clippy::too_many_arguments)]
/// Median relative errors (estimate / truth - 1) over `count` tracks of `loops`
/// radians of turning each.
fn recovery(
    fps: f64,
    alpha: f64,
    gamma: f64,
    dr_over_alpha: f64,
    pos_frac: f64,
    count: usize,
    loops: f64,
    cutoff: f64,
) -> Recovery {
    let lambda = alpha / (TAU * gamma);
    let speed = 2.0;
    let p = synth::SynthParams {
        alpha,
        lambda,
        speed,
        rot_noise: dr_over_alpha * alpha,
        trans_noise: 0.0,
        pos_noise: pos_frac * speed / fps,
        fps,
        duration: loops / alpha,
    };
    let tracks = synth::simulate_tracks(&p, count, 2024);
    let dt = 1.0 / fps;
    let mut r = [vec![], vec![], vec![], vec![], vec![]];
    for tr in &tracks {
        let seg = [segment(tr)];
        let f = likelihood::fit_likelihood(&seg, dt, &Default::default()).unwrap();
        r[0].push(f.alpha / alpha - 1.0);
        r[1].push(f.lambda / lambda - 1.0);
        r[2].push(f.speed / speed - 1.0);
        r[3].push(f.gamma / gamma - 1.0);
        let q = paper::fit_paper(&seg, dt, cutoff, Default::default()).unwrap();
        r[4].push(q.alpha / (TAU * q.lambda) / gamma - 1.0);
    }
    let m = |v: &Vec<f64>| gait::median(v).unwrap();
    Recovery {
        alpha: m(&r[0]),
        lambda: m(&r[1]),
        speed: m(&r[2]),
        gamma: m(&r[3]),
        paper_gamma: m(&r[4]),
    }
}

fn check(name: &str, r: &Recovery) {
    eprintln!(
        "{name}: alpha {:+.3} lambda {:+.3} v {:+.3} gamma {:+.3} | paper gamma {:+.3}",
        r.alpha, r.lambda, r.speed, r.gamma, r.paper_gamma
    );
    assert!(r.alpha.abs() < 0.05, "{name}: alpha off by {:.3}", r.alpha);
    assert!(r.speed.abs() < 0.05, "{name}: speed off by {:.3}", r.speed);
    assert!(r.gamma.abs() < 0.15, "{name}: gamma off by {:.3}", r.gamma);
}

/// Untangling regime: 1067 frames/s, alpha = 30 /s, 15 ms cut-off.
#[test]
fn likelihood_recovers_the_untangling_gait() {
    for (gamma, dr, pn, count, loops) in [
        (0.36, 0.0, 0.03, 8, 150.0),
        (0.68, 0.1, 0.03, 8, 150.0),
        (0.36, 0.4, 0.03, 10, 400.0),
        (0.68, 0.4, 0.03, 10, 400.0),
    ] {
        let r = recovery(1067.0, 30.0, gamma, dr, pn, count, loops, 0.015);
        check(&format!("untangling gamma={gamma} D_R/alpha={dr}"), &r);
        if dr >= 0.4 {
            // The recipe's spurious sign changes: gamma far too low.
            assert!(
                r.paper_gamma < -0.4,
                "paper gamma off by only {:.3}",
                r.paper_gamma
            );
        }
    }
}

/// Tangling regime: 30 frames/s, alpha = 0.8 /s, 1.5 s cut-off.
#[test]
fn likelihood_recovers_the_tangling_gait() {
    for (gamma, dr, pn, count, loops) in [
        (0.68, 0.0, 0.03, 8, 150.0),
        (0.36, 0.1, 0.03, 8, 150.0),
        (0.36, 0.4, 0.03, 10, 400.0),
        (0.68, 0.4, 0.03, 10, 400.0),
    ] {
        let r = recovery(30.0, 0.8, gamma, dr, pn, count, loops, 1.5);
        check(&format!("tangling gamma={gamma} D_R/alpha={dr}"), &r);
    }
}

#[test]
fn likelihood_intervals_cover_the_truth_most_of_the_time() {
    let (alpha, gamma) = (30.0, 0.5);
    let p = synth::SynthParams {
        alpha,
        lambda: alpha / (TAU * gamma),
        speed: 2.0,
        rot_noise: 0.1 * alpha,
        trans_noise: 0.0,
        pos_noise: 0.02 * 2.0 / 1067.0,
        fps: 1067.0,
        duration: 150.0 / alpha,
    };
    let tracks = synth::simulate_tracks(&p, 20, 77);
    let mut covered = 0;
    for tr in &tracks {
        let seg = [segment(tr)];
        let f = likelihood::fit_likelihood(&seg, 1.0 / 1067.0, &Default::default()).unwrap();
        let (lo, hi) = f.gamma_ci.expect("interval");
        assert!(lo < f.gamma && f.gamma < hi);
        if lo <= gamma && gamma <= hi {
            covered += 1;
        }
    }
    // Nominal 95 %: 19 of 20; allow for the slightly optimistic intervals.
    assert!(covered >= 15, "only {covered} of 20 intervals cover gamma");
}

/// The paper's robustness claim: the recipe's gamma and R barely move over a 3x
/// range of cut-off when the tracks carry little rotational noise, and drift with the
/// cut-off when they carry a lot (spurious sign changes below the cut-off), which is
/// what the cut-off figure shows.
#[test]
fn cutoff_robustness_of_the_paper_recipe() {
    let scan = |dr: f64, filter: gait::filter::Filter| {
        let (alpha, gamma, fps) = (30.0, 0.68, 1067.0);
        let p = synth::SynthParams {
            alpha,
            lambda: alpha / (TAU * gamma),
            speed: 50.0,
            rot_noise: dr * alpha,
            trans_noise: 0.0,
            pos_noise: 0.01 * 50.0 / fps,
            fps,
            duration: 100.0 / alpha,
        };
        let tracks = synth::simulate_tracks(&p, 8, 5);
        let set = trackset(&tracks, fps);
        let opts = FitOptions {
            cutoff: Some(0.015),
            ell: Some(1.5),
            filter,
            ..Default::default()
        };
        let fits = gait::fit_trackset(&set, &opts);
        let rows = gait::report::cutoff_scan(&fits, 0.015, &opts.cutoff_scan);
        (
            gait::report::max_rel_change(&rows, |r| r.median_gamma).unwrap(),
            gait::report::max_rel_change(&rows, |r| r.median_loop_number).unwrap(),
        )
    };
    use gait::filter::Filter;
    for filter in [Filter::Fir, Filter::Butterworth] {
        let (g0, r0) = scan(0.0, filter);
        eprintln!("{filter:?}: D_R = 0: gamma varies {g0:.3}, R {r0:.3} over the 3x range");
        assert!(
            g0 < 0.10 && r0 < 0.10,
            "{filter:?}: noise-free recipe not robust: {g0} {r0}"
        );
        let (g4, r4) = scan(0.4, filter);
        eprintln!("{filter:?}: D_R = 0.4 alpha: gamma varies {g4:.3}, R {r4:.3} over the 3x range");
        // The FIR's stop edge sits near Nyquist whatever the cut-off (f_s = f_p + 0.15
        // (f_N - f_p)), so the noise it lets through, and the spurious sign changes,
        // move less with the cut-off than the Butterworth's: 16 % against 43 %.
        let floor = if filter == Filter::Fir { 0.1 } else { 0.3 };
        assert!(
            g4 > floor && g4 > 10.0 * g0,
            "{filter:?}: noisy recipe unexpectedly robust: {g4}"
        );
    }
}

#[cfg(feature = "cli")]
#[test]
fn fit_gait_command_writes_the_report() {
    let dir = common::scratch("fit-gait");
    let csv = dir.join("tracks.csv");
    let exe = env!("CARGO_BIN_EXE_tanglekit");
    let st = std::process::Command::new(exe)
        .args([
            "synth-tracks",
            "--alpha",
            "0.8",
            "--lambda",
            "0.19",
            "--speed",
            "3",
            "--rot-noise",
            "0.08",
        ])
        .args([
            "--pos-noise",
            "0.003",
            "--fps",
            "30",
            "--duration",
            "120",
            "--count",
            "4",
            "--seed",
            "3",
        ])
        .arg("--out")
        .arg(&csv)
        .status()
        .unwrap();
    assert!(st.success());
    let out = dir.join("out");
    let o = std::process::Command::new(exe)
        .arg("fit-gait")
        .arg(&csv)
        .arg("--out")
        .arg(&out)
        .args(["--cutoff", "1.5s", "--ell", "1.5"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("gait.json")).unwrap()).unwrap();
    let tracks = v["tracks"].as_array().unwrap();
    assert_eq!(tracks.len(), 4);
    for t in tracks {
        for k in ["track_id", "n_spots", "duration", "warnings"] {
            assert!(!t[k].is_null(), "missing {k}");
        }
        for m in ["paper", "likelihood"] {
            for k in ["alpha", "lambda", "speed", "gamma", "loop_number"] {
                assert!(t[m][k].as_f64().is_some_and(|x| x > 0.0), "{m}.{k}");
            }
        }
        let g = t["likelihood"]["gamma"].as_f64().unwrap();
        let r = t["likelihood"]["loop_number"].as_f64().unwrap();
        let (a, v_) = (
            t["likelihood"]["alpha"].as_f64().unwrap(),
            t["likelihood"]["speed"].as_f64().unwrap(),
        );
        assert!((r - v_ / (a * 1.5)).abs() < 1e-9 * r);
        assert!((g - a / (TAU * t["likelihood"]["lambda"].as_f64().unwrap())).abs() < 1e-9 * g);
    }
    // The paper recipe's filter is the Kaiser FIR unless asked otherwise, and its
    // edges are those of MATLAB's lowpass at 30 frames/s and a 1.5 s cut-off.
    assert_eq!(v["filter"]["kind"], "fir");
    assert!((v["filter"]["pass_edge_hz"].as_f64().unwrap() - 1.0 / 1.5).abs() < 1e-12);
    let f_s = 1.0 / 1.5 + 0.15 * (15.0 - 1.0 / 1.5);
    // The frame interval is inferred from times written to a few digits.
    assert!((v["filter"]["stop_edge_hz"].as_f64().unwrap() - f_s).abs() < 1e-4);
    let paper_gamma = |v: &serde_json::Value| v["summary"]["paper"]["median_gamma"].as_f64();
    let bw = dir.join("out-bw");
    let o = std::process::Command::new(exe)
        .arg("fit-gait")
        .arg(&csv)
        .arg("--out")
        .arg(&bw)
        .args([
            "--cutoff",
            "1.5s",
            "--method",
            "paper",
            "--filter",
            "butterworth",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let vb: serde_json::Value =
        serde_json::from_slice(&std::fs::read(bw.join("gait.json")).unwrap()).unwrap();
    assert_eq!(vb["filter"]["kind"], "butterworth");
    assert!(paper_gamma(&vb).unwrap() != paper_gamma(&v).unwrap());
    let o = std::process::Command::new(exe)
        .arg("fit-gait")
        .arg(&csv)
        .arg("--out")
        .arg(dir.join("out-bad"))
        .args(["--filter", "bessel"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("use fir or butterworth"));
    // A cut-off above Nyquist (20 Hz at 30 frames/s, Nyquist 15 Hz) is warned about.
    let o = std::process::Command::new(exe)
        .arg("fit-gait")
        .arg(&csv)
        .arg("--out")
        .arg(dir.join("out-fast"))
        .args(["--cutoff", "0.05s", "--method", "paper"])
        .output()
        .unwrap();
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("above the Nyquist frequency"));
    let s = &v["summary"]["likelihood"];
    assert_eq!(s["n_tracks"], 4);
    for k in [
        "mean_gamma",
        "median_gamma",
        "mean_loop_number",
        "median_loop_number",
        "sd_gamma",
    ] {
        assert!(s[k].as_f64().is_some(), "summary {k}");
    }
    // True gamma 0.8 / (2 pi 0.19) = 0.67; 4 short tracks: a loose check.
    let mg = s["median_gamma"].as_f64().unwrap();
    assert!((mg / 0.67 - 1.0).abs() < 0.35, "median gamma {mg}");
    for png in ["tracks.png", "theta.png", "cutoff.png", "scatter.png"] {
        let img = image::open(out.join(png)).unwrap();
        assert!(img.width() > 500);
    }
    let csv_out = std::fs::read_to_string(out.join("gait.csv")).unwrap();
    assert_eq!(csv_out.lines().count(), 1 + 8);
    // Without --ell no loop number is written (and no null).
    let out2 = dir.join("out2");
    let o = std::process::Command::new(exe)
        .arg("fit-gait")
        .arg(&csv)
        .arg("--out")
        .arg(&out2)
        .args(["--method", "likelihood"])
        .output()
        .unwrap();
    assert!(o.status.success());
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out2.join("gait.json")).unwrap()).unwrap();
    assert!(v["tracks"][0]["likelihood"].get("loop_number").is_none());
    assert!(v["tracks"][0].get("paper").is_none());
}

#[cfg(feature = "cli")]
#[test]
fn fit_gait_fails_cleanly_on_unusable_files() {
    let dir = common::scratch("fit-gait-bad");
    let exe = env!("CARGO_BIN_EXE_tanglekit");
    let bad = dir.join("short.csv");
    std::fs::write(
        &bad,
        "track,t,x,y\n1,0,0,0\n1,1,1,0\n1,1,2,0\n2,0,0,0\n2,1,1,1\n",
    )
    .unwrap();
    let o = std::process::Command::new(exe)
        .arg("fit-gait")
        .arg(&bad)
        .arg("--out")
        .arg(dir.join("o"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("short.csv") && err.contains("no track could be fitted"),
        "{err}"
    );
    assert!(err.contains("duplicate frames"), "{err}");
    assert!(!dir.join("o").join("gait.json").exists());
    let o = std::process::Command::new(exe)
        .arg("fit-gait")
        .arg(dir.join("missing.csv"))
        .arg("--out")
        .arg(dir.join("o"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing.csv"));
}

#[test]
fn fits_do_not_depend_on_the_thread_count() {
    let p = synth::SynthParams {
        alpha: 0.8,
        lambda: 0.3,
        speed: 3.0,
        rot_noise: 0.1,
        trans_noise: 0.0,
        pos_noise: 0.002,
        fps: 30.0,
        duration: 100.0,
    };
    let tracks = synth::simulate_tracks(&p, 6, 11);
    let set = trackset(&tracks, p.fps);
    let opts = FitOptions {
        ell: Some(1.5),
        ..Default::default()
    };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let fits = pool.install(|| gait::fit_trackset(&set, &opts));
        serde_json::to_string(&gait::report::GaitReport::new(&set, &fits, &opts)).unwrap()
    };
    assert_eq!(run(1), run(2));
}

#[cfg(feature = "cli")]
#[test]
fn a_stationary_track_is_reported_not_fitted_and_others_survive() {
    let dir = common::scratch("fit-gait-still");
    let exe = env!("CARGO_BIN_EXE_tanglekit");
    let mut s = String::from("track,t,x,y\n");
    for f in 0..200 {
        s.push_str(&format!("1,{},{},{}\n", f as f64 * 0.1, 5.0, 5.0));
    }
    let p = synth::SynthParams {
        alpha: 2.0,
        lambda: 0.5,
        speed: 3.0,
        rot_noise: 0.1,
        trans_noise: 0.0,
        pos_noise: 0.001,
        fps: 10.0,
        duration: 60.0,
    };
    let tr = synth::simulate_track(&p, 1, 0);
    for f in 0..tr.x.len() {
        s.push_str(&format!("2,{},{},{}\n", f as f64 * 0.1, tr.x[f], tr.y[f]));
    }
    let file = dir.join("still.csv");
    std::fs::write(&file, s).unwrap();
    let o = std::process::Command::new(exe)
        .arg("fit-gait")
        .arg(&file)
        .arg("--out")
        .arg(dir.join("o"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("o").join("gait.json")).unwrap()).unwrap();
    let t1 = &v["tracks"][0];
    assert_eq!(t1["track_id"], 1);
    assert!(t1.get("likelihood").is_none());
    assert!(!t1["warnings"].as_array().unwrap().is_empty());
    assert!(v["tracks"][1]["likelihood"]["gamma"].as_f64().is_some());
}

/// Short, noisy tracks (187 rad, D_R / alpha = 0.2, localisation noise a fifth of a
/// frame's step): before the sampling was capped at a hundred increments a track,
/// some rough fits found almost no drift, asked for a spacing of hundreds of frames,
/// kept a dozen increments and did not converge (4 of 200 tracks, spacings 43-402).
/// Every fit must now keep at least 100 increments and reach a stationary maximum.
#[test]
fn short_noisy_tracks_keep_enough_increments() {
    let p = synth::SynthParams {
        alpha: 40.0,
        lambda: 12.7,
        speed: 2.0,
        rot_noise: 8.0,
        trans_noise: 0.0,
        pos_noise: 0.0004,
        fps: 1067.0,
        duration: 4.686,
    };
    let dt = 1.0 / p.fps;
    // Tracks 6 and 7 of seed 1 are two of the four that failed.
    for index in [6u64, 7] {
        let tr = synth::simulate_track(&p, 1, index);
        let seg = [segment(&tr)];
        let f = likelihood::fit_likelihood(&seg, dt, &Default::default()).unwrap();
        assert!(
            f.n_increments >= likelihood::MIN_INCREMENTS,
            "track {index}: {} increments at spacing {}",
            f.n_increments,
            f.spacing
        );
        assert!(f.converged, "track {index}: not converged");
    }
}

/// Issue 10 item 3's setup: 30 frames/s, v = 1 mm/s, alpha = 2 rad/s, D_R / alpha = 0.1,
/// 12 tracks of 120 s, localisation noise sigma = a third of a frame's step.
fn noisy_floor_tracks(gamma: f64) -> Vec<synth::SynthTrack> {
    let alpha = 2.0;
    let p = synth::SynthParams {
        alpha,
        lambda: alpha / (TAU * gamma),
        speed: 1.0,
        rot_noise: 0.1 * alpha,
        trans_noise: 0.0,
        pos_noise: 1.0 / 30.0 / 3.0,
        fps: 30.0,
        duration: 120.0,
    };
    synth::simulate_tracks(&p, 12, 1)
}

/// Intervals are built on the log scale, so however noisy the track they stay
/// positive and contain the estimate (the symmetric alpha (1 +- 1.96 se) did not).
#[test]
fn likelihood_intervals_stay_positive_under_heavy_localisation_noise() {
    for tr in noisy_floor_tracks(0.36) {
        let f =
            likelihood::fit_likelihood(&[segment(&tr)], 1.0 / 30.0, &Default::default()).unwrap();
        for (name, est, ci) in [
            ("alpha", f.alpha, f.alpha_ci),
            ("lambda", f.lambda, f.lambda_ci),
            ("gamma", f.gamma, f.gamma_ci),
            ("speed", f.speed, f.speed_ci),
        ] {
            if let Some((lo, hi)) = ci {
                assert!(0.0 <= lo && lo < est && est < hi, "{name}: {lo} {est} {hi}");
                // Log-symmetric: the estimate is the geometric mean of the ends (unless
                // they under/overflow: one track here collapses to lambda ~ 2e-7 with an
                // interval of (0, inf), which item 4's verdicts are to flag).
                if lo > 0.0 && hi.is_finite() {
                    assert!(((lo * hi).sqrt() / est - 1.0).abs() < 1e-9, "{name}");
                } else {
                    assert!(name == "lambda" || name == "gamma", "{name}: {lo} {hi}");
                }
            }
        }
    }
}

/// Fits of the floor tracks (sigma a third of a frame's step) by the state-space
/// likelihood, in parallel (each fit is deterministic, so the order of work does not
/// matter).
/// The two tests below share them (computed once: 24 fits of 3601 frames).
fn state_space_floor_fits(gamma: f64) -> &'static [likelihood::LikelihoodFit] {
    use rayon::prelude::*;
    static FITS: std::sync::OnceLock<[Vec<likelihood::LikelihoodFit>; 2]> =
        std::sync::OnceLock::new();
    let fits = FITS.get_or_init(|| {
        let opts = likelihood::LikelihoodOptions {
            model: likelihood::LikelihoodModel::StateSpace,
            ..Default::default()
        };
        [0.68, 0.36].map(|g| {
            noisy_floor_tracks(g)
                .par_iter()
                .map(|tr| likelihood::fit_likelihood(&[segment(tr)], 1.0 / 30.0, &opts).unwrap())
                .collect()
        })
    });
    &fits[if gamma == 0.68 { 0 } else { 1 }]
}

/// What the state-space likelihood on the positions (src/gait/kalman.rs) gains under
/// heavy localisation noise, where the chord-increment HMM loses alpha (-63 % at gamma
/// 0.68, -82 % at 0.36; BENCHMARKS.md, "localisation noise"): on the floor tracks
/// (sigma a third of a step, D_R / alpha = 0.1, 12 tracks of 120 s at 30 frames/s)
/// median alpha within 10 %, v within 5 % and sigma within 15 %, for both SI gaits
/// (sigma is learnt across the heading only since the radial model error of
/// src/gait/kalman.rs; measured -10 %).
#[test]
fn state_space_likelihood_recovers_alpha_and_speed_under_localisation_noise() {
    for gamma in [0.68, 0.36] {
        let fits = state_space_floor_fits(gamma);
        let rel = |f: &dyn Fn(&likelihood::LikelihoodFit) -> f64| {
            gait::median(&fits.iter().map(f).collect::<Vec<_>>()).unwrap()
        };
        let a = rel(&|f| f.alpha / 2.0 - 1.0);
        let v = rel(&|f| f.speed - 1.0);
        let s = rel(&|f| f.pos_noise / (1.0 / 90.0) - 1.0);
        assert!(a.abs() < 0.10, "gamma {gamma}: alpha {a}");
        assert!(v.abs() < 0.05, "gamma {gamma}: v {v}");
        assert!(s.abs() < 0.15, "gamma {gamma}: sigma {s}");
        let mut with_ci = 0;
        for f in fits {
            assert_eq!(f.model, likelihood::LikelihoodModel::StateSpace);
            if let Some((lo, hi)) = f.pos_noise_ci {
                assert!(0.0 < lo && lo < f.pos_noise && f.pos_noise < hi);
                with_ci += 1;
            }
        }
        eprintln!("gamma {gamma}: alpha {a:+.3} v {v:+.3} sigma {s:+.3}, {with_ci} of {} with a sigma interval, converged {}", fits.len(), fits.iter().filter(|f| f.converged).count());
        // The information is not negative definite at every maximum found (no
        // intervals then, which fit-gait warns about).
        // Measured: 11 and 12 of 12 (seed 1).
        assert!(4 * with_ci >= 3 * fits.len(), "{with_ci} of {}", fits.len());
    }
}

/// The floor issue 10 item 3 asks for, in full, at its point (sigma a third of a
/// frame's step): medians of alpha, gamma and v within 10, 15 and 5 %, and the 95 %
/// intervals of alpha, lambda, gamma and v covering the truth 85-99 % of the time.
/// Measured (seed 1): alpha +4.5 / +2.2 %, gamma -11.8 / -10.7 %, v -0.0 / -0.1 % (gamma
/// 0.68 / 0.36), intervals covering in 82 of 96: the floor is met, coverage at its
/// lower edge (BENCHMARKS.md).
#[test]
fn likelihood_meets_the_localisation_noise_floor() {
    let (mut covered, mut intervals) = (0usize, 0usize);
    for gamma in [0.68, 0.36] {
        let alpha = 2.0;
        let lambda = alpha / (TAU * gamma);
        let fits = state_space_floor_fits(gamma);
        let mut r = [vec![], vec![], vec![]];
        for f in fits {
            r[0].push(f.alpha / alpha - 1.0);
            r[1].push(f.gamma / gamma - 1.0);
            r[2].push(f.speed - 1.0);
            for (ci, truth) in [
                (f.alpha_ci, alpha),
                (f.lambda_ci, lambda),
                (f.gamma_ci, gamma),
                (f.speed_ci, 1.0),
            ] {
                intervals += 1;
                covered += ci.is_some_and(|(a, b)| a <= truth && truth <= b) as usize;
            }
        }
        let m = |v: &Vec<f64>| gait::median(v).unwrap();
        assert!(m(&r[0]).abs() < 0.10, "gamma {gamma}: alpha {}", m(&r[0]));
        assert!(m(&r[1]).abs() < 0.15, "gamma {gamma}: gamma {}", m(&r[1]));
        assert!(m(&r[2]).abs() < 0.05, "gamma {gamma}: v {}", m(&r[2]));
    }
    let share = covered as f64 / intervals as f64;
    eprintln!("coverage {covered} / {intervals}");
    assert!(
        (0.85..=0.99).contains(&share),
        "coverage {covered} / {intervals}"
    );
}

/// Tracks the switching model does not describe get a verdict with numbers, never a
/// small alpha or lambda reported as a gait: pure Brownian motion (no heading at all)
/// and a straight run (alpha = 0) with localisation noise, against a model track.
#[test]
fn tracks_off_the_model_are_rejected_with_numbers() {
    let fps = 30.0;
    let base = synth::SynthParams {
        alpha: 0.0,
        lambda: 0.0,
        speed: 0.0,
        rot_noise: 0.0,
        trans_noise: 0.01,
        pos_noise: 0.0,
        fps,
        duration: 120.0,
    };
    let brownian = synth::simulate_track(&base, 9, 0);
    let straight = synth::simulate_track(
        &synth::SynthParams {
            speed: 1.0,
            trans_noise: 0.0,
            pos_noise: 0.01,
            ..base
        },
        9,
        1,
    );
    let model = synth::simulate_track(
        &synth::SynthParams {
            alpha: 0.8,
            lambda: 0.19,
            speed: 1.0,
            rot_noise: 0.08,
            trans_noise: 0.0,
            pos_noise: 0.003,
            ..base
        },
        9,
        2,
    );
    let set = trackset(&[brownian, straight, model], fps);
    let opts = FitOptions {
        methods: gait::Methods::parse("likelihood").unwrap(),
        ..Default::default()
    };
    let fits = gait::fit_trackset(&set, &opts);
    for f in &fits[..2] {
        assert!(
            f.likelihood.is_none(),
            "track {} fitted: {:?}",
            f.track_id,
            f.likelihood
        );
        let w = f.warnings.join(" | ");
        assert!(
            w.contains("model rejected")
                || w.contains("no turning found")
                || w.contains("no directed motion"),
            "track {}: {w}",
            f.track_id
        );
        // The reason carries a number.
        assert!(w.chars().any(|c| c.is_ascii_digit()), "{w}");
    }
    assert!(fits[2].likelihood.is_some(), "{:?}", fits[2].warnings);
}

/// The likelihood verdict of a fit, by status and rejection kind, and one of its
/// numbers.
fn verdict(f: &gait::TrackFit) -> &gait::Verdict {
    f.likelihood_verdict.as_ref().expect("likelihood ran")
}

fn number(v: &gait::Verdict, key: &str) -> f64 {
    v.numbers
        .iter()
        .find(|(k, _)| k == key)
        .unwrap_or_else(|| panic!("no {key} in {:?}", v.numbers))
        .1
}

/// Issue 10 item 4: each control track off the model gets its own clear verdict with
/// the numbers behind it, and a model track keeps its fit and a good goodness of fit:
/// - Brownian motion (D_T = 0.01 mm^2/s): `not_moving`, the mean squared displacement
///   has no ballistic part (share below a half at every lag tried);
/// - a straight run (v = 1 mm/s, 10 um noise): `model_rejected` (`no_turning`), less
///   than 2 pi of turning over the track;
/// - a model track whose head stands still for its middle 40 s: `fitted`, the stall
///   found (about 1200 frames) and cut out, v within 2 % and alpha within 5 % of the
///   moving two thirds fitted alone; fitted whole, the same track's speed is more than 10 % low (the still
///   third averaged in).
#[test]
fn control_tracks_get_clear_verdicts_with_numbers() {
    let fps = 30.0;
    let base = synth::SynthParams {
        alpha: 0.0,
        lambda: 0.0,
        speed: 0.0,
        rot_noise: 0.0,
        trans_noise: 0.01,
        pos_noise: 0.0,
        fps,
        duration: 120.0,
    };
    let model = synth::SynthParams {
        alpha: 0.8,
        lambda: 0.19,
        speed: 1.0,
        rot_noise: 0.08,
        trans_noise: 0.0,
        pos_noise: 0.003,
        ..base
    };
    let brownian = synth::simulate_track(&base, 9, 0);
    let straight = synth::simulate_track(
        &synth::SynthParams {
            speed: 1.0,
            trans_noise: 0.0,
            pos_noise: 0.01,
            ..base
        },
        9,
        1,
    );
    let clean = synth::simulate_track(&model, 9, 2);
    let (clean_x, clean_y) = (clean.x.clone(), clean.y.clone());
    let stalled = synth::with_stall(&clean, 1200, 2400, 0.003, 2);
    let set = trackset(&[brownian, straight, clean, stalled.clone()], fps);
    let opts = FitOptions {
        methods: gait::Methods::parse("likelihood").unwrap(),
        ..Default::default()
    };
    let fits = gait::fit_trackset(&set, &opts);
    use gait::Status;

    let v = verdict(&fits[0]);
    assert_eq!(v.status, Status::NotMoving, "{:?}", v);
    assert!(number(v, "ballistic_share") < 0.5, "{:?}", v.numbers);
    assert!(v.reason.as_deref().unwrap().contains("no directed motion"));
    assert!(fits[0].likelihood.is_none());

    let v = verdict(&fits[1]);
    assert_eq!(
        (v.status, v.rejection),
        (Status::ModelRejected, Some("no_turning"))
    );
    assert!(number(v, "turned_rad") < TAU, "{:?}", v.numbers);
    assert!(fits[1].likelihood.is_none());

    let v = verdict(&fits[2]);
    assert_eq!(v.status, Status::Fitted, "{:?}", v.reason);
    assert!(fits[2].stalls.is_empty());
    // The model describes it: predictive transforms near uniform, turning evident.
    assert!(number(v, "ks_p_value") > 0.01, "{:?}", v.numbers);
    assert!(number(v, "log_lr_no_turning") > 10.0, "{:?}", v.numbers);

    let f = &fits[3];
    assert_eq!(verdict(f).status, Status::Fitted, "{:?}", verdict(f).reason);
    let still: usize = f.stalls.iter().map(|s| s.frames).sum();
    assert!((1100..=1300).contains(&still), "{:?}", f.stalls);
    assert!(f.warnings.iter().any(|w| w.contains("stood still")));
    let (e, l) = f.likelihood.as_ref().unwrap();
    // As the moving two thirds of the model track fitted alone (frames 0-1200 and
    // 2400-3600 of the clean track, the stall's ends give or take a window).
    let part = |a: usize, b: usize| Segment {
        start_frame: a as i64,
        x: clean_x[a..b].to_vec(),
        y: clean_y[a..b].to_vec(),
    };
    let reference = likelihood::fit_likelihood(
        &[part(0, 1201), part(2400, clean_x.len())],
        1.0 / fps,
        &Default::default(),
    )
    .unwrap();
    let (lo, hi) = l.alpha_ci.unwrap();
    eprintln!(
        "stall cut: alpha {} [{lo}, {hi}], v {}; moving part alone: alpha {}",
        e.alpha, e.speed, reference.alpha
    );
    assert!(
        (e.alpha / reference.alpha - 1.0).abs() < 0.05,
        "alpha {}",
        e.alpha
    );
    assert!(lo < reference.alpha && reference.alpha < hi);
    assert!((e.speed - 1.0).abs() < 0.02, "v {}", e.speed);
    // Without the cut the still third is averaged into the chord fit's speed (`auto`
    // would take the state-space fit here: the track's noise is 9 % of a step).
    let chords = likelihood::LikelihoodOptions {
        model: likelihood::LikelihoodModel::Chords,
        ..Default::default()
    };
    let whole = likelihood::fit_likelihood(&[segment(&stalled)], 1.0 / fps, &chords).unwrap();
    eprintln!("uncut: alpha {}, v {}", whole.alpha, whole.speed);
    assert!(whole.speed < 0.9, "uncut v {}", whole.speed);
}

/// A slow head filmed fast moves less than its localisation noise in four frames: the
/// speed regression then moves to longer lags (k..4k frames) instead of giving up, so
/// the likelihood fits the track as the paper's recipe does.
#[test]
fn slow_noisy_heads_are_fitted_at_longer_lags() {
    let p = synth::SynthParams {
        alpha: 0.8,
        lambda: 0.19,
        speed: 0.1,
        rot_noise: 0.08,
        trans_noise: 0.0,
        // Three frame steps of noise.
        pos_noise: 3.0 * 0.1 / 100.0,
        fps: 100.0,
        duration: 300.0,
    };
    let tr = synth::simulate_track(&p, 4, 0);
    // The chord fit's speed regression (`auto` would take the state-space fit at this
    // noise, which has no lag scale).
    let chords = likelihood::LikelihoodOptions {
        model: likelihood::LikelihoodModel::Chords,
        ..Default::default()
    };
    let f = likelihood::fit_likelihood_checked(&[segment(&tr)], 0.01, &chords).unwrap();
    assert!(f.speed_lag_frames > 1, "lag {}", f.speed_lag_frames);
    assert!((f.speed / 0.1 - 1.0).abs() < 0.05, "v {}", f.speed);
}

/// Issue 10 item 5, per track: a chord fit reported as the result (`--likelihood-model
/// chords`) gets the localisation noise from the speed regression that allows for the
/// heading's wander. Its first pass, which does not, put sigma at 0 on every one of
/// these tracks (3 % of a frame's step, untangling, D_R / alpha 0.2, 400 rad each),
/// left D_R with the localisation share (+2 to +11 %) and v 4e-4 to 1.1e-3 high.
#[test]
fn per_track_chord_fit_finds_the_localisation_noise() {
    let (alpha, gamma, fps, speed) = (30.0, 0.36, 1067.0, 100.0);
    let (dr, pn) = (0.2 * alpha, 0.03 * speed / fps);
    let p = synth::SynthParams {
        alpha,
        lambda: alpha / (TAU * gamma),
        speed,
        rot_noise: dr,
        trans_noise: 0.0,
        pos_noise: pn,
        fps,
        duration: 400.0 / alpha,
    };
    let chords = likelihood::LikelihoodOptions {
        model: likelihood::LikelihoodModel::Chords,
        ..Default::default()
    };
    let (mut s, mut d, mut v) = (Vec::new(), Vec::new(), Vec::new());
    for t in synth::simulate_tracks(&p, 6, 1) {
        let f = likelihood::fit_likelihood_checked(&[segment(&t)], 1.0 / fps, &chords).unwrap();
        s.push(f.pos_noise / pn - 1.0);
        d.push(f.rot_noise.unwrap() / dr - 1.0);
        v.push(f.speed / speed - 1.0);
    }
    eprintln!("sigma {s:+.3?}\nD_R {d:+.3?}\nv {v:+.5?}");
    for ((s, d), v) in s.iter().zip(&d).zip(&v) {
        assert!(s.abs() < 0.3, "sigma {s:+.3}");
        assert!(d.abs() < 0.1, "D_R {d:+.3}");
        assert!(v.abs() < 4e-4, "v {v:+.2e}");
    }
    let med = gait::median(&s).unwrap();
    assert!(med.abs() < 0.15, "median sigma {med:+.3}");
}

/// The untangling draw of BENCHMARKS.md's 100-rad table (1067 frames/s, alpha 30 /s,
/// gamma 0.36, D_R / alpha 0.2, seed 1), fitted one by one and pooled.
fn untangling_100_rad(dr: f64, pn: f64) -> (f64, gait::GroupFit) {
    let (alpha, gamma, fps, speed) = (30.0, 0.36, 1067.0, 100.0);
    let p = synth::SynthParams {
        alpha,
        lambda: alpha / (TAU * gamma),
        speed,
        rot_noise: dr * alpha,
        trans_noise: 0.0,
        pos_noise: pn * speed / fps,
        fps,
        duration: 100.0 / alpha,
    };
    let set = trackset(&synth::simulate_tracks(&p, 20, 1), fps);
    let opts = FitOptions {
        methods: gait::Methods::parse("likelihood").unwrap(),
        ..Default::default()
    };
    let fits = gait::fit_trackset(&set, &opts);
    let per_track = gait::median(
        &fits
            .iter()
            .filter_map(|f| Some(f.likelihood.as_ref()?.0.gamma? / gamma - 1.0))
            .collect::<Vec<_>>(),
    )
    .unwrap();
    let members: Vec<_> = (0..fits.len()).map(|i| (i, None)).collect();
    let g = gait::fit_group("test", "all", &members, &fits, set.dt, &opts);
    (per_track, g)
}

/// Issue 10 item 5 at one point: pooling 20 short tracks (100 rad each) into one
/// joint likelihood takes the gamma that is +18.9 % off as a median of per-track fits
/// to +8.3 %, within 10 %, and its 95 % interval covers the truth.
#[test]
fn pooling_short_tracks_recovers_gamma() {
    let (per_track, g) = untangling_100_rad(0.2, 0.0);
    let l = &g.likelihood.as_ref().expect("pooled fit").1;
    let err = l.gamma / 0.36 - 1.0;
    eprintln!("per-track median gamma {per_track:+.3}, pooled {err:+.3}");
    assert!(per_track > 0.15, "per-track {per_track}");
    assert!(err.abs() < 0.10, "pooled {err}");
    let (lo, hi) = l.gamma_ci.unwrap();
    assert!(lo < 0.36 && 0.36 < hi, "{lo} {hi}");
    assert_eq!(g.track_ids.len(), 20);
    assert!(g.excluded.is_empty());
    assert_eq!(g.verdict.status, gait::Status::Fitted);
    // One likelihood over all the tracks: as many increments as theirs together.
    assert!(l.n_increments > 20 * likelihood::MIN_INCREMENTS);
}

/// The whole floor of issue 10 item 5 as the issue states it, for one draw: pooled
/// gamma within 10 % in each of the four rows (D_R / alpha 0.2 and 0.4, with and
/// without 3 % localisation noise). Seed 1 gives +8.3, +12.3, +12.4, +14.0 %. This is
/// the draw's luck, not a bias: over 20 draws the same pooled fit's gamma errors have
/// means -2.9 to +2.1 % and standard deviations 8-12 %, and the Cramer-Rao bound of
/// the error-free heading at every frame is 6.5 % (D_R / alpha 0.2) and 8.8 % (0.4)
/// (`the_per_draw_floor_is_beyond_the_information_bound`), above the 5.8 % an unbiased
/// estimator needs to land within 10 % in 90 % of draws. Even the exact likelihood of
/// the true heading misses 10 % in 5 and 8 draws of 20 (BENCHMARKS.md, "pooled fits").
#[test]
#[ignore = "a per-draw floor beyond the Cramer-Rao bound at 20 x 100 rad (BENCHMARKS.md)"]
fn pooling_meets_the_floor_in_every_row() {
    for (dr, pn) in [(0.2, 0.0), (0.2, 0.03), (0.4, 0.0), (0.4, 0.03)] {
        let (_, g) = untangling_100_rad(dr, pn);
        let err = g.likelihood.as_ref().unwrap().1.gamma / 0.36 - 1.0;
        assert!(err.abs() < 0.10, "D_R/alpha {dr}, noise {pn}: pooled {err}");
    }
}

/// Why the per-draw floor of issue 10 item 5 is out of reach: the Fisher information
/// about (ln alpha, ln lambda, ln D_R) in the heading itself, sampled at every frame
/// without error (more than the positions hold), is the mean over draws of the
/// heading HMM's observed information at the truth (at one switch a frame at most,
/// the exact likelihood). Its inverse bounds sd(ln gamma) of any unbiased estimator
/// from 20 tracks of 100 rad at 6.5 % (D_R / alpha 0.2) and 8.8 % (0.4) over 20
/// draws; 90 % of draws within 10 % needs 5.8 % (ln 1.1 / 1.645). Independent checks:
/// the bound on ln lambda lies above 1 / sqrt(switches), what an observer of every
/// switch attains, and the same bound from every 8th frame is wider, not narrower.
#[test]
fn the_per_draw_floor_is_beyond_the_information_bound() {
    let (alpha, gamma, fps) = (30.0, 0.36, 1067.0);
    let lambda = alpha / (TAU * gamma);
    let needed = 1.1f64.ln() / 1.645;
    let mut last = 0.0;
    for (dr, lo, hi) in [(0.2, 0.060, 0.072), (0.4, 0.080, 0.098)] {
        let p = synth::SynthParams {
            alpha,
            lambda,
            speed: 100.0,
            rot_noise: dr * alpha,
            trans_noise: 0.0,
            pos_noise: 0.0,
            fps,
            duration: 100.0 / alpha,
        };
        let seeds = 4;
        let mut bound = [0.0f64; 2];
        let mut switches = 0usize;
        for (slot, m) in [1usize, 8].into_iter().enumerate() {
            let mut info = [[0.0f64; 3]; 3];
            for seed in 1..=seeds {
                let sim = synth::simulate_tracks(&p, 20, seed);
                if m == 1 {
                    switches += sim.iter().map(|t| t.n_switches).sum::<usize>();
                }
                let chains: Vec<Vec<f64>> = sim
                    .iter()
                    .map(|t| {
                        let th: Vec<f64> = t.theta.iter().step_by(m).copied().collect();
                        th.windows(2).map(|w| w[1] - w[0]).collect()
                    })
                    .collect();
                let delta = m as f64 / fps;
                let i = likelihood::heading_increment_information(
                    &chains,
                    delta,
                    alpha,
                    lambda,
                    2.0 * p.rot_noise * delta,
                );
                for r in 0..3 {
                    for c in 0..3 {
                        info[r][c] += i[r][c] / seeds as f64;
                    }
                }
            }
            let cov = nalgebra::Matrix3::from_fn(|r, c| info[r][c])
                .try_inverse()
                .unwrap();
            let sd_gamma = (cov[(0, 0)] + cov[(1, 1)] - 2.0 * cov[(0, 1)]).sqrt();
            let oracle = 1.0 / (switches as f64 / seeds as f64).sqrt();
            eprintln!(
                "D_R/alpha {dr}, every {m} frames: sd ln gamma >= {sd_gamma:.4}, ln lambda >= {:.4} (oracle {oracle:.4})",
                cov[(1, 1)].sqrt()
            );
            assert!(cov[(1, 1)].sqrt() > 1.5 * oracle, "{dr}: {cov}");
            bound[slot] = sd_gamma;
        }
        assert!(bound[1] > bound[0], "{dr}: {bound:?}");
        assert!(lo < bound[0] && bound[0] < hi, "{dr}: {bound:?}");
        assert!(bound[0] > needed && bound[0] > last);
        last = bound[0];
    }
}

/// The floor's four rows (untangling, gamma 0.36, D_R / alpha 0.2 and 0.4, with and
/// without 3 % localisation noise) over eight draws of 20 tracks of 100 rad, pooled by
/// `likelihood::fit_pooled`: the mean of ln(gamma / truth) is within 10 % in every row
/// (an estimator bias of 10 % would fail it; the draws' scatter of 8-12 % is divided by
/// the square root of 8), and the 95 % intervals of gamma and v cover the truth in at
/// least 85 % (but not all) of the 32 fits. Each draw recovers the localisation noise
/// within 25 % (the chord regression alone gave sigma = 0) and D_R within 15 %.
#[test]
fn pooled_fit_is_unbiased_and_covers_over_draws() {
    let (alpha, gamma, fps, speed) = (30.0, 0.36, 1067.0, 100.0);
    let (mut covered_gamma, mut covered_v, mut fits) = (0, 0, 0);
    for (dr, pn) in [(0.2, 0.0), (0.2, 0.03), (0.4, 0.0), (0.4, 0.03)] {
        let p = synth::SynthParams {
            alpha,
            lambda: alpha / (TAU * gamma),
            speed,
            rot_noise: dr * alpha,
            trans_noise: 0.0,
            pos_noise: pn * speed / fps,
            fps,
            duration: 100.0 / alpha,
        };
        let mut mean_err = 0.0;
        for seed in 1..=8 {
            let per: Vec<Vec<Segment>> = synth::simulate_tracks(&p, 20, seed)
                .into_iter()
                .map(|t| {
                    vec![Segment {
                        start_frame: 0,
                        x: t.x,
                        y: t.y,
                    }]
                })
                .collect();
            let refs: Vec<&[Segment]> = per.iter().map(|v| v.as_slice()).collect();
            let l = likelihood::fit_pooled(&refs, 1.0 / fps, &Default::default()).unwrap();
            mean_err += (l.gamma / gamma).ln() / 8.0;
            let (lo, hi) = l.gamma_ci.unwrap();
            covered_gamma += usize::from(lo <= gamma && gamma <= hi);
            let (lo, hi) = l.speed_ci.unwrap();
            covered_v += usize::from(lo <= speed && speed <= hi);
            fits += 1;
            let d = l.rot_noise.unwrap() / (dr * alpha) - 1.0;
            assert!(d.abs() < 0.15, "D_R {dr} seed {seed}: {d:+.3}");
            if pn > 0.0 {
                let s = l.pos_noise / (pn * speed / fps) - 1.0;
                assert!(s.abs() < 0.25, "sigma, D_R {dr} seed {seed}: {s:+.3}");
            }
        }
        eprintln!("D_R/alpha {dr}, noise {pn}: mean ln(gamma / truth) {mean_err:+.3}");
        assert!(mean_err.abs() < 0.10, "D_R {dr} noise {pn}: {mean_err:+.3}");
    }
    eprintln!("covered: gamma {covered_gamma}, v {covered_v} of {fits}");
    assert!(
        covered_gamma * 100 >= 85 * fits,
        "gamma {covered_gamma} of {fits}"
    );
    assert!(covered_v * 100 >= 85 * fits, "v {covered_v} of {fits}");
    assert!(
        covered_v < fits,
        "v's interval covers every time: too wide?"
    );
}

#[cfg(feature = "cli")]
/// `fit-gait --group-by COLUMN`: one pooled fit a group beside the per-track fits, in
/// gait.json (`groups`), gait.csv (`pooled` rows and a `group` column) and the
/// phase-diagram overlay; a track in two groups and an unknown column are errors that
/// name the line or list the columns.
#[test]
fn fit_gait_pools_tracks_by_column() {
    let dir = common::scratch("fit-gait-groups");
    let exe = env!("CARGO_BIN_EXE_tanglekit");
    let fps = 30.0;
    let mut s = String::from("track,t,x,y,worm\n");
    for (w, gamma, seed) in [("A", 0.68, 1u64), ("B", 0.36, 2)] {
        let p = synth::SynthParams {
            alpha: 0.8,
            lambda: 0.8 / (TAU * gamma),
            speed: 1.0,
            rot_noise: 0.08,
            trans_noise: 0.0,
            pos_noise: 0.003,
            fps,
            duration: 60.0,
        };
        for (k, tr) in synth::simulate_tracks(&p, 4, seed).iter().enumerate() {
            let id = if w == "A" { k } else { 10 + k };
            for f in 0..tr.x.len() {
                s.push_str(&format!(
                    "{id},{},{},{},{w}\n",
                    f as f64 / fps,
                    tr.x[f],
                    tr.y[f]
                ));
            }
        }
    }
    let file = dir.join("worms.csv");
    std::fs::write(&file, &s).unwrap();
    let run = |args: &[&str]| {
        std::process::Command::new(exe)
            .arg("fit-gait")
            .arg(&file)
            .args(["--method", "likelihood", "--ell", "1.5", "--out"])
            .arg(dir.join("o"))
            .args(args)
            .output()
            .unwrap()
    };
    let o = run(&["--group-by", "worm"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r = gait::report::read_gait_report(&dir.join("o").join("gait.json")).unwrap();
    assert_eq!(r.groups.len(), 2);
    for (g, gamma) in r.groups.iter().zip([0.68, 0.36]) {
        assert_eq!(g.by, "worm");
        assert_eq!(g.n_tracks, 4);
        assert_eq!(g.verdict.status, gait::Status::Fitted);
        let l = g.likelihood.as_ref().unwrap();
        let [lo, hi] = l.gamma_ci.unwrap();
        assert!(lo < gamma && gamma < hi, "{}: {lo} {hi}", g.group);
        assert!(l.estimate.loop_number.is_some());
    }
    assert_eq!(r.groups[0].track_ids, vec![0, 1, 2, 3]);
    assert_eq!(r.tracks[5].group.as_deref(), Some("B"));
    let csv = std::fs::read_to_string(dir.join("o").join("gait.csv")).unwrap();
    assert!(csv.lines().next().unwrap().ends_with(",warnings,group"));
    assert_eq!(csv.lines().filter(|l| l.starts_with(",pooled,")).count(), 2);
    let (overlays, _) =
        tanglekit::output::phase::read_gait_overlays(&dir.join("o").join("gait.json")).unwrap();
    assert!(overlays
        .iter()
        .any(|o| o.label == "A (pooled, 4 tracks)" && !o.small));

    let o = run(&["--group-by", "experiment"]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("no column 'experiment'") && e.contains("worm"),
        "{e}"
    );

    // Track 0 in two groups.
    let mut lines: Vec<String> = s.lines().map(String::from).collect();
    lines[2] = lines[2].replace(",A", ",B");
    std::fs::write(&file, lines.join("\n") + "\n").unwrap();
    let o = run(&["--group-by", "worm"]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("line 3") && e.contains("track 0"), "{e}");
}

#[cfg(feature = "cli")]
/// Several files: one group each with `--group-by file`, tracks tagged with their file.
#[test]
fn fit_gait_pools_tracks_by_file() {
    let dir = common::scratch("fit-gait-files");
    let exe = env!("CARGO_BIN_EXE_tanglekit");
    let mut files = Vec::new();
    for (name, lambda, seed) in [("a.csv", 0.19, "1"), ("b.csv", 0.35, "2")] {
        let f = dir.join(name);
        let st = std::process::Command::new(exe)
            .args(["synth-tracks", "--alpha", "0.8", "--lambda"])
            .arg(lambda.to_string())
            .args([
                "--speed",
                "1",
                "--rot-noise",
                "0.08",
                "--pos-noise",
                "0.003",
            ])
            .args([
                "--fps",
                "30",
                "--duration",
                "60",
                "--count",
                "3",
                "--seed",
                seed,
            ])
            .arg("--out")
            .arg(&f)
            .output()
            .unwrap();
        assert!(
            st.status.success(),
            "{}",
            String::from_utf8_lossy(&st.stderr)
        );
        files.push(f);
    }
    let o = std::process::Command::new(exe)
        .arg("fit-gait")
        .args(&files)
        .args(["--group-by", "file", "--out"])
        .arg(dir.join("o"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r = gait::report::read_gait_report(&dir.join("o").join("gait.json")).unwrap();
    assert_eq!(r.n_tracks_read, 6);
    assert_eq!(r.groups.len(), 2);
    assert_eq!(r.groups[1].files, vec![files[1].display().to_string()]);
    assert_eq!(
        r.tracks[4].file.as_deref(),
        Some(files[1].display().to_string().as_str())
    );
    let lam: Vec<f64> = r
        .groups
        .iter()
        .map(|g| g.likelihood.as_ref().unwrap().estimate.lambda.unwrap())
        .collect();
    assert!(lam[0] < lam[1], "{lam:?}");
}
