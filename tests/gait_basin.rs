//! The state-space fit's no-turning basin (issue 10 item 4: never a silent alpha near
//! 0). On one noise-floor track the chord start (alpha 3e-5, D_R 1.46, a speed that
//! fits only with that wander) scored higher than every turning point of the coarse
//! start grid, and Newton ended at alpha 2e-5 rad/s for a true 2 with D_R 0.44 for
//! 0.2, reported without a word (BENCHMARKS.md, "Missing intervals"). A fit that turns
//! less than a loop (or less a frame than the grid's lowest start) is now restarted
//! from the grid's best turning point; the higher maximum is kept and the fit's note
//! says which.
use tanglekit::gait::likelihood::{fit_likelihood_checked, LikelihoodModel, LikelihoodOptions};
use tanglekit::gait::synth::{simulate_track, SynthParams};
use tanglekit::gait::tracks::{Segment, Track};
use tanglekit::gait::{self, FitOptions, Methods, Status};

const DT: f64 = 1.0 / 30.0;

/// Track `k` of `gait_noise_floor`'s draw (`simulate_tracks(&p, 12, seed)[k]`) at
/// gait `gamma` and noise `frac` of a frame's step, with rotational noise `rot`.
fn floor_track(seed: u64, gamma: f64, frac: f64, k: u64, alpha: f64, rot: f64) -> Vec<Segment> {
    let p = SynthParams {
        alpha,
        lambda: tanglekit::numbers::switching_rate(alpha.max(1e-9), gamma),
        speed: 1.0,
        rot_noise: rot,
        trans_noise: 0.0,
        pos_noise: frac / 30.0,
        fps: 30.0,
        duration: 120.0,
    };
    let t = simulate_track(&p, seed, k);
    vec![Segment {
        start_frame: 0,
        x: t.x,
        y: t.y,
    }]
}

fn track(segments: Vec<Segment>) -> Track {
    Track {
        id: 1,
        n_spots: segments[0].x.len(),
        duration: (segments[0].x.len() - 1) as f64 * DT,
        segments,
        warnings: vec![],
        usable: true,
    }
}

fn likelihood_only() -> FitOptions {
    FitOptions {
        methods: Methods::parse("likelihood").unwrap(),
        ..Default::default()
    }
}

/// Seed 1, gamma 0.36, sigma = step / 5, track 11: out of the basin, alpha and D_R
/// where they belong, information intervals covering the truth, and the restart in
/// the note that gait.json (`model_note`) and gait.csv (warnings) carry.
#[test]
fn a_fit_stuck_without_turning_is_restarted_from_a_turning_start_and_says_so() {
    let segs = floor_track(1, 0.36, 0.2, 11, 2.0, 0.2);
    let f = fit_likelihood_checked(&segs, DT, &LikelihoodOptions::default()).unwrap();
    assert_eq!(f.model, LikelihoodModel::StateSpace);
    let note = f.model_note.clone().unwrap_or_default();
    assert!(note.contains("no-turning basin"), "{note}");
    // Measured: alpha 2.038, D_R 0.199, log-likelihood 179.4 above the stuck fit.
    assert!((f.alpha / 2.0 - 1.0).abs() < 0.1, "alpha {}", f.alpha);
    let rot = f.rot_noise.unwrap();
    assert!((rot / 0.2 - 1.0).abs() < 0.3, "D_R {rot}");
    let (lo, hi) = f.alpha_ci.expect("alpha interval");
    assert!(lo <= 2.0 && 2.0 <= hi, "alpha interval [{lo}, {hi}]");
    assert!(f.gamma_ci.is_some() && f.lambda_ci.is_some());
    let fit = gait::fit_track(&track(segs), DT, &likelihood_only());
    assert_eq!(
        fit.likelihood_verdict.as_ref().unwrap().status,
        Status::Fitted
    );
    assert!(
        fit.warnings.iter().any(|w| w.contains("no-turning basin")),
        "{:?}",
        fit.warnings
    );
}

/// A right fit (track 10 of the same draw) is not touched: no note.
#[test]
fn a_turning_fit_carries_no_basin_note() {
    let segs = floor_track(1, 0.36, 0.2, 10, 2.0, 0.2);
    let f = fit_likelihood_checked(&segs, DT, &LikelihoodOptions::default()).unwrap();
    assert_eq!(f.model, LikelihoodModel::StateSpace);
    assert_eq!(f.model_note, None);
    assert!((f.alpha / 2.0 - 1.0).abs() < 0.1, "alpha {}", f.alpha);
}

/// A head that does not turn (alpha 0, heading diffusing with D_R 0.2 rad^2/s,
/// sigma a fifth of a step): the turning restart ends higher, but only by switching
/// on 41 % of frames (rotational diffusion in another form), so the no-turning fit
/// stands with a note that says the turning start was tried, and the track's verdict
/// is a rejection for no turning.
#[test]
fn a_head_that_does_not_turn_keeps_its_no_turning_fit_with_the_reason() {
    let segs = floor_track(1, 0.36, 0.2, 0, 0.0, 0.2);
    let opts = LikelihoodOptions {
        model: LikelihoodModel::StateSpace,
        ..Default::default()
    };
    let f = fit_likelihood_checked(&segs, DT, &opts).unwrap();
    let note = f.model_note.clone().unwrap_or_default();
    eprintln!(
        "alpha {} lambda {} rot {:?} note {note} ci {:?}",
        f.alpha, f.lambda, f.rot_noise, f.alpha_ci
    );
    assert!(f.alpha * 120.0 < std::f64::consts::TAU, "alpha {}", f.alpha);
    assert!(note.contains("the no-turning fit stands"), "{note}");
    let fit = gait::fit_track(&track(segs), DT, &likelihood_only());
    let v = fit.likelihood_verdict.unwrap();
    assert_eq!(v.status, Status::ModelRejected, "{:?}", v.reason);
    assert_eq!(v.rejection, Some("no_turning"));
}
