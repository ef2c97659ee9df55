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
    for (a, b) in made.worms.iter().zip(&stored.worms) {
        assert_eq!(a.id, b.id);
        assert!(
            a.points == b.points,
            "worm {} differs from the fixture",
            a.id
        );
    }
    assert_eq!(made.provenance, stored.provenance);
    assert_eq!(made.worm_radius, stored.worm_radius);
    assert_eq!(stored.n_worms(), 16);
    assert_eq!(check_no_overlap(&stored, 0.475), None);
    assert!(std::fs::metadata(&path).unwrap().len() < 200_000);
}
