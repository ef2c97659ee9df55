//! Contact link statistics of the authors' tangles against the reference README figures.
mod common;

use tanglekit::topology::{self, PairTableOptions};
use tanglekit::Tangle;

fn load(name: &str) -> Tangle {
    common::reference_tangle(name, 0.3)
}

fn round2(x: f64) -> f64 {
    (x * 100.0).round() / 100.0
}

#[test]
fn tangled_21_worms_match_the_reference_at_both_radii() {
    needs_reference!("tangled_21_worms_match_the_reference_at_both_radii");
    let t = load("21_worms_tangled_IC.mat");
    let h = t.worm_radius().unwrap();
    let r_eff = topology::DEFAULT_CONTACT_FACTOR * h;
    for all_pairs in [false, true] {
        let table = topology::pair_table(
            &t,
            r_eff,
            PairTableOptions {
                all_pairs,
                progress: false,
            },
        )
        .unwrap();
        let at_heff = topology::contact_summary(&table, r_eff).unwrap();
        let at_h = topology::contact_summary(&table, h).unwrap();
        eprintln!(
            "all_pairs={all_pairs}: r={r_eff}: Tc={} d={}; r={h}: Tc={} d={}",
            at_heff.total_contact_link_per_worm,
            at_heff.mean_degree,
            at_h.total_contact_link_per_worm,
            at_h.mean_degree
        );
        assert_eq!(round2(at_heff.total_contact_link_per_worm), 5.81);
        assert_eq!(round2(at_heff.mean_degree), 5.14);
        assert_eq!(round2(at_h.total_contact_link_per_worm), 0.58);
        assert_eq!(round2(at_h.mean_degree), 0.57);
        // Consistency of the summary's parts with its totals.
        let n = t.n_worms() as f64;
        let row_mean: f64 = at_heff.contact_link_per_worm.iter().sum::<f64>() / n;
        assert!((row_mean - at_heff.total_contact_link_per_worm).abs() < 1e-12);
        let deg_mean = at_heff.degree.iter().sum::<usize>() as f64 / n;
        assert_eq!(deg_mean, at_heff.mean_degree);
        assert_eq!(at_heff.edges.len() as f64 * 2.0 / n, at_heff.mean_degree);
        assert!(at_heff.edges.iter().all(|e| e.2 >= 0.5 && e.0 < e.1));
        assert!(at_heff.pair_contact_links.iter().all(|&c| c > 0.0));
    }
}

#[test]
fn loose_8_worms_have_no_contact_link() {
    needs_reference!("loose_8_worms_have_no_contact_link");
    let t = load("8_worms.mat");
    let table = topology::pair_table(&t, 0.375, PairTableOptions::default()).unwrap();
    let s = topology::contact_summary(&table, 0.375).unwrap();
    assert_eq!(round2(s.total_contact_link_per_worm), 0.0);
    assert_eq!(s.mean_degree, 0.0);
}

#[test]
fn contact_link_grows_with_the_tube_radius() {
    needs_reference!("contact_link_grows_with_the_tube_radius");
    // Contacts only appear as r grows, so T_c(r) and <d>(r) are non-decreasing (Fig. 2F).
    let t = load("21_worms_tangled_IC.mat");
    let table = topology::pair_table(&t, 0.45, PairTableOptions::default()).unwrap();
    let radii = topology::radius_range(0.25, 0.45, 41);
    let sweep = topology::radius_sweep(&table, &radii).unwrap();
    for w in sweep.windows(2) {
        assert!(w[1].total_contact_link_per_worm >= w[0].total_contact_link_per_worm);
        assert!(w[1].mean_degree >= w[0].mean_degree);
    }
    assert!(sweep[0].total_contact_link_per_worm < 0.1);
    assert!(sweep[40].total_contact_link_per_worm > 5.81);
    // The sweep agrees with single summaries.
    for p in &sweep {
        let s = topology::contact_summary(&table, p.contact_radius).unwrap();
        assert_eq!(s.total_contact_link_per_worm, p.total_contact_link_per_worm);
        assert_eq!(s.mean_degree, p.mean_degree);
    }
}
