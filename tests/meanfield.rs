//! Mean-field tangling model against the paper's closed form and reference gaits.

mod common;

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
            let mc = rotation_index_sq_windows(
                gamma,
                noise,
                &times,
                10_000,
                (32, 2.5),
                DEFAULT_STEP,
                17,
            );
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

/// A tangle of straight vertical worms on a square grid of spacing 1.5, cut at a
/// plane, is the unit square lattice after rescaling by the mean nearest-neighbour
/// distance: every path then has exactly the lattice's contact windings.
#[test]
fn tangle_cross_section_reproduces_the_lattice() {
    use tanglekit::meanfield::obstacles::{section_obstacles, Spacing};
    use tanglekit::meanfield::path_contacts;
    use tanglekit::{Tangle, Worm, P3};
    let mut worms = Vec::new();
    for i in -30..=30 {
        for j in -30..=30 {
            let (x, y) = (1.5 * i as f64, 1.5 * j as f64);
            // Slightly tilted so the crossing is interpolated, not a vertex.
            worms.push(Worm::new(
                worms.len(),
                // (The point at z = 1 lies on the line; a worm needs three points.)
                vec![
                    P3::new(x - 0.2, y + 0.1, 0.0),
                    P3::new(x - 0.1, y + 0.05, 1.0),
                    P3::new(x + 0.2, y - 0.1, 4.0),
                ],
            ));
        }
    }
    let tangle = Tangle::new(worms, Some(0.3), "mm").unwrap();
    let path = std::path::Path::new("synthetic");
    let (ps, l) = section_obstacles(&tangle, path, 2.0, Spacing::MeanNearest).unwrap();
    assert!((l - 1.5).abs() < 1e-12, "spacing {l}");
    assert_eq!(ps.points().len(), 61 * 61);
    let amorphous = Obstacles::Points(ps);
    let lattice = Obstacles::Lattice(Lattice::Square);
    let s = Settings::paper(1.0, 1.5);
    let mut rng = tanglekit::util::rng_for(3, 0);
    let mut scored = 0;
    for _ in 0..50 {
        let t = tanglekit::meanfield::trajectory(&s, &lattice, &mut rng);
        let mut a = path_contacts(&t.path, &amorphous, s.contact);
        let mut b = path_contacts(&t.path, &lattice, s.contact);
        let key = |c: &tanglekit::meanfield::ContactWinding| {
            (c.position[0] * 1e6) as i64 * 100_000 + (c.position[1] * 1e6) as i64
        };
        a.sort_by_key(key);
        b.sort_by_key(key);
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(&b) {
            assert!((x.position[0] - y.position[0]).abs() < 1e-9);
            assert!((x.winding - y.winding).abs() < 1e-9);
        }
        scored += t.score;
    }
    assert!(scored > 0);
    // The explicit spacing option gives the same set.
    let (ps2, l2) = section_obstacles(&tangle, path, 2.0, Spacing::Fixed(1.5)).unwrap();
    assert_eq!(l2, 1.5);
    assert_eq!(ps2.points().len(), 61 * 61);
}

/// The authors' tangled cluster: the section has one point per centreline segment
/// crossing the plane (counted independently here), and T over it is finite.
#[test]
fn reference_tangle_section() {
    needs_reference!("reference_tangle_section");
    use tanglekit::meanfield::obstacles::{plane_section, section_obstacles, Spacing};
    let file = common::reference("21_worms_tangled_IC.mat");
    let tangle = tanglekit::io::load_tangle(&file, &Default::default()).unwrap();
    let z = 5.0;
    let mut want = 0;
    for w in tangle.worms() {
        for k in 1..w.points.len() {
            let (a, b) = (w.points[k - 1].z, w.points[k].z);
            if a.min(b) < z && a.max(b) >= z {
                want += 1;
            }
        }
    }
    assert_eq!(plane_section(&tangle, z).len(), want);
    let (ps, l) = section_obstacles(&tangle, &file, z, Spacing::MeanNearest).unwrap();
    assert!(l > 0.3 && l < 3.0, "spacing {l}");
    let e = tangling_index_parallel(&Settings::paper(1.9, 2.6), &Obstacles::Points(ps), 200, 1);
    assert!(e.mean.is_finite() && e.stderr.is_finite() && e.mean >= 0.0);
    // A plane outside the tangle is refused with the tangle's z range in the message.
    let err = section_obstacles(&tangle, &file, 500.0, Spacing::MeanNearest).unwrap_err();
    assert!(err.to_string().contains("z between"), "{err}");
}
