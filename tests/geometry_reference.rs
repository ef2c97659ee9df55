//! Geometry of the authors' reference tangles (`../shared/reference`, h = 0.3).

mod common;

use tanglekit::geometry::correlation::{
    decorrelation_distance, spatial_correlations_brute_force, CorrelationOptions,
};
use tanglekit::geometry::fields::tangle_fields;
use tanglekit::geometry::spacing::{tangle_spacing, tangle_spacing_brute_force};
use tanglekit::Tangle;

const H: f64 = 0.3;

fn load(name: &str) -> Tangle {
    common::reference_tangle(name, H)
}

#[test]
fn tangle_spacing_of_the_reference_tangles_matches_all_segments() {
    needs_reference!("tangle_spacing_of_the_reference_tangles_matches_all_segments");
    for name in ["8_worms.mat", "30_worms.mat", "21_worms_tangled_IC.mat"] {
        let t = load(name);
        let s = tangle_spacing(&t).unwrap();
        assert_eq!(s, tangle_spacing_brute_force(&t).unwrap(), "{name}");
        assert_eq!(s.ends.len(), 2 * t.n_worms());
        // The exact segment distance never exceeds the distance to the nearest vertex
        // of another worm, and is positive (worms do not pass through each other's ends).
        for e in &s.ends {
            let w = &t.worms()[e.worm].points;
            let q = if e.end == tanglekit::geometry::spacing::End::First {
                w[0]
            } else {
                w[w.len() - 1]
            };
            let vertex_min = t
                .worms()
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != e.worm)
                .flat_map(|(_, o)| o.points.iter().map(move |p| (p - q).norm()))
                .fold(f64::INFINITY, f64::min);
            assert!(
                e.distance <= vertex_min && e.distance > 0.0,
                "{name}: {e:?}"
            );
        }
        let l = s.spacing / H;
        // Supplement: the authors' simulated tangles have l between 7h and 10h; the
        // loose starts sit there or a little below, the tangled cluster well below.
        match name {
            "21_worms_tangled_IC.mat" => assert!(l < 7.0, "{name}: l = {l} h"),
            _ => assert!((5.0..11.0).contains(&l), "{name}: l = {l} h"),
        }
    }
}

#[test]
fn loose_starts_are_planar_so_have_no_chirality() {
    needs_reference!("loose_starts_are_planar_so_have_no_chirality");
    for name in ["8_worms.mat", "30_worms.mat"] {
        let t = load(name);
        // Independent check of planarity: each worm's points lie in one plane z = const.
        let planar = t
            .worms()
            .iter()
            .all(|w| w.points.iter().all(|p| (p.z - w.points[0].z).abs() < 1e-9));
        let f = tangle_fields(&t, H, None).unwrap();
        let s = f.summary();
        if planar {
            assert_eq!(s.chirality_abs_mean, 0.0, "{name}");
            let c = f
                .correlations(&CorrelationOptions::for_worm_radius(H))
                .unwrap();
            assert!(
                c.chirality.iter().all(|b| b.correlation.is_none()),
                "{name}"
            );
        } else {
            assert!(s.chirality_abs_mean > 0.0, "{name}");
        }
    }
}

#[test]
fn tangled_cluster_is_achiral_and_decorrelates_within_a_few_radii() {
    needs_reference!("tangled_cluster_is_achiral_and_decorrelates_within_a_few_radii");
    let t = load("21_worms_tangled_IC.mat");
    let f = tangle_fields(&t, H, Some(H / 2.0)).unwrap();
    let s = f.summary();
    // Fig. 1G: tangles are achiral, left- and right-handed stretches balance.
    assert!(s.chirality_abs_mean > 0.0);
    assert!(s.chirality_balance.abs() < 0.05, "{s:?}");
    let opts = CorrelationOptions {
        bin_width: H / 2.0,
        max_distance: 10.0 * H,
        min_arc_separation: 0.0,
    };
    let c = f.correlations(&opts).unwrap();
    let slow =
        spatial_correlations_brute_force(&f.points, &[&f.strain, &f.chirality], &opts).unwrap();
    assert_eq!(c.strain, slow[0]);
    assert_eq!(c.chirality, slow[1]);
    for bins in [&c.strain, &c.chirality] {
        // Small distances are intra-worm and strongly correlated; inter-worm pairs only
        // start near contact (2h) and carry almost no correlation.
        assert!(bins[0].correlation.unwrap() > 0.8);
        assert_eq!(bins[0].inter_pairs, 0);
        for b in bins.iter().filter(|b| b.inter_pairs > 1000) {
            assert!(b.inter_correlation.unwrap().abs() < 0.15, "{b:?}");
        }
        // Paper (ultrasound tangles): rho ~ 0 beyond about 2.5 h. Here it falls below
        // 0.1 between 1.5 h and 4 h.
        let d = decorrelation_distance(bins, 0.1).unwrap() / H;
        assert!((1.5..4.0).contains(&d), "decorrelation at {d} h");
    }
}
