//! Tracks without rotational noise under localisation noise: the state-space
//! likelihood resolves no D_R there and is refitted with the sign hypotheses pruned
//! (the plain filter's gamma was 3-5 times too high; BENCHMARKS.md, "Without
//! rotational noise"). Its alpha and v are then right, but its lambda is off-centre and
//! scatters twice as far as its variance says, so it reports no lambda or gamma
//! interval (BENCHMARKS.md, "No lambda or gamma interval at the D_R floor"); below 0.15
//! of a step `auto` keeps the chord fit and says why, and a state-space fit at the D_R
//! floor carries a caution.
use tanglekit::gait::kalman::IntervalMethod;
use tanglekit::gait::likelihood::{
    fit_likelihood_checked, fit_pooled, LikelihoodModel, LikelihoodOptions,
};
use tanglekit::gait::synth::{simulate_tracks, SynthParams};
use tanglekit::gait::tracks::Segment;

fn tracks(rot_noise: f64, frac: f64, count: usize) -> Vec<[Segment; 1]> {
    let (alpha, speed, fps) = (2.0, 1.0, 30.0);
    let p = SynthParams {
        alpha,
        lambda: tanglekit::numbers::switching_rate(alpha, 0.68),
        speed,
        rot_noise,
        trans_noise: 0.0,
        pos_noise: frac * speed / fps,
        fps,
        duration: 120.0,
    };
    draw(&p, count, 1)
}

/// `count` tracks of `p` from `seed`, each as one segment.
fn draw(p: &SynthParams, count: usize, seed: u64) -> Vec<[Segment; 1]> {
    simulate_tracks(p, count, seed)
        .into_iter()
        .map(|t| {
            [Segment {
                start_frame: 0,
                x: t.x,
                y: t.y,
            }]
        })
        .collect()
}

fn opts(model: LikelihoodModel) -> LikelihoodOptions {
    LikelihoodOptions {
        model,
        ..Default::default()
    }
}

#[test]
fn auto_keeps_the_chord_fit_where_no_rotational_diffusion_is_resolved() {
    let dt = 1.0 / 30.0;
    // sigma a tenth of a step: auto's noise rule picks the state-space likelihood.
    let trs = tracks(0.0, 0.1, 2);
    let mut gammas = Vec::new();
    for seg in &trs {
        let ss = fit_likelihood_checked(&seg[..], dt, &opts(LikelihoodModel::StateSpace)).unwrap();
        assert_eq!(ss.model, LikelihoodModel::StateSpace);
        // The pruned refit's D_R may leave the floor by a hair (3.5e-7 rad^2/s here).
        assert!(ss.rot_noise.unwrap_or(0.0) < 1e-5, "D_R {:?}", ss.rot_noise);
        let note = ss.model_note.as_deref().unwrap_or("");
        assert!(note.contains("D_R at its floor"), "{note}");
        let auto = fit_likelihood_checked(&seg[..], dt, &opts(LikelihoodModel::Auto)).unwrap();
        assert_eq!(auto.model, LikelihoodModel::Chords);
        let note = auto.model_note.as_deref().unwrap_or("");
        assert!(note.starts_with("auto:"), "{note}");
        gammas.push(auto.gamma / 0.68 - 1.0);
    }
    // The chord fit is within 10 % here (median of 12 tracks: +1.1 %, BENCHMARKS.md).
    assert!(
        gammas.iter().all(|g| g.abs() < 0.25),
        "gamma errors {gammas:?}"
    );
}

/// At a third of a step the chord fit's alpha collapses (-84 % over 12 tracks), so
/// `auto` reports the state-space fit, refitted with the sign hypotheses pruned: alpha
/// right and gamma no longer 3-5 times too high (the plain fit's +317 % median).
#[test]
fn at_heavy_noise_auto_reports_the_pruned_state_space_fit() {
    let dt = 1.0 / 30.0;
    let mut gammas = Vec::new();
    for seg in &tracks(0.0, 1.0 / 3.0, 3) {
        let auto = fit_likelihood_checked(&seg[..], dt, &opts(LikelihoodModel::Auto)).unwrap();
        assert_eq!(auto.model, LikelihoodModel::StateSpace);
        assert!((auto.alpha / 2.0 - 1.0).abs() < 0.1, "alpha {}", auto.alpha);
        let note = auto.model_note.as_deref().unwrap_or("");
        assert!(note.contains("D_R at its floor"), "{note}");
        assert!(note.contains("pruned"), "{note}");
        // No lambda or gamma interval, and the interval note says why; alpha's and
        // v's stay (they covered 34 and 35 of 36 at gamma 0.68).
        assert_eq!((auto.lambda_ci, auto.gamma_ci), (None, None));
        assert_eq!(auto.intervals.method, IntervalMethod::None);
        let why = auto.intervals.note.as_deref().unwrap_or("");
        assert!(why.contains("no lambda or gamma interval"), "{why}");
        let (lo, hi) = auto.alpha_ci.expect("alpha interval");
        assert!(lo < auto.alpha && auto.alpha < hi && hi / lo < 1.01);
        assert!(auto.speed_ci.is_some());
        gammas.push(auto.gamma / 0.68 - 1.0);
    }
    gammas.sort_by(f64::total_cmp);
    // Median of 12 tracks +3.0 %; one track's gamma scatters by about +-40 % here.
    assert!(gammas[1].abs() < 0.5, "gamma errors {gammas:?}");
    assert!(
        gammas.iter().all(|g| g.abs() < 0.8),
        "gamma errors {gammas:?}"
    );
}

#[test]
fn a_state_space_fit_with_rotational_noise_carries_no_caution() {
    let dt = 1.0 / 30.0;
    for seg in &tracks(0.2, 0.1, 2) {
        let auto = fit_likelihood_checked(&seg[..], dt, &opts(LikelihoodModel::Auto)).unwrap();
        assert_eq!(auto.model, LikelihoodModel::StateSpace);
        assert!(auto.rot_noise.is_some());
        assert_eq!(auto.model_note, None);
    }
}

/// `synth-tracks --alpha 2 --lambda 0.468 --speed 1 --pos-noise 0.0111 --fps 30
/// --duration 120 --count 3 --seed 5`, track 0: the pruned refit stops off its maximum
/// and its gamma profile came out as narrow as alpha's (log-width 0.0007, lambda's
/// 0.70), an interval that missed the truth by 50 %. The refit now gives no lambda or
/// gamma interval at all (its lambda intervals covered 21 of 36 such tracks), so
/// neither can contradict alpha's; alpha's own interval stays and is the narrow one.
#[test]
fn the_refit_at_the_floor_gives_no_lambda_or_gamma_interval() {
    let dt = 1.0 / 30.0;
    let p = SynthParams {
        alpha: 2.0,
        lambda: 0.468,
        speed: 1.0,
        rot_noise: 0.0,
        trans_noise: 0.0,
        pos_noise: 0.0111,
        fps: 30.0,
        duration: 120.0,
    };
    let seg = draw(&p, 1, 5).remove(0);
    let f = fit_likelihood_checked(&seg, dt, &opts(LikelihoodModel::StateSpace)).unwrap();
    assert!(f.model_note.as_deref().unwrap_or("").contains("pruned"));
    assert_eq!((f.lambda_ci, f.gamma_ci), (None, None));
    let note = f.intervals.note.as_deref().unwrap_or("");
    assert!(note.contains("no lambda or gamma interval"), "{note}");
    let (lo, hi) = f.alpha_ci.expect("alpha interval");
    assert!((hi / lo).ln() < 0.01, "alpha [{lo}, {hi}]");
}

/// The pooled fit takes the same decision as the per-track one where the pooled
/// state-space fit resolves no D_R (`likelihood::fit_pooled`'s own branch of the auto
/// rule): below 0.15 of a step `auto` keeps the pooled chord fit and says why; an
/// explicit state-space pool is the refit with the sign hypotheses pruned, alpha right.
#[test]
fn a_pool_without_rotational_noise_takes_the_per_track_decision() {
    let dt = 1.0 / 30.0;
    let p = SynthParams {
        alpha: 2.0,
        lambda: tanglekit::numbers::switching_rate(2.0, 0.68),
        speed: 1.0,
        rot_noise: 0.0,
        trans_noise: 0.0,
        pos_noise: 0.1 / 30.0,
        fps: 30.0,
        duration: 60.0,
    };
    let segs = draw(&p, 2, 2);
    let refs: Vec<&[Segment]> = segs.iter().map(|s| &s[..]).collect();
    let auto = fit_pooled(&refs, dt, &opts(LikelihoodModel::Auto)).unwrap();
    assert_eq!(auto.model, LikelihoodModel::Chords);
    let note = auto.model_note.as_deref().unwrap_or("");
    assert!(note.starts_with("auto:"), "{note}");
    let ss = fit_pooled(&refs, dt, &opts(LikelihoodModel::StateSpace)).unwrap();
    assert_eq!(ss.model, LikelihoodModel::StateSpace);
    let note = ss.model_note.as_deref().unwrap_or("");
    assert!(note.contains("pruned"), "{note}");
    assert!((ss.alpha / 2.0 - 1.0).abs() < 0.05, "alpha {}", ss.alpha);
    assert!((ss.speed - 1.0).abs() < 0.01, "v {}", ss.speed);
}
