//! h_eff from the strain correlation does not depend on the point spacing: the same
//! worms as given (points 2h apart) and resampled at h/2 give h_eff within 0.2 h.

mod common;

use rand::Rng;
use tanglekit::analysis::{analyze, AnalyzeOptions};
use tanglekit::{Tangle, Worm, P3};

const H: f64 = 0.3;

/// h_eff / h of `t` analysed with the defaults, its points as given or resampled.
fn heff(t: &Tangle, resample: Option<f64>) -> Option<f64> {
    let a = analyze(
        t,
        &AnalyzeOptions {
            resample_spacing: resample,
            ..AnalyzeOptions::default()
        },
    )
    .unwrap();
    a.strain_decorrelation_distance.map(|d| d / 2.0 / H)
}

#[test]
fn heff_of_the_tangled_cluster_does_not_depend_on_the_point_spacing() {
    needs_reference!("heff_of_the_tangled_cluster_does_not_depend_on_the_point_spacing");
    let t = common::reference_tangle("21_worms_tangled_IC.mat", H);
    let given = heff(&t, None).expect("h_eff as given");
    let fine = heff(&t, Some(0.5 * H)).expect("h_eff resampled at h/2");
    // Measured: 1.67 h and 1.64 h (the first-crossing reading gave 1.16 h and 1.56 h).
    assert!(
        (given - fine).abs() < 0.2,
        "as given {given} h, at h/2 {fine} h"
    );
    for v in [given, fine] {
        assert!((1.4..1.9).contains(&v), "h_eff = {v} h");
    }
}

/// A worm of length `len` whose curvature and torsion vary smoothly along it (random
/// sinusoids of wavelengths 20h to 50h; strain kappa h from 0 to 0.3), integrated along the Frenet frame in steps of
/// h/50 and kept every `keep` steps.
fn smooth_worm(id: usize, rng: &mut impl Rng, len: f64, keep: usize) -> Worm {
    let ds = H / 50.0;
    let n = (len / ds).round() as usize;
    let modes: Vec<(f64, f64, f64)> = (0..3)
        .map(|_| {
            (
                std::f64::consts::TAU / (H * rng.gen_range(20.0..50.0)),
                rng.gen_range(0.0..std::f64::consts::TAU),
                rng.gen_range(0.3..0.5),
            )
        })
        .collect();
    let kappa = |s: f64| {
        0.1 / H
            * (1.5
                + modes
                    .iter()
                    .map(|m| m.2 * (m.0 * s + m.1).sin())
                    .sum::<f64>())
    };
    let tau = |s: f64| 0.1 / H * (modes[0].0 * s + modes[2].1).cos();
    let mut x = P3::new(
        rng.gen_range(0.0..20.0 * H),
        rng.gen_range(0.0..20.0 * H),
        rng.gen_range(0.0..20.0 * H),
    );
    let mut t = P3::new(
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
    )
    .normalize();
    let mut nrm = t.cross(&P3::new(0.3, -0.5, 0.8)).normalize();
    let mut pts = vec![x];
    for k in 0..n {
        let s = k as f64 * ds;
        let b = t.cross(&nrm);
        let (kp, tu) = (kappa(s), tau(s));
        x += t * ds;
        let t2 = (t + nrm * (kp * ds)).normalize();
        let n2 = nrm - t * (kp * ds) + b * (tu * ds);
        nrm = (n2 - t2 * n2.dot(&t2)).normalize();
        t = t2;
        if (k + 1) % keep == 0 {
            pts.push(x);
        }
    }
    Worm::new(id, pts)
}

#[test]
fn heff_of_smooth_synthetic_worms_does_not_depend_on_the_point_spacing() {
    let mut rng = tanglekit::util::rng_for(14, 6);
    // 24 worms of 80 h, points 2h apart as in the authors' files.
    let worms: Vec<Worm> = (0..24)
        .map(|i| smooth_worm(i, &mut rng, 80.0 * H, 100))
        .collect();
    let t = Tangle::new(worms, Some(H), "sim").unwrap();
    let given = heff(&t, None).expect("h_eff as given");
    let fine = heff(&t, Some(0.5 * H)).expect("h_eff resampled at h/2");
    assert!(
        (given - fine).abs() < 0.2,
        "as given {given} h, at h/2 {fine} h"
    );
    // Measured: 1.89 h and 1.91 h, for curvature varying on wavelengths of 20h to 50h.
    for v in [given, fine] {
        assert!((1.0..3.0).contains(&v), "h_eff = {v} h");
    }
}

#[test]
fn heff_is_not_estimated_when_the_field_decorrelates_within_the_point_spacing() {
    // A persistent random walk bends independently at every point: adjacent points'
    // strains are uncorrelated, so nothing above the threshold resolves the fall.
    let mut rng = tanglekit::util::rng_for(14, 7);
    let worms: Vec<Worm> = (0..20)
        .map(|i| {
            let mut x = P3::new(
                rng.gen_range(0.0..10.0),
                rng.gen_range(0.0..10.0),
                rng.gen_range(0.0..10.0),
            );
            let mut d = P3::new(1.0, 0.0, 0.0);
            let pts = (0..40)
                .map(|_| {
                    let q = x;
                    let kick = P3::new(
                        rng.gen_range(-0.6..0.6),
                        rng.gen_range(-0.6..0.6),
                        rng.gen_range(-0.6..0.6),
                    );
                    d = (d + kick).normalize();
                    x += d * (2.0 * H);
                    q
                })
                .collect();
            Worm::new(i, pts)
        })
        .collect();
    let t = Tangle::new(worms, Some(H), "sim").unwrap();
    let a = analyze(&t, &AnalyzeOptions::default()).unwrap();
    assert_eq!(a.strain_decorrelation_distance, None);
    let why = a.strain_fit.not_estimated.as_deref().unwrap();
    assert!(why.contains("not resolved"), "{why}");
    assert!(
        a.warnings
            .iter()
            .any(|w| w.contains("h_eff") && w.contains("not resolved")),
        "{:?}",
        a.warnings
    );
}
