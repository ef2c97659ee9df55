//! Binary masks (issue 9, item 1): tangles voxelized with every worm the same value,
//! reconstructed without labels, and matched to the truth.
//!
//! The matching rule, everywhere below: reconstructed and true worms are paired one
//! to one ([`reconstruct::metrics::match_worms`]: greedily by the larger of the two
//! RMS distances), and a true worm is *recovered* when its partner lies within 0.2 h
//! RMS in both directions (reconstruction to truth and truth to reconstruction) and
//! within 5 % of its length.
// Helpers and imports shared with the tests that run the binary (feature `cli`).
#![cfg_attr(not(feature = "cli"), allow(unused))]

mod common;

use std::process::Command;
use tanglekit::io::{load_tangle, LoadOptions};
use tanglekit::reconstruct::{self, metrics, synth, ReconstructOptions, VoxelizeOptions};
use tanglekit::topology::{self, PairTableOptions};
use tanglekit::{Tangle, Worm, P3};

const H: f64 = 0.3;

struct Outcome {
    recovered: usize,
    n_true: usize,
    n_found: usize,
    tc_true: f64,
    tc_rec: f64,
    diag: reconstruct::Diagnostics,
}

/// T_c at r = 1.25 h, with the true h.
fn tc(t: &Tangle) -> f64 {
    let mut t = t.clone();
    t.set_worm_radius(Some(H)).unwrap();
    let opts = PairTableOptions {
        all_pairs: true,
        progress: false,
    };
    let table = topology::pair_table(&t, 1.25 * H, opts).unwrap();
    topology::contact_summary(&table, 1.25 * H)
        .unwrap()
        .total_contact_link_per_worm
}

/// Voxelize as a binary mask (h/3 unless `vs` says otherwise), write it as .nii.gz,
/// read it back and reconstruct with the defaults (worm radius estimated, worm count
/// not given), then match by the rule above.
fn binary_round_trip(t: &Tangle, name: &str, noise: VoxelizeOptions) -> Outcome {
    let dir = common::scratch(name);
    let v = reconstruct::voxelize(
        t,
        &VoxelizeOptions {
            voxel_size: [H / 3.0; 3],
            binary: true,
            ..noise
        },
    )
    .unwrap();
    assert_eq!(v.counts.len(), 1, "a binary mask has one value");
    let path = dir.join("mask.nii.gz");
    v.write(&path).unwrap();
    let (rec, diag) =
        reconstruct::reconstruct_volume(&path, &ReconstructOptions::default()).unwrap();
    assert!(diag.binary_mask, "{name}: read as a binary mask");
    let rl: Vec<Vec<P3>> = rec.worms().iter().map(|w| w.points.clone()).collect();
    let tl: Vec<Vec<P3>> = t.worms().iter().map(|w| w.points.clone()).collect();
    let m = metrics::match_worms(&rl, &tl, H);
    let recovered = m
        .iter()
        .flatten()
        .filter(|x| x.recovered(0.2, 0.05))
        .count();
    // Every worm's report names its component, and the components add up.
    for d in &diag.labels {
        let c = d.component.expect("binary worms name their component");
        assert!(c < diag.components.len());
        let conf = d.confidence.expect("binary worms carry a confidence");
        assert!((0.0..=1.0).contains(&conf), "confidence {conf}");
        assert!(d.junctions.iter().all(|&j| j < diag.junctions.len()));
    }
    let per_component: usize = diag.components.iter().map(|c| c.n_worms).sum();
    assert_eq!(per_component, rec.n_worms());
    Outcome {
        recovered,
        n_true: t.n_worms(),
        n_found: rec.n_worms(),
        tc_true: tc(t),
        tc_rec: tc(&rec),
        diag,
    }
}

fn straight(a: P3, b: P3) -> Vec<P3> {
    (0..=60).map(|i| a + (b - a) * (i as f64 / 60.0)).collect()
}

#[test]
fn two_parallel_touching_worms_come_back_as_two() {
    // 2.1 h apart over 27 h: one blob whose cross-section is two touching discs.
    let t = Tangle::new(
        vec![
            Worm::new(0, straight(P3::zeros(), P3::new(30.0 * H, 0.0, 0.0))),
            Worm::new(
                1,
                straight(
                    P3::new(3.0 * H, 2.1 * H, 0.0),
                    P3::new(33.0 * H, 2.1 * H, 0.0),
                ),
            ),
        ],
        Some(H),
        "mm",
    )
    .unwrap();
    let o = binary_round_trip(&t, "parallel", VoxelizeOptions::default());
    assert_eq!(o.diag.components.len(), 1, "the two worms touch: one blob");
    assert_eq!(o.diag.components[0].n_worms, 2);
    assert_eq!((o.n_found, o.recovered), (2, 2));
}

#[test]
fn crossings_are_passed_straight_through() {
    // Three X junctions (90, 45 and 25 degrees), the upper worm 2.05 h above the lower.
    let mut worms = Vec::new();
    for (k, ang) in [90.0f64, 45.0, 25.0].iter().enumerate() {
        let o = P3::new(0.0, 0.0, 40.0 * H * k as f64);
        let d = P3::new(ang.to_radians().cos(), ang.to_radians().sin(), 0.0);
        let x = P3::new(15.0 * H, 0.0, 0.0);
        worms.push(Worm::new(2 * k, straight(o - x, o + x)));
        let o2 = o + P3::new(0.0, 0.0, 2.05 * H);
        worms.push(Worm::new(
            2 * k + 1,
            straight(o2 - d * 15.0 * H, o2 + d * 15.0 * H),
        ));
    }
    let t = Tangle::new(worms, Some(H), "mm").unwrap();
    let o = binary_round_trip(&t, "cross", VoxelizeOptions::default());
    assert_eq!(o.diag.components.len(), 3);
    assert!(o.diag.components.iter().all(|c| c.n_worms == 2));
    assert_eq!((o.n_found, o.recovered), (6, 6));
    assert!(
        (o.tc_rec - o.tc_true).abs() <= 0.1 * o.tc_true,
        "{} {}",
        o.tc_rec,
        o.tc_true
    );
}

#[test]
fn hairpin_coil_and_wound_pair_from_a_binary_mask() {
    let t = synth::hard_cases(H).unwrap();
    let o = binary_round_trip(&t, "hard", VoxelizeOptions::default());
    assert_eq!((o.n_found, o.recovered), (4, 4));
    assert!(
        (o.tc_rec - o.tc_true).abs() <= 0.1 * o.tc_true,
        "{} {}",
        o.tc_rec,
        o.tc_true
    );
}

#[test]
fn random_and_dense_tangles_from_binary_masks() {
    // Loose tangles (6 worms, 40 h) and dense ones (as many of 10 as fit in a box of
    // 14 h): every worm recovered. T_c at 1.25 h within 0.05 of the truth (these
    // tangles have T_c of 0 to 0.25, where a relative error means little; the
    // labelled fit of the same tangles is off by as much, dense12 by 0.033).
    let mut tangles = Vec::new();
    for seed in [1u64, 2, 3] {
        tangles.push((
            format!("random{seed}"),
            synth::random_tangle(seed, 6, 40.0 * H, H).unwrap(),
        ));
    }
    for seed in [11u64, 12, 13] {
        tangles.push((
            format!("dense{seed}"),
            synth::random_tangle_in(seed, 10, 40.0 * H, H, Some(14.0 * H)).unwrap(),
        ));
    }
    for (name, t) in &tangles {
        let o = binary_round_trip(t, name, VoxelizeOptions::default());
        assert_eq!(
            o.recovered, o.n_true,
            "{name}: {} of {} recovered",
            o.recovered, o.n_true
        );
        assert_eq!(o.n_found, o.n_true, "{name}");
        assert!(
            (o.tc_rec - o.tc_true).abs() <= 0.05,
            "{name}: T_c {} vs {}",
            o.tc_rec,
            o.tc_true
        );
    }
}

#[test]
fn reference_cluster_from_a_binary_mask() {
    needs_reference!("reference_cluster_from_a_binary_mask");
    let t = common::reference_tangle("21_worms_tangled_IC.mat", H);
    let o = binary_round_trip(&t, "ref21", VoxelizeOptions::default());
    assert_eq!(o.diag.components.len(), 1, "the 21 worms are one blob");
    assert_eq!((o.n_found, o.recovered), (21, 21));
    assert!(
        (o.tc_rec - o.tc_true).abs() <= 0.1 * o.tc_true,
        "{} {}",
        o.tc_rec,
        o.tc_true
    );
    // A noisy mask: 10 % of boundary voxels flipped, speckle at 1e-4 of the background.
    let noisy = VoxelizeOptions {
        roughness: 0.1,
        speckle: 1e-4,
        seed: 7,
        ..Default::default()
    };
    let o = binary_round_trip(&t, "ref21-noisy", noisy);
    assert!(o.recovered >= 19, "noisy: {} of 21 recovered", o.recovered);
    assert!(
        (o.tc_rec - o.tc_true).abs() <= 0.1 * o.tc_true,
        "{} {}",
        o.tc_rec,
        o.tc_true
    );
}

/// Holes in a binary mask (2 % of interior voxels cleared at random, so some
/// holes are clusters of several voxels): the cavities the mask encloses are filled
/// before tracing, so traces no longer break at them. Before, the 21-worm cluster
/// at h/3 lost worms to holes of two or more voxels (55/68 over the benchmark's
/// tangles); at least 90 % must come back, and the filled voxels are reported.
#[test]
fn holes_in_a_binary_mask_are_filled() {
    needs_reference!("holes_in_a_binary_mask_are_filled");
    let t = common::reference_tangle("21_worms_tangled_IC.mat", H);
    let holes = VoxelizeOptions {
        holes: 0.02,
        seed: 7,
        ..Default::default()
    };
    let o = binary_round_trip(&t, "ref21-holes", holes);
    assert!(
        o.recovered as f64 >= 0.9 * o.n_true as f64,
        "holes: {} of {} recovered",
        o.recovered,
        o.n_true
    );
    let filled: usize = o.diag.components.iter().map(|c| c.holes_filled).sum();
    // 2 % of the interior of 144 140 voxels is about 2 000.
    assert!(filled > 1000, "{filled} hole voxels filled");
    assert!(
        (o.tc_rec - o.tc_true).abs() <= 0.1 * o.tc_true,
        "{} {}",
        o.tc_rec,
        o.tc_true
    );
}

/// The bundled example (16 worms of length 25, h = 0.25) as a user first tries it:
/// `tanglekit voxelize fixtures/example_tangle.json --voxel-size 0.08333333 --binary`
/// then `tanglekit reconstruct` (the same writer and reader, called here as the
/// commands call them). One worm hooks at its tip beside another's tip, 2 h away:
/// the trace jumped on across the bend onto that worm, and one strand ran through
/// both (17 worms, 14 of 16 recovered). Matched by the rule above at the example's h.
#[test]
fn the_bundled_example_through_a_file_as_a_binary_mask() {
    let h = 0.25;
    let t = load_tangle(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/example_tangle.json"),
        &LoadOptions::default(),
    )
    .unwrap();
    assert_eq!(t.worm_radius(), Some(h));
    let v = reconstruct::voxelize(
        &t,
        &VoxelizeOptions {
            voxel_size: [0.08333333; 3],
            binary: true,
            ..Default::default()
        },
    )
    .unwrap();
    let path = common::scratch("example-binary").join("exb.nii.gz");
    v.write(&path).unwrap();
    let (rec, diag) =
        reconstruct::reconstruct_volume(&path, &ReconstructOptions::default()).unwrap();
    assert!(diag.binary_mask);
    let rl: Vec<Vec<P3>> = rec.worms().iter().map(|w| w.points.clone()).collect();
    let tl: Vec<Vec<P3>> = t.worms().iter().map(|w| w.points.clone()).collect();
    let m = metrics::match_worms(&rl, &tl, h);
    let recovered = m
        .iter()
        .flatten()
        .filter(|x| x.recovered(0.2, 0.05))
        .count();
    assert_eq!(rec.n_worms(), 16, "{:?}", diag.warnings);
    // 16 of 16 when measured (worst 0.163 h RMS, 2.5 % length); issue 9's floor is 85 %.
    assert!(recovered >= 15, "{recovered} of 16 recovered");
    // The failure's signature: no strand runs through two worms.
    for w in rec.worms() {
        let l: f64 = w.points.windows(2).map(|s| (s[1] - s[0]).norm()).sum();
        assert!(l < 1.2 * 25.0, "a worm {l} long: the true ones are 25");
    }
}

#[cfg(feature = "cli")]
#[test]
fn simulated_tangle_from_a_binary_mask() {
    needs_reference!("simulated_tangle_from_a_binary_mask");
    // `simulate` from 8_worms.mat, seed 3, to step 8400: the first frame past
    // T_c = 1.5 (1.67 at 1.25 h).
    let dir = common::scratch("sim8");
    let exe = env!("CARGO_BIN_EXE_tanglekit");
    let out = dir.join("sim");
    let o = Command::new(exe)
        .args(["simulate", "--from-tangle"])
        .arg(common::reference("8_worms.mat"))
        .args([
            "--seed",
            "3",
            "--steps",
            "8400",
            "--frames",
            "42",
            "--no-images",
            "--no-frame-files",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let t = load_tangle(
        &out.join("final.json"),
        &LoadOptions {
            worm_radius: Some(H),
            frame: None,
        },
    )
    .unwrap();
    let o = binary_round_trip(&t, "sim8", VoxelizeOptions::default());
    assert!(
        o.tc_true >= 1.5,
        "the frame is past T_c = 1.5: {}",
        o.tc_true
    );
    assert_eq!((o.n_found, o.recovered), (8, 8));
    assert!(
        (o.tc_rec - o.tc_true).abs() <= 0.1 * o.tc_true,
        "{} {}",
        o.tc_rec,
        o.tc_true
    );
}

#[cfg(feature = "cli")]
#[test]
fn commands_binary_voxelize_and_reconstruct() {
    let dir = common::scratch("binary-cli");
    let t = synth::hard_cases(H).unwrap();
    let tj = dir.join("hard.json");
    tanglekit::io::save_tangle(&t, &tj).unwrap();
    let exe = env!("CARGO_BIN_EXE_tanglekit");
    let vol = dir.join("mask.nii.gz");
    let o = Command::new(exe)
        .args([
            "voxelize",
            tj.to_str().unwrap(),
            "--voxel-size",
            "0.1",
            "--binary",
            "--out",
        ])
        .arg(&vol)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = dir.join("rec");
    let o = Command::new(exe)
        .args([
            "reconstruct",
            vol.to_str().unwrap(),
            "--no-analysis",
            "--worms",
            "5",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let diag = reconstruct::read_reconstruct_report(&out.join("reconstruct.json")).unwrap();
    assert!(diag.binary_mask);
    assert_eq!(diag.n_worms, 4);
    assert_eq!(diag.components.iter().map(|c| c.n_worms).sum::<usize>(), 4);
    assert!(
        diag.warnings
            .iter()
            .any(|w| w.contains("--worms 5") && w.contains("4 worms")),
        "{:?}",
        diag.warnings
    );
    let rec = load_tangle(&out.join("tangle.json"), &LoadOptions::default()).unwrap();
    assert_eq!(rec.n_worms(), 4);
    // The same volume with --binary on a labelled file: labels merged, same worms.
    let lab = dir.join("labels.nii.gz");
    let o = Command::new(exe)
        .args([
            "voxelize",
            tj.to_str().unwrap(),
            "--voxel-size",
            "0.1",
            "--out",
        ])
        .arg(&lab)
        .output()
        .unwrap();
    assert!(o.status.success());
    let out2 = dir.join("rec2");
    let o = Command::new(exe)
        .args([
            "reconstruct",
            lab.to_str().unwrap(),
            "--no-analysis",
            "--binary",
            "--out",
        ])
        .arg(&out2)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let d2 = reconstruct::read_reconstruct_report(&out2.join("reconstruct.json")).unwrap();
    assert!(d2.binary_mask && d2.n_worms == 4, "{:?}", d2.warnings);
    assert!(d2.warnings.iter().any(|w| w.contains("--binary")));
}
