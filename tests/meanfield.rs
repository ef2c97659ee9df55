//! Mean-field tangling model against the paper's closed form and reference gaits.

use tanglekit::meanfield::{
    rotation_index_sq, rotation_index_sq_mc, rotation_index_sq_windows, tangling_index_parallel,
    Lattice, Obstacles, Settings, DEFAULT_STEP,
};

/// Supplement eq. "rotation_index": the SDE integrator's E[I_R^2] from 10 000 runs is
/// within 2 % of the closed form for gamma in {0.1, 0.5, 2} and D_R/alpha in {0, 0.4},
/// at t = 1, 5 and 25 turns (25 = the run time of L/l = 25 at R = 1).
///
/// A single window per run has a standard error of up to 1.4 % at 10 000 runs (E[I_R^2]
/// of a near-Gaussian angle has relative spread sqrt 2), which would make a 2 % band
/// only 1.5 standard errors wide; each run is therefore averaged over 32 windows
/// (stationary increments, see `rotation_index_sq_windows`), and the test also
/// requires the band to be at least 3 standard errors wide so it cannot pass by luck.
#[test]
fn rotation_index_matches_closed_form() {
    let times = [1.0, 5.0, 25.0];
    for &gamma in &[0.1, 0.5, 2.0] {
        for &noise in &[0.0, 0.4] {
            let mc =
                rotation_index_sq_windows(gamma, noise, &times, 10_000, 32, 2.5, DEFAULT_STEP, 17);
            for (&t, &(m, se)) in times.iter().zip(&mc) {
                let exact = rotation_index_sq(gamma, noise, t);
                let rel = (m - exact) / exact;
                eprintln!(
                    "gamma {gamma} D {noise} t {t}: mc {m:.5} +- {se:.5} exact {exact:.5} rel {rel:+.4}"
                );
                assert!(
                    rel.abs() < 0.02,
                    "gamma {gamma} D {noise} t {t}: {m} vs {exact}"
                );
                assert!(
                    3.0 * se < 0.02 * exact,
                    "standard error {se} too large to test 2 %"
                );
                assert!(
                    (m - exact).abs() < 4.0 * se,
                    "gamma {gamma} D {noise} t {t}: {m} +- {se} vs {exact}"
                );
            }
        }
    }
    // The plain estimator (one window per run) agrees within its own error.
    let plain = rotation_index_sq_mc(0.5, 0.4, &times, 10_000, DEFAULT_STEP, 18);
    for (&t, &(m, se)) in times.iter().zip(&plain) {
        let exact = rotation_index_sq(0.5, 0.4, t);
        assert!(
            (m - exact).abs() < 4.0 * se,
            "t {t}: {m} +- {se} vs {exact}"
        );
    }
}

/// The six simulation gait points of the reference README land on the side of T* = 2
/// that their 3D simulations ended on (paper settings, square lattice).
#[test]
fn reference_gaits_fall_on_the_right_side_of_t_star() {
    // (label, gamma, R, tangled?, independent Monte Carlo T)
    let gaits = [
        ("purple triangle", 1.91, 2.62, true, 2.9),
        ("green triangle", 0.21, 1.42, false, 1.6),
        ("purple square", 1.91, 3.46, true, 2.6),
        ("green square", 0.12, 3.66, false, 0.8),
        ("purple diamond", 1.99, 1.09, true, 2.9),
        ("green diamond", 0.20, 1.09, false, 1.8),
    ];
    let obs = Obstacles::Lattice(Lattice::Square);
    for (k, (label, g, r, tangled, reference)) in gaits.iter().enumerate() {
        let s = Settings::paper(*g, *r);
        let e = tangling_index_parallel(&s, &obs, 4000, 100 + k as u64);
        eprintln!(
            "{label}: T = {:.3} +- {:.3} (reference {reference})",
            e.mean, e.stderr
        );
        let z = (e.mean - 2.0) / e.stderr;
        if *tangled {
            assert!(z > 3.0, "{label}: T = {} +- {}", e.mean, e.stderr);
        } else {
            assert!(z < -3.0, "{label}: T = {} +- {}", e.mean, e.stderr);
        }
    }
}
