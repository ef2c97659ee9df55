//! Gait fitting on tracks drawn from the model with known parameters, the cut-off
//! robustness of the paper's recipe, and the fit-gait / synth-tracks commands.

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

/// The floor issue 10 item 3 asks for. Not met yet: the chord-increment HMM loses alpha
/// (-63 % at gamma 0.68, -82 % at 0.36) when sigma is a third of a step (BENCHMARKS.md,
/// "localisation noise"); kept here so the gap is one `--ignored` run away.
#[test]
#[ignore = "issue 10 item 3 floor not met by the chord-increment HMM (see BENCHMARKS.md)"]
fn likelihood_meets_the_localisation_noise_floor() {
    for gamma in [0.68, 0.36] {
        let alpha = 2.0;
        let mut r = [vec![], vec![], vec![]];
        for tr in noisy_floor_tracks(gamma) {
            let f = likelihood::fit_likelihood(&[segment(&tr)], 1.0 / 30.0, &Default::default())
                .unwrap();
            r[0].push(f.alpha / alpha - 1.0);
            r[1].push(f.gamma / gamma - 1.0);
            r[2].push(f.speed - 1.0);
        }
        let m = |v: &Vec<f64>| gait::median(v).unwrap();
        assert!(m(&r[0]).abs() < 0.10, "gamma {gamma}: alpha {}", m(&r[0]));
        assert!(m(&r[1]).abs() < 0.15, "gamma {gamma}: gamma {}", m(&r[1]));
        assert!(m(&r[2]).abs() < 0.05, "gamma {gamma}: v {}", m(&r[2]));
    }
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
                || w.contains("too few increments"),
            "track {}: {w}",
            f.track_id
        );
        // The reason carries a number.
        assert!(w.chars().any(|c| c.is_ascii_digit()), "{w}");
    }
    assert!(fits[2].likelihood.is_some(), "{:?}", fits[2].warnings);
}
