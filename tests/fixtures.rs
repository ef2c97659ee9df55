//! The bundled example is exactly what its documented command makes, and is valid.
use std::path::Path;
use tanglekit::generate::{check_no_overlap, random_tangle, GenerateParams};

#[test]
fn example_tangle_is_reproduced_by_its_command() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/example_tangle.json");
    let stored = tanglekit::io::json::read_tangle(&path).unwrap();
    // fixtures/README.md: --worms 16 --length 25 --worm-radius 0.25 --density 0.12
    // --persistence 5 --seed 2 (tolerance 0.05, units mm)
    let made = random_tangle(&GenerateParams {
        n_worms: 16,
        length: 25.0,
        worm_radius: 0.25,
        volume_fraction: 0.12,
        persistence_length: 5.0,
        seed: 2,
        ..Default::default()
    })
    .unwrap();
    // exact equality (JSON floats round-trip exactly); compare without printing 800 points
    assert_eq!(made.n_worms(), stored.n_worms());
    for (a, b) in made.worms().iter().zip(stored.worms()) {
        assert_eq!(a.id, b.id);
        assert!(
            a.points == b.points,
            "worm {} differs from the fixture",
            a.id
        );
    }
    assert_eq!(made.provenance, stored.provenance);
    assert_eq!(made.worm_radius(), stored.worm_radius());
    assert_eq!(stored.n_worms(), 16);
    assert_eq!(check_no_overlap(&stored, 0.475), None);
    assert!(std::fs::metadata(&path).unwrap().len() < 200_000);
}

#[test]
fn eight_worm_simulation_start_is_reproduced_by_its_command() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/eight_worms_sim.json");
    let stored = tanglekit::io::json::read_tangle(&path).unwrap();
    // fixtures/README.md: --worms 8 --length 24.6 --worm-radius 0.3 --density 0.005
    // --persistence 30 --seed 3 --units sim
    let made = random_tangle(&GenerateParams {
        n_worms: 8,
        length: 24.6,
        worm_radius: 0.3,
        volume_fraction: 0.005,
        persistence_length: 30.0,
        seed: 3,
        units: "sim".into(),
        ..Default::default()
    })
    .unwrap();
    assert_eq!(made.worms(), stored.worms());
    assert_eq!(made.provenance, stored.provenance);
    assert_eq!(*stored.units(), tanglekit::Units::Sim);
    assert_eq!(stored.worm_radius(), Some(0.3));
    // A loose start: no two worms within 2.5 h (contact at r = 1.25 h), so T_c = 0.
    for (i, a) in stored.worms().iter().enumerate() {
        for b in &stored.worms()[i + 1..] {
            let d = tanglekit::geometry::distance::min_distance(&a.points, &b.points);
            assert!(d >= 2.5 * 0.3, "worms {} and {} are {d} apart", a.id, b.id);
        }
    }
    assert!(stored.worms().iter().all(|w| w.points.len() == 42));
}
