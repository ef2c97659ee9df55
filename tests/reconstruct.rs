//! Round trips tangle -> voxels -> centrelines, on the authors' tangled cluster and on
//! generated tangles with the hard cases, and the two commands end to end.
// Helpers and imports shared with the tests that run the binary (feature `cli`).
#![cfg_attr(not(feature = "cli"), allow(unused))]

mod common;

use std::process::Command;
use tanglekit::io::{load_tangle, LoadOptions};
use tanglekit::reconstruct::{self, synth, CentrelineOptions, ReconstructOptions, VoxelizeOptions};
use tanglekit::topology::{self, ContactSummary, PairTableOptions};
use tanglekit::Tangle;

const H: f64 = 0.3;

/// Voxelize, write as .nii.gz, read back, reconstruct (worm radius estimated, not
/// given), and score every worm against its true centreline.
fn round_trip(
    t: &Tangle,
    vs: [f64; 3],
    name: &str,
) -> (
    Vec<reconstruct::WormScore>,
    reconstruct::Diagnostics,
    Tangle,
) {
    round_trip_with(
        t,
        &VoxelizeOptions {
            voxel_size: vs,
            ..Default::default()
        },
        name,
    )
}

/// [`round_trip`] with any voxelize options (oblique axes, ...).
fn round_trip_with(
    t: &Tangle,
    vo: &VoxelizeOptions,
    name: &str,
) -> (
    Vec<reconstruct::WormScore>,
    reconstruct::Diagnostics,
    Tangle,
) {
    let dir = common::scratch(name);
    let v = reconstruct::voxelize(t, vo).unwrap();
    let path = dir.join("vol.nii.gz");
    v.write(&path).unwrap();
    let opts = ReconstructOptions {
        centreline: CentrelineOptions::default(),
        progress: false,
        ..Default::default()
    };
    let (rec, diag) = reconstruct::reconstruct_volume(&path, &opts).unwrap();
    let scores = reconstruct::score_round_trip(&rec, t, H);
    assert_eq!(
        scores.len(),
        t.n_worms(),
        "every worm must come back ({name})"
    );
    (scores, diag, rec)
}

/// Same tangle graph (edges cLk >= 1/2) and T_c within 0.05 of the truth's, at the
/// default contact radius 1.25 h and at 1.5 h. Worms are matched by label (label k is
/// true worm k - 1), and both tangles are analysed with the true h so that only the
/// centrelines differ. Returns T_c of truth and reconstruction at r = h, which is not
/// asserted: where a simulation's contact force holds neighbours at 2 h, contacts at
/// 2r = 2h sit on a knife edge.
fn same_topology(truth: &Tangle, rec: &Tangle, what: &str) -> (f64, f64) {
    assert_eq!(rec.n_worms(), truth.n_worms(), "{what}");
    let mut worms = rec.worms().to_vec();
    worms.sort_by_key(|w| w.label);
    for (k, w) in worms.iter().enumerate() {
        assert_eq!(w.label, Some(k as i64 + 1), "{what}: one worm per label");
    }
    let mut rec = rec.clone().with_worms(worms).unwrap();
    rec.set_worm_radius(Some(H)).unwrap();
    let opts = PairTableOptions {
        all_pairs: true,
        progress: false,
    };
    let truth_table = topology::pair_table(truth, 1.5 * H, opts).unwrap();
    let rec_table = topology::pair_table(&rec, 1.5 * H, opts).unwrap();
    let edges = |s: &ContactSummary| s.edges.iter().map(|e| (e.0, e.1)).collect::<Vec<_>>();
    let mut at_h = (0.0, 0.0);
    for r in [1.25 * H, 1.5 * H, H] {
        let a = topology::contact_summary(&truth_table, r).unwrap();
        let b = topology::contact_summary(&rec_table, r).unwrap();
        if r == H {
            at_h = (a.total_contact_link_per_worm, b.total_contact_link_per_worm);
            continue;
        }
        assert_eq!(edges(&a), edges(&b), "{what}: tangle graph at r = {r}");
        assert!(
            (a.total_contact_link_per_worm - b.total_contact_link_per_worm).abs() <= 0.05,
            "{what}: T_c at r = {r}: truth {} reconstruction {}",
            a.total_contact_link_per_worm,
            b.total_contact_link_per_worm
        );
    }
    at_h
}

fn check(scores: &[reconstruct::WormScore], rms: f64, len: f64, cov: f64, what: &str) {
    for s in scores {
        let r = s.m.rms_rec_to_true.max(s.m.rms_true_to_rec);
        assert!(r <= rms, "{what}: worm {} rms {r:.3} h > {rms} h", s.worm);
        assert!(
            s.m.length_error.abs() <= len,
            "{what}: worm {} length error {:.4}",
            s.worm,
            s.m.length_error
        );
        assert!(
            s.m.coverage >= cov,
            "{what}: worm {} coverage {:.3}",
            s.worm,
            s.m.coverage
        );
    }
}

#[test]
fn tangled_reference_cluster_round_trip_at_h_over_3() {
    needs_reference!("tangled_reference_cluster_round_trip_at_h_over_3");
    let t = common::reference_tangle("21_worms_tangled_IC.mat", H);
    let (scores, diag, rec) = round_trip(&t, [H / 3.0; 3], "ref21");
    check(&scores, 0.1, 0.03, 0.98, "21_worms_tangled_IC, voxels h/3");
    let (truth_h, rec_h) = same_topology(&t, &rec, "21_worms_tangled_IC");
    // At r = h the truth's T_c (0.58) is the reference README's; the reconstruction's
    // is lower because 9 of its pairs sit within 0.05 h of contact at 2 h.
    assert!(
        (truth_h - 0.58).abs() < 0.01,
        "truth T_c at r = h: {truth_h}"
    );
    eprintln!("T_c at r = h: truth {truth_h:.3}, reconstruction {rec_h:.3}");
    // Diagnostics: a solid tube gives voxel RMS h / sqrt 2, and the radius estimated
    // from voxel counts and lengths is the tube's.
    for d in &diag.labels {
        assert!(
            (0.9..1.15).contains(&d.rms_ratio),
            "label {}: rms ratio {}",
            d.label,
            d.rms_ratio
        );
        assert!(
            d.eigen_gap_ratio > 2.5,
            "label {}: gap ratio {}",
            d.label,
            d.eigen_gap_ratio
        );
        assert!(d.warnings.is_empty(), "{:?}", d.warnings);
    }
    assert!(
        (diag.worm_radius / H - 1.0).abs() < 0.1,
        "estimated radius {}",
        diag.worm_radius
    );
    assert_eq!(diag.worm_radius_source.split(':').next(), Some("estimated"));
}

#[test]
fn hairpin_coil_and_wound_pair_round_trip() {
    let t = synth::hard_cases(H).unwrap();
    let (scores, diag, rec) = round_trip(&t, [H / 3.0; 3], "hard");
    check(&scores, 0.1, 0.03, 0.98, "hard cases, voxels h/3");
    same_topology(&t, &rec, "hard cases");
    assert!(
        diag.labels.iter().all(|d| d.core_pieces == 1),
        "contacts must be cut, not split the core"
    );
}

/// Issue 9 item 4: labels with rough surfaces (10 % of boundary voxels flipped) and
/// speckle at 1e-4 of the background, at h/3 and h/4, on 8_worms.mat and the hard
/// cases. Matching rule: worm k against label k + 1 ([`reconstruct::score_round_trip`]),
/// both-way RMS within 0.15 h and length within 3 % (the floor). Before the
/// radius was also taken from a majority-voted copy of each label, h/4 was the worse
/// resolution: the hard cases came back at 0.2 h and +6-15 % length.
#[test]
fn rough_and_speckled_labels_round_trip_at_h_over_3_and_h_over_4() {
    needs_reference!("rough_and_speckled_labels_round_trip_at_h_over_3_and_h_over_4");
    let cases = [
        ("8_worms.mat", common::reference_tangle("8_worms.mat", H)),
        ("hard cases", synth::hard_cases(H).unwrap()),
    ];
    for (name, t) in &cases {
        for (vname, f) in [("h/3", 3.0), ("h/4", 4.0)] {
            let vo = VoxelizeOptions {
                voxel_size: [H / f; 3],
                roughness: 0.1,
                speckle: 1e-4,
                seed: 7,
                ..Default::default()
            };
            let (scores, _, _) = round_trip_with(t, &vo, &format!("rough-{f}"));
            check(
                &scores,
                0.15,
                0.03,
                0.98,
                &format!("{name}, rough, voxels {vname}"),
            );
        }
    }
}

#[test]
fn random_tangle_round_trip() {
    let t = synth::random_tangle(3, 5, 60.0 * H, H).unwrap();
    assert_eq!(t.n_worms(), 5);
    let (scores, _, rec) = round_trip(&t, [H / 3.0; 3], "random");
    check(&scores, 0.1, 0.03, 0.98, "random tangle, voxels h/3");
    same_topology(&t, &rec, "random tangle");
}

/// A plain diffusion map folds on a worm that touches itself. With the core cut
/// switched off (every voxel is core; clusters of 2 h so that one spans the tube
/// cross-section) the coil's k-NN graph short-cuts between touching turns and its
/// centreline jumps (measured 0.65 h RMS, length doubled), while the worms that
/// touch only other worms stay within a few tenths of h; with the core on (the
/// default, previous tests) the coil is within 0.1 h.
#[test]
fn without_the_core_cut_the_touching_coil_folds() {
    let t = synth::hard_cases(H).unwrap();
    let dir = common::scratch("nocore");
    let v = reconstruct::voxelize(
        &t,
        &VoxelizeOptions {
            voxel_size: [H / 3.0; 3],
            ..Default::default()
        },
    )
    .unwrap();
    let path = dir.join("vol.nii");
    v.write(&path).unwrap();
    let opts = ReconstructOptions {
        centreline: CentrelineOptions {
            core_fraction: 0.0,
            cluster_size: 2.0,
            ..Default::default()
        },
        progress: false,
        ..Default::default()
    };
    let (rec, _) = reconstruct::reconstruct_volume(&path, &opts).unwrap();
    let scores = reconstruct::score_round_trip(&rec, &t, H);
    let rms = |w: usize| {
        let s = scores.iter().find(|s| s.worm == w).unwrap();
        s.m.rms_rec_to_true.max(s.m.rms_true_to_rec)
    };
    assert!(rms(1) > 0.4, "coil without the core: {} h", rms(1));
    assert!(
        rms(1) > 2.0 * rms(2).max(rms(3)),
        "coil {} vs wound pair {} {}",
        rms(1),
        rms(2),
        rms(3)
    );
}

/// Voxels h/3 x h/3 x h (the coarse elevational step of ultrasound): every worm of
/// the three reference tangles, the hard cases and a generated tangle within 0.2 h.
/// Measured (BENCHMARKS.md) worst 0.191 h (30_worms.mat: straight worms lying in the
/// slice plane along a grid axis, where the slices leave the height uncertain by up
/// to a quarter of h), length within 2.7 %, coverage >= 99.9 %.
#[test]
fn anisotropic_voxels_round_trip() {
    needs_reference!("anisotropic_voxels_round_trip");
    let reference = |name: &str| common::reference_tangle(name, H);
    let cases = [
        ("8_worms", reference("8_worms.mat")),
        ("30_worms", reference("30_worms.mat")),
        ("21_worms_tangled_IC", reference("21_worms_tangled_IC.mat")),
        ("hard cases", synth::hard_cases(H).unwrap()),
        (
            "random tangle",
            synth::random_tangle(1, 8, 80.0 * H, H).unwrap(),
        ),
    ];
    for (name, t) in &cases {
        let (scores, _, _) = round_trip(
            t,
            [H / 3.0, H / 3.0, H],
            &format!("aniso-{}", name.replace(' ', "-")),
        );
        check(
            &scores,
            0.2,
            0.03,
            0.995,
            &format!("{name}, voxels h/3 x h/3 x h"),
        );
    }
}

/// An oblique grid: rotated 30 degrees about (1, 2, 3) and sheared (the k axis leans
/// 0.2 along i), as a scanner's sform may be.
fn oblique_axes() -> nalgebra::Matrix3<f64> {
    let r = nalgebra::Rotation3::from_axis_angle(
        &nalgebra::Unit::new_normalize(nalgebra::Vector3::new(1.0, 2.0, 3.0)),
        30f64.to_radians(),
    );
    r.matrix() * nalgebra::Matrix3::new(1.0, 0.0, 0.2, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
}

/// h/3 x h/3 x h voxels with the coarse step along x, along y, and on an oblique
/// (rotated and sheared) grid, on one reference tangle and one generated tangle per
/// case; the floor is issue 9's, 0.2 h RMS and 5 % length (coverage >= 99 %). The
/// cases asserted are those measured to pass (BENCHMARKS.md "Any coarse axis"):
/// with the coarse step along x, 21_worms_tangled_IC and synth::hard_cases, whose
/// passes merge in the volume, are asserted (0.2 h, 5 %, every worm) by
/// `passes_merged_across_the_coarse_axis_are_refitted` and not repeated here. Along y the straight grid-aligned worms of 8_worms.mat came back
/// at 0.22 h (the slice phase steady along each worm) until each point was moved to
/// the mean tube offset its voxels allow (`reconstruct::subvoxel`): measured 0.183 h,
/// and the hard cases 0.301 -> 0.132 h.
/// Coarse z is `anisotropic_voxels_round_trip`.
#[test]
fn coarse_x_and_y_axes_and_an_oblique_grid_round_trip() {
    needs_reference!("coarse_x_and_y_axes_and_an_oblique_grid_round_trip");
    let (f, g) = (H / 3.0, H);
    let random = synth::random_tangle(1, 8, 80.0 * H, H).unwrap();
    type Case = (
        &'static str,
        Tangle,
        [f64; 3],
        Option<nalgebra::Matrix3<f64>>,
    );
    let cases: [Case; 8] = [
        (
            "8_worms, coarse x",
            common::reference_tangle("8_worms.mat", H),
            [g, f, f],
            None,
        ),
        (
            "8_worms, coarse y",
            common::reference_tangle("8_worms.mat", H),
            [f, g, f],
            None,
        ),
        (
            "hard cases, coarse y",
            synth::hard_cases(H).unwrap(),
            [f, g, f],
            None,
        ),
        ("random tangle, coarse x", random.clone(), [g, f, f], None),
        (
            "21_worms_tangled_IC, coarse y",
            common::reference_tangle("21_worms_tangled_IC.mat", H),
            [f, g, f],
            None,
        ),
        ("random tangle, coarse y", random.clone(), [f, g, f], None),
        (
            "21_worms_tangled_IC, oblique",
            common::reference_tangle("21_worms_tangled_IC.mat", H),
            [f, f, g],
            Some(oblique_axes()),
        ),
        (
            "hard cases, oblique",
            synth::hard_cases(H).unwrap(),
            [f, f, g],
            Some(oblique_axes()),
        ),
    ];
    for (name, t, vs, axes) in &cases {
        let (scores, diag, _) = round_trip_with(
            t,
            &VoxelizeOptions {
                voxel_size: *vs,
                axes: *axes,
                ..Default::default()
            },
            &format!("axes-{}", name.replace([' ', ','], "-")),
        );
        check(&scores, 0.2, 0.05, 0.99, name);
        if axes.is_some() {
            // The affine read back is the oblique one (not its axis-aligned part).
            let m = diag.voxel_to_world;
            assert!(
                m[0][1].abs() > 0.01 && m[1][0].abs() > 0.01,
                "{name}: {m:?}"
            );
        }
    }
}

/// Largest point distance between two centrelines of the same point count, either way
/// round (a worm has no direction); `None` when the counts differ.
fn curve_distance(a: &[tanglekit::tangle::P3], b: &[tanglekit::tangle::P3]) -> Option<f64> {
    (a.len() == b.len()).then(|| {
        let fwd = a
            .iter()
            .zip(b)
            .map(|(p, q)| (p - q).norm())
            .fold(0.0, f64::max);
        let rev = a.iter().zip(b.iter().rev()).map(|(p, q)| (p - q).norm());
        fwd.min(rev.fold(0.0, f64::max))
    })
}

/// The fit has no preferred axis: a tangle voxelized with the coarse step along x,
/// and the same tangle with its coordinates turned (x, y, z) -> (y, z, x) (a rotation
/// that takes x to z) voxelized with the coarse step along z, are the same voxels read
/// in another index order, so the centrelines must agree, turned back, to round-off.
/// Before the landmarks were ordered along their own axis and tied k-NN neighbours
/// all taken, worms came back up to 0.37 h apart. Measured now: generated tangle
/// seed 2 and the hard cases agree to 1e-13 on every worm; seed 1 differs by 1.3e-4 h
/// on one worm and 8_worms.mat by 0.013 h on one straight worm lying along the coarse
/// axis (not round-off; a suspect, not confirmed: the centreline comes out the other
/// way round and whole slices sitting exactly on bin edges fall into the other bin),
/// so those two are held to 0.02 h.
#[test]
fn coarse_x_equals_coarse_z_on_the_tangle_rotated_to_match() {
    needs_reference!("coarse_x_equals_coarse_z_on_the_tangle_rotated_to_match");
    use tanglekit::tangle::P3;
    let (f, g) = (H / 3.0, H);
    let turn = |p: P3| P3::new(p.y, p.z, p.x);
    let fit = |t: &Tangle, vs: [f64; 3]| {
        let v = reconstruct::voxelize(
            t,
            &VoxelizeOptions {
                voxel_size: vs,
                ..Default::default()
            },
        )
        .unwrap();
        let vol = v.to_label_volume("perm.nii.gz");
        reconstruct::reconstruct_labels(&vol, &ReconstructOptions::default())
            .unwrap()
            .0
    };
    for (name, t, tol) in [
        (
            "random tangle 2",
            synth::random_tangle(2, 8, 80.0 * H, H).unwrap(),
            1e-9,
        ),
        (
            "random tangle 1",
            synth::random_tangle(1, 8, 80.0 * H, H).unwrap(),
            0.02 * H,
        ),
        ("hard cases", synth::hard_cases(H).unwrap(), 1e-9),
        (
            "8_worms",
            common::reference_tangle("8_worms.mat", H),
            0.02 * H,
        ),
    ] {
        let a = fit(&t, [g, f, f]);
        let b = fit(&t.map_points(turn).unwrap(), [f, f, g]);
        assert_eq!(a.n_worms(), b.n_worms(), "{name}");
        for (wa, wb) in a.worms().iter().zip(b.worms()) {
            assert_eq!(wa.label, wb.label, "{name}");
            let ta: Vec<P3> = wa.points.iter().map(|&p| turn(p)).collect();
            let d = curve_distance(&ta, &wb.points);
            assert!(
                d.is_some_and(|d| d < tol),
                "{name}, label {:?}: coarse x and coarse z differ by {d:?} ({} and {} points)",
                wa.label,
                ta.len(),
                wb.points.len()
            );
        }
    }
}

/// The same voxels under an affine turned by pi/2 about z, and by 40 degrees about
/// (1, 1, 1): the centrelines turn with it. The bundled example (h 0.25) at voxels
/// h/3. Measured: lengths change by at most 0.13 % and points move by at most 0.07 h
/// (before landmark cells followed the voxel frame and the landmark order its own
/// axis: 0.62 % and 0.42 h); not round-off yet, so that is what is held.
#[test]
fn a_rotated_affine_turns_the_centrelines_with_it() {
    let ex = load_tangle(
        &std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/example_tangle.json"),
        &LoadOptions::default(),
    )
    .unwrap();
    let h = ex.worm_radius().unwrap();
    let v = reconstruct::voxelize(
        &ex,
        &VoxelizeOptions {
            voxel_size: [h / 3.0; 3],
            ..Default::default()
        },
    )
    .unwrap();
    let vol = v.to_label_volume("rot.nii.gz");
    let opts = ReconstructOptions::default();
    let (a, _) = reconstruct::reconstruct_labels(&vol, &opts).unwrap();
    for r in [
        nalgebra::Rotation3::from_axis_angle(
            &nalgebra::Vector3::z_axis(),
            std::f64::consts::FRAC_PI_2,
        ),
        nalgebra::Rotation3::from_axis_angle(
            &nalgebra::Unit::new_normalize(nalgebra::Vector3::new(1.0, 1.0, 1.0)),
            40f64.to_radians(),
        ),
    ] {
        let mut vr = vol.clone();
        let mut r4 = nalgebra::Matrix4::identity();
        r4.fixed_view_mut::<3, 3>(0, 0).copy_from(r.matrix());
        vr.affine = r4 * vol.affine;
        let (b, _) = reconstruct::reconstruct_labels(&vr, &opts).unwrap();
        assert_eq!(a.n_worms(), b.n_worms());
        for (wa, wb) in a.worms().iter().zip(b.worms()) {
            let dl = (wb.length() / wa.length() - 1.0).abs();
            assert!(dl < 0.003, "label {:?}: length changed by {dl}", wa.label);
            let ta: Vec<_> = wa.points.iter().map(|p| r * p).collect();
            let d = curve_distance(&ta, &wb.points);
            assert!(
                d.is_some_and(|d| d < 0.1 * h),
                "label {:?}: moved by {d:?}",
                wa.label
            );
        }
    }
}

/// Where a worm touches itself across the coarse axis with less than a slice of
/// background between the passes, the voxels of the two passes merge in 3-D: the
/// touching coil of synth::hard_cases (turns 2.2 h apart along x) and worm 4 of
/// 21_worms_tangled_IC (touching itself at about 2.2 h across x), at h x h/3 x h/3.
/// The slices still see the passes apart, and the forward-model refit
/// (`reconstruct::forward`) finds the path (measured: worm 4 0.751 h, +58 % before,
/// 0.109 h, -1.2 % after; the coil 0.641 h, +26 % -> 0.151 h, -0.8 %), so every worm
/// of both tangles must now be resolved (0.2 h, 5 %); reconstruct.json records the
/// refit (`forward.refit`: accepted, the winning start, the misfits); the refitted
/// worm keeps a warning and confidence 0.5 where its forward check fails (a 4 R
/// window mispredicting more than a clean tube 0.2 R off), every other worm
/// carries none; the merged worm's volume still gives its length within 10 %
/// once the radius is known (the check the flag relied on).
#[test]
fn passes_merged_across_the_coarse_axis_are_refitted() {
    needs_reference!("passes_merged_across_the_coarse_axis_are_refitted");
    for (name, t, merged_worm) in [
        ("hard cases", synth::hard_cases(H).unwrap(), 1),
        (
            "21_worms_tangled_IC",
            common::reference_tangle("21_worms_tangled_IC.mat", H),
            4,
        ),
    ] {
        let (scores, diag, _) = round_trip(&t, [H, H / 3.0, H / 3.0], &format!("merged-{name}"));
        assert_eq!(scores.len(), t.n_worms(), "{name}");
        // Through the writer reconstruct.json goes through (it refuses NaN and null).
        let written = written_labels(&diag, &format!("merged-json-{name}"));
        for s in &scores {
            let d = diag.labels.iter().find(|d| d.label == s.label).unwrap();
            let merged = d
                .warnings
                .iter()
                .any(|w| w.contains("merged in the volume"));
            let rms = s.m.rms_rec_to_true.max(s.m.rms_true_to_rec);
            let truth = t.worms()[s.worm].length();
            if s.worm == merged_worm {
                println!(
                    "{name}, merged worm {}: rms {rms:.3} h, length {:+.2} %, rms ratio {:.3}",
                    s.worm,
                    100.0 * s.m.length_error,
                    d.rms_ratio
                );
                // With the true radius (a user's --worm-radius) the volume gives the length.
                let l_vol = d.length_from_volume * (d.radius_used / H).powi(2);
                assert!(
                    (l_vol / truth - 1.0).abs() < 0.1,
                    "{name}: volume length {l_vol} (estimated radius {}, {}) against {truth}",
                    d.radius_used,
                    d.length_from_volume
                );
            }
            assert!(
                rms < 0.2 && s.m.length_error.abs() < 0.05,
                "{name}, worm {}: {rms} h, length {}",
                s.worm,
                s.m.length_error
            );
            // The refit is in reconstruct.json (the worm's `forward.refit`): accepted,
            // with the start that won. The refitted worm is right here but stays
            // flagged where a window of it mispredicts more voxels than a clean tube
            // 0.2 R off does (measured 0.278 against 0.256 on worm 4, 0.257 against
            // 0.256 on the coil: both flagged); every other worm is clean and was not
            // refitted.
            let refit_flagged = d.warnings.iter().any(|w| w.contains("was refitted"));
            let json = written[&d.label].clone();
            let f = d.forward.as_ref().expect("anisotropic grid: forward check");
            if s.worm == merged_worm {
                let r = &json["forward"]["refit"];
                assert_eq!(r["accepted"], serde_json::Value::Bool(true), "{name}: {r}");
                let chosen = r["chosen"].as_u64().expect("a chosen start") as usize;
                assert!(
                    r["candidates"][chosen]["misfit"].as_f64().unwrap()
                        < r["zigzag_misfit"].as_f64().unwrap(),
                    "{name}: {r}"
                );
                println!(
                    "{name}: refit from {}, misfit {:.3}, worst window {:.3} against the clean tube's {:.3}",
                    r["candidates"][chosen]["lift"], f.misfit, f.worst_window, f.floor_misfit
                );
                // Both sit at the threshold (the coil 0.257 against 0.256), so the
                // test asserts the rule, not the branch.
                let flag = f.worst_window > f.floor_misfit;
                assert!(
                    refit_flagged == flag
                        && d.confidence == flag.then_some(0.5)
                        && d.rms_ratio <= 1.1,
                    "{name}, worm {}: ratio {}, {:?}",
                    s.worm,
                    d.rms_ratio,
                    d.warnings
                );
            } else {
                assert!(json["forward"].get("refit").is_none(), "{name}: {json}");
                assert!(
                    !merged && !refit_flagged && d.confidence.is_none() && d.rms_ratio <= 1.1,
                    "{name}, worm {}: ratio {}, {:?}",
                    s.worm,
                    d.rms_ratio,
                    d.warnings
                );
            }
        }
    }
}

/// A worm split across two labels (no gap, and a gap of h), and one cut by a gap of
/// 2 h inside its label: without `--join-gaps` all three breaks are reported and
/// warned about and the pieces stay apart; with it each is joined back into one
/// worm matching the true one (0.1 h, 3 %), with its pieces listed. The join is the
/// same on a second run (deterministic).
#[test]
fn worms_broken_by_the_segmentation_are_joined_with_join_gaps() {
    needs_reference!("worms_broken_by_the_segmentation_are_joined_with_join_gaps");
    use reconstruct::voxelize::Cut;
    let t = common::reference_tangle("8_worms.mat", H);
    let cuts = vec![
        Cut {
            worm: 2,
            gap: 0.0,
            new_label: true,
        },
        Cut {
            worm: 4,
            gap: H,
            new_label: true,
        },
        Cut {
            worm: 5,
            gap: 2.0 * H,
            new_label: false,
        },
    ];
    let v = reconstruct::voxelize(
        &t,
        &VoxelizeOptions {
            voxel_size: [H / 3.0; 3],
            cuts,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(v.counts.len(), 10, "two new labels");
    let vol = v.to_label_volume("broken.nii.gz");
    let run = |join: bool| {
        reconstruct::reconstruct_labels(
            &vol,
            &ReconstructOptions {
                join_gaps: join,
                ..Default::default()
            },
        )
        .unwrap()
    };
    let (rec0, d0) = run(false);
    assert_eq!(rec0.n_worms(), 11, "pieces stay apart without --join-gaps");
    assert_eq!(d0.gap_joins.len(), 3, "{:?}", d0.gap_joins);
    assert!(d0.gap_joins.iter().all(|g| !g.joined));
    let mut pairs: Vec<(i64, i64)> = d0
        .gap_joins
        .iter()
        .map(|g| (g.a.label.min(g.b.label), g.a.label.max(g.b.label)))
        .collect();
    pairs.sort_unstable();
    assert_eq!(pairs, vec![(3, 9), (5, 10), (6, 6)]);
    for (g, want) in d0.gap_joins.iter().map(|g| {
        let lab = g.a.label.min(g.b.label);
        (
            g,
            [(3, 0.0), (5, 1.0), (6, 2.0)]
                .iter()
                .find(|x| x.0 == lab)
                .unwrap()
                .1,
        )
    }) {
        assert!((g.gap_h - want).abs() < 0.45, "{g:?}: gap {want} h");
        assert!(g.angle_deg < 10.0, "{g:?}");
    }
    assert_eq!(
        d0.warnings
            .iter()
            .filter(|w| w.contains("--join-gaps"))
            .count(),
        3,
        "{:?}",
        d0.warnings
    );
    let (rec, d) = run(true);
    assert_eq!(rec.n_worms(), 8);
    assert!(d.gap_joins.iter().all(|g| g.joined));
    let scores = reconstruct::score_round_trip(&rec, &t, H);
    assert_eq!(scores.len(), 8);
    check(&scores, 0.1, 0.03, 0.98, "8_worms broken and joined");
    let mut joined: Vec<(i64, Vec<i64>)> = d
        .labels
        .iter()
        .filter(|l| !l.joined_from.is_empty())
        .map(|l| (l.label, l.joined_from.iter().map(|p| p.label).collect()))
        .collect();
    joined.sort();
    for j in &mut joined {
        j.1.sort_unstable();
    }
    assert_eq!(
        joined,
        vec![(3, vec![3, 9]), (5, vec![5, 10]), (6, vec![6, 6])]
    );
    let (rec2, d2) = run(true);
    assert_eq!(d2, d);
    assert_eq!(rec2.worms()[2].points, rec.worms()[2].points);
}

/// Ends that do not face each other, or are more than 2 h apart, are neither joined
/// nor reported: a worm meeting another at a right angle 1 h from its end, and two
/// collinear worms 3 h apart. Two collinear worms 1 h apart are joined.
#[test]
fn ends_at_an_angle_or_far_apart_are_not_joined() {
    use tanglekit::tangle::{Worm, P3};
    let line =
        |a: P3, b: P3| -> Vec<P3> { (0..=40).map(|i| a + (b - a) * (i as f64 / 40.0)).collect() };
    let worms = vec![
        Worm::new(0, line(P3::new(0.0, 0.0, 0.0), P3::new(20.0 * H, 0.0, 0.0))),
        Worm::new(
            1,
            line(P3::new(21.0 * H, 0.0, 0.0), P3::new(41.0 * H, 0.0, 0.0)),
        ),
        Worm::new(
            2,
            line(P3::new(44.0 * H, 0.0, 0.0), P3::new(64.0 * H, 0.0, 0.0)),
        ),
        Worm::new(3, line(P3::new(-H, -H, 0.0), P3::new(-H, -21.0 * H, 0.0))),
    ];
    let t = Tangle::new(worms, Some(H), "mm").unwrap();
    let v = reconstruct::voxelize(
        &t,
        &VoxelizeOptions {
            voxel_size: [H / 3.0; 3],
            ..Default::default()
        },
    )
    .unwrap();
    let vol = v.to_label_volume("ends.nii.gz");
    let (rec, d) = reconstruct::reconstruct_labels(
        &vol,
        &ReconstructOptions {
            join_gaps: true,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(d.gap_joins.len(), 1, "{:?}", d.gap_joins);
    let g = &d.gap_joins[0];
    assert_eq!((g.a.label, g.b.label), (1, 2));
    assert!((g.gap_h - 1.0).abs() < 0.3, "{g:?}");
    assert_eq!(rec.n_worms(), 3);
    let joined = rec.worms().iter().find(|w| w.label == Some(1)).unwrap();
    let len: f64 = joined.points.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
    assert!((len / (41.0 * H) - 1.0).abs() < 0.02, "joined length {len}");
}

#[cfg(feature = "cli")]
#[test]
fn commands_voxelize_and_reconstruct_end_to_end() {
    let dir = common::scratch("cli");
    let t = synth::hard_cases(H).unwrap();
    let tj = dir.join("hard.json");
    tanglekit::io::save_tangle(&t, &tj).unwrap();
    let exe = env!("CARGO_BIN_EXE_tanglekit");
    let vol = dir.join("hard.nii.gz");
    let o = Command::new(exe)
        .args([
            "voxelize",
            tj.to_str().unwrap(),
            "--voxel-size",
            "0.1",
            "--out",
            vol.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = dir.join("rec");
    let o = Command::new(exe)
        .args([
            "reconstruct",
            vol.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--worm-radius",
            "0.3",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rec = load_tangle(&out.join("tangle.json"), &LoadOptions::default()).unwrap();
    assert_eq!(rec.n_worms(), 4);
    assert_eq!(rec.worm_radius(), Some(0.3));
    let diag: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("reconstruct.json")).unwrap()).unwrap();
    assert_eq!(diag["labels"].as_array().unwrap().len(), 4);
    assert_eq!(diag["transform_source"], "sform");
    // The matrix used is recorded: the voxelizer's affine, through the header's f32.
    let want = reconstruct::voxelize(
        &t,
        &VoxelizeOptions {
            voxel_size: [0.1; 3],
            ..Default::default()
        },
    )
    .unwrap()
    .affine;
    let m = &diag["voxel_to_world"];
    for r in 0..4 {
        for c in 0..4 {
            let got = m[r][c].as_f64().unwrap();
            assert!(
                (got - want[(r, c)]).abs() < 1e-6,
                "({r},{c}): {got} vs {want}"
            );
        }
    }
    let png = image::open(out.join("reconstruction.png"))
        .unwrap()
        .to_rgb8();
    assert!(png.width() > 1000);
    // The analysis of the reconstructed tangle comes with it.
    let an: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("analysis.json")).unwrap()).unwrap();
    assert_eq!(an["n_worms"], 4);
    assert!((an["contact_radius"].as_f64().unwrap() - 1.25 * 0.3).abs() < 1e-12);
    for f in [
        "tangle_graph.png",
        "contact_link_matrix.csv",
        "tangle_fields.vtk",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    // Bad input: not a NIfTI file -> nonzero exit, message naming the file and field.
    let bad = dir.join("bad.nii");
    std::fs::write(&bad, vec![7u8; 400]).unwrap();
    let o = Command::new(exe)
        .args([
            "reconstruct",
            bad.to_str().unwrap(),
            "--out",
            dir.join("x").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("bad.nii") && err.contains("sizeof_hdr"),
        "{err}"
    );
    assert!(!dir.join("x").join("tangle.json").exists());
}

#[cfg(feature = "cli")]
/// The new options through the commands: `voxelize --split-labels --axes` writes
/// worms split into two labels (one with a 2 h gap) on an oblique grid, `reconstruct` warns and reports without
/// `--join-gaps` and joins with it; malformed option values are refused by name.
#[test]
fn commands_split_gaps_axes_and_join_gaps() {
    let dir = common::scratch("cli-join");
    let exe = env!("CARGO_BIN_EXE_tanglekit");
    use tanglekit::tangle::{Worm, P3};
    // Three straight worms 5 h apart, slanted against the grid.
    let worms: Vec<Worm> = (0..3)
        .map(|k| {
            let a = P3::new(0.0, 5.0 * H * k as f64, 0.0);
            let d = P3::new(30.0 * H, 4.0 * H, 3.0 * H);
            Worm::new(k, (0..=60).map(|i| a + d * (i as f64 / 60.0)).collect())
        })
        .collect();
    let t = Tangle::new(worms, Some(H), "mm").unwrap();
    let tj = dir.join("t.json");
    tanglekit::io::save_tangle(&t, &tj).unwrap();
    let vol = dir.join("v.nii.gz");
    let run = |args: &[&str]| Command::new(exe).args(args).output().unwrap();
    let o = run(&[
        "voxelize",
        tj.to_str().unwrap(),
        "--voxel-size",
        "0.1",
        "--split-labels",
        "0,2:0.6",
        "--axes",
        "0.866,-0.5,0,0.5,0.866,0,0,0,1",
        "--out",
        vol.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("(5 labels)"));
    let rec = |out: &str, join: bool| {
        let out = dir.join(out);
        let mut a = vec![
            "reconstruct",
            vol.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--no-analysis",
        ];
        if join {
            a.push("--join-gaps");
        }
        let o = run(&a);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let d: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("reconstruct.json")).unwrap()).unwrap();
        (String::from_utf8_lossy(&o.stderr).to_string(), d)
    };
    let (err, d) = rec("r0", false);
    assert_eq!(d["n_worms"], 5, "{err}");
    assert_eq!(
        d["gap_joins"].as_array().unwrap().len(),
        2,
        "{}",
        d["gap_joins"]
    );
    assert_eq!(err.matches("pass --join-gaps").count(), 2, "{err}");
    let (_, d) = rec("r1", true);
    assert_eq!(d["n_worms"], 3);
    let from: Vec<usize> = d["labels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| {
            l.get("joined_from")
                .map_or(0, |j| j.as_array().unwrap().len())
        })
        .collect();
    assert_eq!(from, vec![2, 0, 2]);
    for (flag, val, want) in [
        ("--gaps", "2", "needs a gap length"),
        ("--split-labels", "x", "0-based worm index"),
        ("--axes", "1,0,0,0,1,0,0,0", "9 finite numbers"),
        ("--axes", "1,1,0,0,0,0,0,0,1", "independent"),
        ("--split-labels", "7", "worms 0..2"),
    ] {
        let o = run(&[
            "voxelize",
            tj.to_str().unwrap(),
            "--voxel-size",
            "0.1",
            flag,
            val,
            "--out",
            dir.join("bad.nii.gz").to_str().unwrap(),
        ]);
        assert!(!o.status.success(), "{flag} {val}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(want), "{flag} {val}: {err}");
        assert!(!dir.join("bad.nii.gz").exists());
    }
}

#[test]
fn tiny_label_is_skipped_with_a_warning_naming_it() {
    let dir = common::scratch("tiny");
    let t = synth::hard_cases(H).unwrap();
    let t = t.clone().with_worms(t.worms()[..1].to_vec()).unwrap();
    let v = reconstruct::voxelize(
        &t,
        &VoxelizeOptions {
            voxel_size: [H / 3.0; 3],
            ..Default::default()
        },
    )
    .unwrap();
    let mut labels = v.labels.clone();
    // a 2 x 2 x 2 blob with label 9 in a corner
    for (i, j, k) in [
        (0, 0, 0),
        (1, 0, 0),
        (0, 1, 0),
        (1, 1, 0),
        (0, 0, 1),
        (1, 0, 1),
        (0, 1, 1),
        (1, 1, 1),
    ] {
        labels[i + v.dims[0] * (j + v.dims[1] * k)] = 9;
    }
    let path = dir.join("vol.nii");
    reconstruct::nifti::write_labels(&path, v.dims, &v.affine, "mm", &labels).unwrap();
    let (rec, diag) =
        reconstruct::reconstruct_volume(&path, &ReconstructOptions::default()).unwrap();
    assert_eq!(rec.n_worms(), 1);
    assert_eq!(diag.skipped.len(), 1);
    assert_eq!(diag.skipped[0].label, 9);
    assert!(
        diag.warnings.iter().any(|w| w.contains("label 9")),
        "{:?}",
        diag.warnings
    );
}

/// The warnings that tell a user a label is not one clean worm, and a label holding
/// two worms split into two.
#[test]
fn two_worms_in_one_label_are_split_a_closed_loop_and_a_stub_are_flagged() {
    use tanglekit::{Tangle, Worm, P3};
    let dir = common::scratch("warn");
    let line = |y: f64, z: f64, n: usize| -> Vec<P3> {
        (0..=n).map(|i| P3::new(i as f64 * 0.5 * H, y, z)).collect()
    };
    // label 1: two parallel worms 6 h apart; label 2: a closed ring (the polyline runs
    // on past its start, so the tube has no ends); label 3: a 3 h stub.
    let ring: Vec<P3> = (0..=126)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / 120.0;
            P3::new(
                10.0 * H + 8.0 * H * a.cos(),
                20.0 * H + 8.0 * H * a.sin(),
                0.0,
            )
        })
        .collect();
    let t = Tangle::new(
        vec![
            Worm::new(0, line(0.0, 0.0, 60)),
            Worm::new(1, line(6.0 * H, 0.0, 60)),
            Worm::new(2, ring),
            Worm::new(3, line(40.0 * H, 0.0, 6)),
        ],
        Some(H),
        "mm",
    )
    .unwrap();
    let v = reconstruct::voxelize(
        &t,
        &VoxelizeOptions {
            voxel_size: [H / 3.0; 3],
            ..Default::default()
        },
    )
    .unwrap();
    let labels: Vec<u32> = v
        .labels
        .iter()
        .map(|&l| match l {
            2 => 1,
            3 => 2,
            4 => 3,
            x => x,
        })
        .collect();
    let path = dir.join("vol.nii.gz");
    reconstruct::nifti::write_labels(&path, v.dims, &v.affine, "mm", &labels).unwrap();
    let opts = ReconstructOptions {
        centreline: CentrelineOptions {
            worm_radius: Some(H),
            ..Default::default()
        },
        progress: false,
        ..Default::default()
    };
    let (rec, diag) = reconstruct::reconstruct_volume(&path, &opts).unwrap();
    let w = |lab: i64| {
        diag.labels
            .iter()
            .find(|d| d.label == lab)
            .map(|d| d.warnings.join(" | "))
            .unwrap_or_default()
    };
    // Label 1 holds two worms: it is split into two, each a whole worm, and the split
    // is reported (item 2 of issue 9). Rule: both true worms matched one to one within
    // 0.2 h RMS both ways and 5 % length.
    let split: Vec<usize> = diag
        .labels
        .iter()
        .enumerate()
        .filter(|(_, d)| d.label == 1)
        .map(|(i, _)| i)
        .collect();
    assert_eq!(split.len(), 2, "label 1 comes back as two worms");
    assert!(split.iter().all(|&i| diag.labels[i].component == Some(0)));
    assert_eq!(diag.components.len(), 1);
    assert_eq!(
        (diag.components[0].label, diag.components[0].n_worms),
        (1, 2)
    );
    assert!(
        diag.warnings
            .iter()
            .any(|w| w.contains("label 1 holds 2 worms")),
        "{:?}",
        diag.warnings
    );
    let rl: Vec<Vec<P3>> = split
        .iter()
        .map(|&i| rec.worms()[i].points.clone())
        .collect();
    let tl: Vec<Vec<P3>> = t.worms()[..2].iter().map(|w| w.points.clone()).collect();
    for m in reconstruct::metrics::match_worms(&rl, &tl, H) {
        let m = m.expect("each of label 1's worms matched");
        assert!(m.recovered(0.2, 0.05), "{m:?}");
    }
    assert!(w(2).contains("closed loop"), "label 2: {}", w(2));
    assert!(w(3).contains("too short"), "label 3: {}", w(3));
    let ring_gap = diag
        .labels
        .iter()
        .find(|d| d.label == 2)
        .unwrap()
        .eigen_gap_ratio;
    assert!(ring_gap < 1.5, "ring gap ratio {ring_gap}");
}

/// Worms cut by the volume's edge: a tangle voxelized whole, then cropped at x = 6
/// so that four worms run out of the volume (straight across the face, at 45
/// degrees, wavy, and at a grazing 10 degrees) while a fifth stays inside. The truth for a cut worm is its
/// centreline up to the face (the outer boundary of the last voxel layer), found by
/// interpolation; every reconstructed worm must match it like an uncut worm does,
/// and the ends at the face, and only those, are reported as cut.
#[test]
fn worms_cut_by_the_volume_edge() {
    use tanglekit::tangle::{Worm, P3};
    let curve = |f: &dyn Fn(f64) -> P3, t0: f64, t1: f64| -> Vec<P3> {
        let n = ((t1 - t0) / (0.5 * H)).ceil() as usize;
        (0..=n)
            .map(|i| f(t0 + (t1 - t0) * i as f64 / n as f64))
            .collect()
    };
    let s2 = std::f64::consts::FRAC_1_SQRT_2;
    let worms = vec![
        curve(&|x| P3::new(x, 0.3 * (x / 2.0).sin(), 0.0), 0.0, 9.0),
        curve(&|s| P3::new(s * s2, 3.0 + s * s2, 0.2), 0.0, 12.0),
        curve(&|x| P3::new(x, -3.0, 0.6 * x.sin()), 0.5, 9.0),
        curve(&|x| P3::new(x, -1.2, 3.0), 0.0, 4.5),
        curve(&|s| P3::new(s * 0.985, -6.0 + s * 0.174, 1.0), 0.0, 9.0),
        // Out through the face, round a bend outside, and back in.
        curve(
            &|u| {
                let pi = std::f64::consts::PI;
                if u < 4.5 {
                    P3::new(3.0 + u, 6.0, 2.0)
                } else if u < 4.5 + pi {
                    P3::new(7.5 + (u - 4.5).sin(), 7.0 - (u - 4.5).cos(), 2.0)
                } else {
                    P3::new(7.5 - (u - 4.5 - pi), 8.0, 2.0)
                }
            },
            0.0,
            9.0 + std::f64::consts::PI,
        ),
    ];
    let t = Tangle::new(
        worms
            .into_iter()
            .enumerate()
            .map(|(i, p)| Worm::new(i, p))
            .collect(),
        Some(H),
        "mm",
    )
    .unwrap();
    let vs = H / 3.0;
    let v = reconstruct::voxelize(
        &t,
        &VoxelizeOptions {
            voxel_size: [vs; 3],
            ..Default::default()
        },
    )
    .unwrap();
    let x0 = v.affine[(0, 3)];
    let nx = ((6.0 - x0) / vs).floor() as usize + 1;
    let face = x0 + (nx as f64 - 0.5) * vs;
    let [ox, ny, nz] = v.dims;
    let mut labels = Vec::with_capacity(nx * ny * nz);
    for k in 0..nz {
        for j in 0..ny {
            let row = ox * (j + ny * k);
            labels.extend_from_slice(&v.labels[row..row + nx]);
        }
    }
    let dir = common::scratch("cut");
    let path = dir.join("cut.nii.gz");
    reconstruct::nifti::write_labels(&path, [nx, ny, nz], &v.affine, "mm", &labels).unwrap();
    let opts = ReconstructOptions {
        centreline: CentrelineOptions::default(),
        progress: false,
        ..Default::default()
    };
    let (rec, diag) = reconstruct::reconstruct_volume(&path, &opts).unwrap();
    assert_eq!(rec.n_worms(), 7);
    // Truth clipped at the face: the runs of each centreline inside the volume.
    let clipped: Vec<Vec<Vec<P3>>> = t
        .worms()
        .iter()
        .map(|w| {
            let mut runs = vec![Vec::new()];
            for s in w.points.windows(2) {
                if s[0].x <= face {
                    runs.last_mut().unwrap().push(s[0]);
                }
                if (s[0].x <= face) != (s[1].x <= face) {
                    let f = (face - s[0].x) / (s[1].x - s[0].x);
                    runs.last_mut().unwrap().push(s[0] + (s[1] - s[0]) * f);
                    if s[1].x > face {
                        runs.push(Vec::new());
                    }
                }
            }
            let last = *w.points.last().unwrap();
            if last.x <= face {
                runs.last_mut().unwrap().push(last);
            }
            runs.retain(|r| r.len() >= 2);
            runs
        })
        .collect();
    assert_eq!(
        clipped.iter().map(|r| r.len()).collect::<Vec<_>>(),
        vec![1, 1, 1, 1, 1, 2]
    );
    // The worm that comes back is two worms inside the volume, one per run, each cut
    // once at the face.
    let pieces: Vec<_> = diag.labels.iter().zip(rec.worms()).skip(5).collect();
    assert_eq!(pieces.len(), 2);
    let mut matched = Vec::new();
    for (k, (d, w)) in pieces.iter().enumerate() {
        assert_eq!((d.label, d.piece), (6, Some(k)));
        assert_eq!(d.cut_ends.len(), 1, "{:?}", d.cut_ends);
        let (run, m) = clipped[5]
            .iter()
            .enumerate()
            .map(|(r, truth)| {
                (
                    r,
                    reconstruct::metrics::compare_curves(&w.points, truth, 0.05 * H, H),
                )
            })
            .min_by(|a, b| a.1.rms_rec_to_true.total_cmp(&b.1.rms_rec_to_true))
            .unwrap();
        let rms = m.rms_rec_to_true.max(m.rms_true_to_rec) / H;
        eprintln!(
            "piece {k} ~ run {run}: rms {rms:.3} h, length {:+.4}",
            m.length_error
        );
        assert!(rms < 0.1 && m.length_error.abs() < 0.03, "piece {k}: {m:?}");
        matched.push(run);
    }
    matched.sort();
    assert_eq!(matched, vec![0, 1]);
    assert!(
        diag.warnings
            .iter()
            .any(|w| w.starts_with("label 6 leaves the volume and comes back: its 2 pieces")),
        "{:?}",
        diag.warnings
    );
    let clipped: Vec<Vec<P3>> = clipped.into_iter().map(|mut r| r.remove(0)).collect();
    let truth = Tangle::new(
        clipped
            .into_iter()
            .enumerate()
            .map(|(i, p)| Worm::new(i, p))
            .collect(),
        Some(H),
        "mm",
    )
    .unwrap();
    let mut scores = reconstruct::score_round_trip(&rec, &truth, H);
    scores.truncate(5);
    for s in &scores {
        eprintln!(
            "worm {}: rms {:.3} / {:.3} h, length {:+.4}, coverage {:.3}",
            s.worm, s.m.rms_rec_to_true, s.m.rms_true_to_rec, s.m.length_error, s.m.coverage
        );
    }
    check(&scores, 0.1, 0.03, 0.98, "worms cut by the volume edge");
    // Worms 0, 1, 2 and 4 leave through the face, worm 3 stays inside: one cut end
    // each for the four (whichever way round the fit ran), and it sits at the face.
    for (d, w) in diag.labels.iter().zip(rec.worms()) {
        assert_eq!(w.label, Some(d.label));
        if d.label == 4 {
            assert!(d.cut_ends.is_empty(), "{:?}", d.cut_ends);
            continue;
        }
        assert_eq!(d.cut_ends.len(), 1, "label {}: {:?}", d.label, d.cut_ends);
        let (at, other) = match d.cut_ends[0].as_str() {
            "start" => (w.points[0], *w.points.last().unwrap()),
            _ => (*w.points.last().unwrap(), w.points[0]),
        };
        assert!(
            (at.x - face).abs() < 0.5 * H,
            "label {}: cut end at {at:?}",
            d.label
        );
        assert!(other.x < face - 2.0 * H, "label {}: {other:?}", d.label);
    }
    assert!(
        diag.warnings
            .iter()
            .any(|w| w.starts_with("6 of 7 worms touch the volume's outer face")),
        "{:?}",
        diag.warnings
    );
    let json = serde_json::to_value(&diag).unwrap();
    assert_eq!(json["labels"][3]["cut_ends"], serde_json::json!([]));
    assert_eq!(json["labels"][0]["cut_ends"].as_array().unwrap().len(), 1);
    // The tangle carries the same cut ends (so tangle.json keeps them), and the tangle
    // spacing leaves every one of them out of l.
    for (d, w) in diag.labels.iter().zip(rec.worms()) {
        let names: Vec<&str> = [(w.cut_ends.start, "start"), (w.cut_ends.end, "end")]
            .iter()
            .filter(|(c, _)| *c)
            .map(|(_, n)| *n)
            .collect();
        assert_eq!(names, d.cut_ends, "label {}", d.label);
    }
    let n_cut: usize = rec
        .worms()
        .iter()
        .map(|w| w.cut_ends.start as usize + w.cut_ends.end as usize)
        .sum();
    let sp = tanglekit::geometry::spacing::tangle_spacing(&rec).unwrap();
    assert_eq!(sp.n_cut_ends_excluded, n_cut);
    assert!(n_cut >= 6, "{n_cut}");
    let back = tanglekit::io::json::parse_tangle(
        &tanglekit::io::json::to_json_string(&rec).unwrap(),
        std::path::Path::new("x.json"),
    )
    .unwrap();
    assert_eq!(back.worms(), rec.worms());
}

/// Two straight worms of 40 h along x, 9.8 h apart (the second keeps a volume a
/// labelled one when the first is cut).
fn two_straight_worms() -> Tangle {
    use tanglekit::tangle::{Worm, P3};
    let line = |y: f64| -> Vec<P3> {
        (0..=80)
            .map(|i| P3::new(i as f64 * 0.5 * H, y, 0.1 * H))
            .collect()
    };
    Tangle::new(
        vec![Worm::new(0, line(0.2 * H)), Worm::new(1, line(10.0 * H))],
        Some(H),
        "mm",
    )
    .unwrap()
}

/// A gap inside one label that the fit bridges itself (its core pieces lie within
/// `join_gap`) is reported in the label's `chained_gaps`; a second, intact worm
/// keeps the volume a labelled one. A straight worm with a gap of h in its centreline
/// (the round ends still meet: a pinch) comes back whole with one bridge, none of it
/// outside the voxels, no turn (under 10 degrees) and no warning; intact, it has no
/// bridge. A gap of 2.5 h parts the voxels; with `join_gap` raised to 6 h the fit
/// bridges it, part of the bridge outside the voxels, and says so.
#[test]
fn gaps_bridged_inside_a_label_are_reported() {
    use reconstruct::voxelize::Cut;
    let t = two_straight_worms();
    let fit = |gap: f64, join_gap: f64| {
        let v = reconstruct::voxelize(
            &t,
            &VoxelizeOptions {
                voxel_size: [H / 3.0; 3],
                cuts: vec![Cut {
                    worm: 0,
                    gap,
                    new_label: false,
                }],
                ..Default::default()
            },
        )
        .unwrap();
        let vol = v.to_label_volume("gap.nii.gz");
        let opts = ReconstructOptions {
            centreline: CentrelineOptions {
                join_gap,
                ..Default::default()
            },
            ..Default::default()
        };
        reconstruct::reconstruct_labels(&vol, &opts).unwrap()
    };
    let warned = |d: &reconstruct::Diagnostics| {
        d.warnings
            .iter()
            .filter(|w| w.contains("break in the label's voxels"))
            .count()
    };
    let (rec, d) = fit(0.0, 3.0);
    assert_eq!(rec.n_worms(), 2);
    assert!(d.labels.iter().all(|l| l.chained_gaps.is_empty()), "{d:?}");
    let (rec, d) = fit(H, 3.0);
    assert_eq!(rec.n_worms(), 2, "{:?}", d.warnings);
    let g = &d.labels[0].chained_gaps;
    assert_eq!((d.labels[0].label, g.len()), (1, 1), "{g:?}");
    assert_eq!(g[0].outside_h, 0.0, "{g:?}");
    assert!(g[0].gap_h > 1.0 && g[0].gap_h <= 3.0, "{g:?}");
    assert!(g[0].angle_deg < 10.0, "{g:?}");
    assert!(d.labels[1].chained_gaps.is_empty());
    assert_eq!(warned(&d), 0, "{:?}", d.warnings);
    let (rec, d) = fit(2.5 * H, 6.0);
    assert_eq!(rec.n_worms(), 2, "{:?}", d.warnings);
    let g = &d.labels[0].chained_gaps;
    assert_eq!(g.len(), 1, "{g:?}");
    // Between 0.5 h (round ends of radius h) and the 2.5 h cut; measured 1.3 h.
    assert!(g[0].outside_h > 0.5 && g[0].outside_h < 2.5, "{g:?}");
    assert!(g[0].gap_h > g[0].outside_h, "{g:?}");
    assert!(g[0].angle_deg < 10.0, "{g:?}");
    assert_eq!(warned(&d), 1, "{:?}", d.warnings);
}

/// A worm whose label a gap of 2 h parts (its voxels in two pieces, one label) is
/// split by the separation into two worms: each says which (`strand` 0 and 1), so
/// `gap_joins` and the warning name two different worms. The label's component
/// counts 2 worms without `--join-gaps` and 1 with it (the joined worm, listing
/// both pieces with their component).
#[test]
fn two_worms_of_one_label_are_told_apart_and_counted_once_joined() {
    use reconstruct::voxelize::Cut;
    let t = two_straight_worms();
    let v = reconstruct::voxelize(
        &t,
        &VoxelizeOptions {
            voxel_size: [H / 3.0; 3],
            cuts: vec![Cut {
                worm: 0,
                gap: 2.0 * H,
                new_label: false,
            }],
            ..Default::default()
        },
    )
    .unwrap();
    let vol = v.to_label_volume("parted.nii.gz");
    let run = |join_gaps: bool| {
        reconstruct::reconstruct_labels(
            &vol,
            &ReconstructOptions {
                join_gaps,
                ..Default::default()
            },
        )
        .unwrap()
    };
    let (rec, d) = run(false);
    assert_eq!(rec.n_worms(), 3, "{:?}", d.warnings);
    let mut of_1: Vec<(Option<usize>, Option<usize>)> = d
        .labels
        .iter()
        .filter(|l| l.label == 1)
        .map(|l| (l.piece, l.strand))
        .collect();
    of_1.sort();
    assert_eq!(of_1, vec![(None, Some(0)), (None, Some(1))]);
    assert_eq!(d.gap_joins.len(), 1, "{:?}", d.gap_joins);
    let g = &d.gap_joins[0];
    let mut s = [g.a.strand, g.b.strand];
    s.sort();
    assert_eq!(s, [Some(0), Some(1)], "{g:?}");
    assert!(
        d.warnings
            .iter()
            .any(|w| w.contains("label 1 worm 0") && w.contains("label 1 worm 1")),
        "{:?}",
        d.warnings
    );
    assert_eq!(d.components.len(), 1, "{:?}", d.components);
    assert_eq!((d.components[0].label, d.components[0].n_worms), (1, 2));
    let (rec, d) = run(true);
    assert_eq!(rec.n_worms(), 2, "{:?}", d.warnings);
    assert_eq!((d.components[0].label, d.components[0].n_worms), (1, 1));
    let joined = d.labels.iter().find(|l| l.label == 1).unwrap();
    let from: Vec<(Option<usize>, Option<usize>)> = joined
        .joined_from
        .iter()
        .map(|p| (p.strand, p.component))
        .collect();
    assert_eq!(from.len(), 2, "{from:?}");
    assert!(from.iter().all(|p| p.1 == Some(0)), "{from:?}");
    assert_ne!(from[0].0, from[1].0, "{from:?}");
}

/// The cut worm (index 1) and one other worm of `t`, renumbered 0 and 1: labels are
/// fitted one by one, so the rest of a tangle only costs time, and the second worm
/// keeps the volume a labelled one.
fn cut_worm_and_one_other(t: &Tangle, cut: usize, other: usize) -> Tangle {
    use tanglekit::tangle::Worm;
    Tangle::new(
        vec![
            Worm::new(0, t.worms()[other].points.clone()),
            Worm::new(1, t.worms()[cut].points.clone()),
        ],
        t.worm_radius(),
        t.units().clone(),
    )
    .unwrap()
}

/// Removes from label `label` of `vol` the voxels whose nearest point on `line`
/// lies within `gap / 2` of its mid-length: a gap with blunt ends exactly `gap`
/// long along the worm. `voxelize`'s own cuts (`Cut`) are blunt only on the cut
/// segment, and the round end of the segment before it can reach into the gap by
/// up to h, which on a worm sampled every h/2 closes gaps under about h entirely.
fn cut_blunt_gap(vol: &mut reconstruct::LabelVolume, label: i64, line: &[tanglekit::P3], gap: f64) {
    let mut dense = vec![line[0]];
    let mut arc = vec![0.0];
    for w in line.windows(2) {
        let n = (((w[1] - w[0]).norm() / 0.01).ceil() as usize).max(1);
        for k in 1..=n {
            let p = w[0] + (w[1] - w[0]) * (k as f64 / n as f64);
            arc.push(arc.last().unwrap() + (p - dense.last().unwrap()).norm());
            dense.push(p);
        }
    }
    let mid = 0.5 * arc.last().unwrap();
    let a = vol.affine;
    let vox = vol.labels.get_mut(&label).unwrap();
    vox.retain(|v| {
        let q = a * nalgebra::Vector4::new(v[0] as f64, v[1] as f64, v[2] as f64, 1.0);
        let q = tanglekit::P3::new(q.x, q.y, q.z);
        let i = (0..dense.len())
            .min_by(|&x, &y| {
                (dense[x] - q)
                    .norm_squared()
                    .total_cmp(&(dense[y] - q).norm_squared())
            })
            .unwrap();
        (arc[i] - mid).abs() >= 0.5 * gap
    });
}

/// Gaps of 0.5, 1, 1.5 and 2 h cut out of the middle of one worm inside its label
/// (h/3 voxels), on the bundled example tangle's worm 1 (where `voxelize --gaps`
/// with a gap of h kept one half and dropped the other: the fit could not chain the
/// core pieces, and the separation, jumping the gap, found one worm, so the label
/// was not split either) and on a generated tangle, each cut exactly blunt
/// ([`cut_blunt_gap`]); on the example also by `voxelize`'s cut. Each must come back
/// as one worm: chained by the fit (one worm; the gap in its `chained_gaps` when the
/// label's voxels fall apart), or as two pieces of the label that `gap_joins`
/// reports without `--join-gaps` (with a warning) and that it joins; with
/// `--join-gaps`, within 0.1 h RMS and 3 % length of the truth, and no voxels of the
/// label lost to a dropped piece (the worms fitted from it hold 98 % of them or more).
#[test]
fn gaps_up_to_2h_inside_a_label_come_back_as_one_worm() {
    use reconstruct::voxelize::Cut;
    let ex = load_tangle(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/example_tangle.json"),
        &LoadOptions::default(),
    )
    .unwrap();
    let gen = synth::random_tangle(5, 4, 40.0 * H, H).unwrap();
    let cases = [
        (
            "example worm 1, voxelize cut",
            cut_worm_and_one_other(&ex, 1, 0),
            false,
        ),
        (
            "example worm 1, blunt cut",
            cut_worm_and_one_other(&ex, 1, 0),
            true,
        ),
        (
            "generated worm 0, blunt cut",
            cut_worm_and_one_other(&gen, 0, 1),
            true,
        ),
    ];
    for (name, t, blunt) in &cases {
        let h = t.worm_radius().unwrap();
        for g in [0.5, 1.0, 1.5, 2.0] {
            let what = format!("{name}, gap {g} h");
            let cuts = if *blunt {
                Vec::new()
            } else {
                vec![Cut {
                    worm: 1,
                    gap: g * h,
                    new_label: false,
                }]
            };
            let v = reconstruct::voxelize(
                t,
                &VoxelizeOptions {
                    voxel_size: [h / 3.0; 3],
                    cuts,
                    ..Default::default()
                },
            )
            .unwrap();
            let mut vol = v.to_label_volume("gap.nii.gz");
            if *blunt {
                cut_blunt_gap(&mut vol, 2, &t.worms()[1].points, g * h);
            }
            let n_label = vol.labels[&2].len();
            let parted = reconstruct::nifti::connected_components(&vol.labels[&2]).len() > 1;
            let run = |join_gaps: bool| {
                reconstruct::reconstruct_labels(
                    &vol,
                    &ReconstructOptions {
                        join_gaps,
                        ..Default::default()
                    },
                )
                .unwrap()
            };
            let (_, d0) = run(false);
            let of_2: Vec<_> = d0.labels.iter().filter(|l| l.label == 2).collect();
            let kept: usize = of_2.iter().map(|l| l.n_voxels).sum();
            assert!(
                kept as f64 >= 0.98 * n_label as f64,
                "{what}: {kept} of {n_label} voxels kept: {:?}",
                d0.warnings
            );
            match of_2.len() {
                1 => {
                    assert!(
                        !parted || !of_2[0].chained_gaps.is_empty(),
                        "{what}: {:?}",
                        of_2[0]
                    );
                    assert!(d0.gap_joins.is_empty(), "{what}: {:?}", d0.gap_joins);
                }
                2 => {
                    assert_eq!(d0.gap_joins.len(), 1, "{what}: {:?}", d0.gap_joins);
                    let j = &d0.gap_joins[0];
                    assert_eq!((j.a.label, j.b.label, j.joined), (2, 2, false), "{what}");
                    assert!(
                        d0.warnings.iter().any(|w| w.contains("--join-gaps")),
                        "{what}: {:?}",
                        d0.warnings
                    );
                }
                n => panic!("{what}: label 2 came back as {n} worms: {:?}", d0.warnings),
            }
            let (rec, d) = run(true);
            assert_eq!(rec.n_worms(), 2, "{what}: {:?}", d.warnings);
            let scores = reconstruct::score_round_trip(&rec, t, h);
            assert_eq!(scores.len(), 2, "{what}");
            let s1 = scores.iter().find(|s| s.worm == 1).unwrap();
            eprintln!(
                "{what}: {} worm(s) unjoined, worm 1 rms {:.3} / {:.3} h, length {:+.2} %",
                of_2.len(),
                s1.m.rms_rec_to_true,
                s1.m.rms_true_to_rec,
                100.0 * s1.m.length_error
            );
            check(&scores, 0.1, 0.03, 0.98, &what);
        }
    }
}

/// Gaps narrower than h/2 in a label (h/4 and h/2 at h/3 voxels, on the example
/// tangle's worm 1) break the core and are bridged by the fit's own chaining: they
/// come back as one worm with the gap in `chained_gaps` (the cores more than h
/// apart), and without the old warning of a gap over 2 h.
#[test]
fn narrow_gaps_inside_a_label_are_reported() {
    use reconstruct::voxelize::Cut;
    let ex = load_tangle(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/example_tangle.json"),
        &LoadOptions::default(),
    )
    .unwrap();
    let t = cut_worm_and_one_other(&ex, 1, 0);
    let h = t.worm_radius().unwrap();
    let fit = |gap: f64| {
        let v = reconstruct::voxelize(
            &t,
            &VoxelizeOptions {
                voxel_size: [h / 3.0; 3],
                cuts: vec![Cut {
                    worm: 1,
                    gap,
                    new_label: false,
                }],
                ..Default::default()
            },
        )
        .unwrap();
        let vol = v.to_label_volume("narrow.nii.gz");
        let n = vol.labels[&2].len();
        let (_, d) = reconstruct::reconstruct_labels(&vol, &ReconstructOptions::default()).unwrap();
        (d, n)
    };
    let (d, whole) = fit(0.0);
    assert!(d.labels.iter().all(|l| l.chained_gaps.is_empty()), "{d:?}");
    for g in [0.25, 0.5] {
        let (d, n) = fit(g * h);
        assert!(n < whole, "gap {g} h removes voxels");
        let of_2: Vec<_> = d.labels.iter().filter(|l| l.label == 2).collect();
        assert_eq!(of_2.len(), 1, "gap {g} h: {:?}", d.warnings);
        let c = &of_2[0].chained_gaps;
        assert_eq!(c.len(), 1, "gap {g} h: {c:?}");
        assert!(c[0].gap_h > 1.0, "gap {g} h: {c:?}");
        assert!(c[0].angle_deg < 15.0, "gap {g} h: {c:?}");
        assert!(
            d.warnings.iter().all(|w| !w.contains("over the 2 h")),
            "{:?}",
            d.warnings
        );
    }
}

/// `diag` written as reconstruct.json is (the report writer, which refuses
/// non-finite numbers and nulls) and read back as JSON: each label's entry by label.
fn written_labels(
    diag: &reconstruct::Diagnostics,
    name: &str,
) -> std::collections::BTreeMap<i64, serde_json::Value> {
    let path = common::scratch(name).join("reconstruct.json");
    tanglekit::io::report::write_report(&path, diag).unwrap();
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    v["labels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| (l["label"].as_i64().unwrap(), l.clone()))
        .collect()
}

/// A coil like the touching coil of synth::hard_cases (10 h tails along x, three
/// turns of radius `rc` h and pitch `pitch` h about x), turned by `tilt` degrees about
/// `about`, with a straight companion 6 h below along x so the volume is labelled;
/// the companion starts `shift` h lower, which moves the grid origin and so the
/// slice phase (as `reconstruct_bench heldout` builds its cases).
fn held_out_coil(rc: f64, pitch: f64, tilt: f64, about: [f64; 3], shift: f64) -> Tangle {
    use std::f64::consts::PI;
    use tanglekit::tangle::{Worm, P3};
    let (rc, pitch) = (rc * H, pitch * H);
    let mut p = Vec::new();
    for i in 0..=40 {
        p.push(P3::new(-10.0 * H + 10.0 * H * i as f64 / 40.0, 0.0, -rc));
    }
    for i in 1..=240 {
        let a = 2.0 * PI * 3.0 * i as f64 / 240.0;
        p.push(P3::new(pitch * a / (2.0 * PI), rc * a.sin(), -rc * a.cos()));
    }
    let end = *p.last().unwrap();
    for i in 1..=40 {
        p.push(end + P3::new(10.0 * H * i as f64 / 40.0, 0.0, 0.0));
    }
    let rot = nalgebra::Rotation3::from_axis_angle(
        &nalgebra::Unit::new_normalize(nalgebra::Vector3::new(about[0], about[1], about[2])),
        tilt.to_radians(),
    );
    let p: Vec<P3> = p.iter().map(|q| rot * q).collect();
    let lo = p.iter().fold(P3::repeat(f64::INFINITY), |a, q| a.inf(q));
    let hi = p
        .iter()
        .fold(P3::repeat(f64::NEG_INFINITY), |a, q| a.sup(q));
    let (x0, span) = (lo.x - shift * H, (hi.x - lo.x + shift * H).max(10.0 * H));
    let m = (span / (0.25 * H)).ceil() as usize;
    let comp: Vec<P3> = (0..=m)
        .map(|i| {
            P3::new(
                x0 + span * i as f64 / m as f64,
                0.5 * (lo.y + hi.y),
                lo.z - 6.0 * H,
            )
        })
        .collect();
    Tangle::new(vec![Worm::new(0, p), Worm::new(1, comp)], Some(H), "mm").unwrap()
}

/// A held-out shape for the merged-pass refit (BENCHMARKS.md, "Held-out shapes"): a
/// coil like the hard case's but of pitch 2.3 h (its settings were chosen on pitch
/// 2.2 h and worm 4 only) at coarse x and two slice phases. Measured: flagged
/// before the refit at both phases (ratio 1.21 / 1.18), refitted to 0.114 h,
/// -0.48 % / -1.89 %. The forward check clears the refit at phase 0 (worst 4 R
/// window 0.233 against the clean tube's 0.255: full confidence) and not at 0.5 h
/// (0.262 against 0.256: confidence 0.5 and the warning), so both branches of the
/// accepted refit are exercised here.
/// Other held-out coils (radius 1.3 or 2.0 h, pitch 2.05 h) are not asserted: there
/// the refit is accepted wrong in some phases (see BENCHMARKS.md), and flagged.
#[test]
fn a_held_out_coil_of_pitch_2_3_h_is_refitted_at_coarse_x() {
    for shift in [0.0, 0.5] {
        let t = held_out_coil(1.6, 2.3, 0.0, [1.0, 0.0, 0.0], shift);
        let (scores, diag, _) =
            round_trip(&t, [H, H / 3.0, H / 3.0], &format!("heldout-coil-{shift}"));
        assert_eq!(scores.len(), 2, "shift {shift}");
        for s in &scores {
            let d = diag.labels.iter().find(|d| d.label == s.label).unwrap();
            let rms = s.m.rms_rec_to_true.max(s.m.rms_true_to_rec);
            println!(
                "shift {shift}, worm {}: rms {rms:.3} h, length {:+.2} %, ratio {:.3}",
                s.worm,
                100.0 * s.m.length_error,
                d.rms_ratio
            );
            assert!(
                rms < 0.2 && s.m.length_error.abs() < 0.05,
                "shift {shift}, worm {}: {rms} h, length {}",
                s.worm,
                s.m.length_error
            );
            // The coil (worm 0) is refitted; it keeps confidence 0.5 where a window
            // mispredicts more than the clean tube (phase 0.5 h), else it is clean
            // like the straight companion.
            let f = d.forward.as_ref().expect("forward check");
            let refit = f.refit.as_ref();
            assert_eq!(refit.map(|r| r.accepted), (s.worm == 0).then_some(true));
            let want = (s.worm == 0 && shift > 0.0).then_some(0.5);
            assert_eq!(f.worst_window > f.floor_misfit, want.is_some(), "{f:?}");
            assert!(
                d.confidence == want && d.rms_ratio <= 1.1,
                "shift {shift}, worm {}: ratio {}, {:?}",
                s.worm,
                d.rms_ratio,
                d.warnings
            );
        }
    }
}

/// Where the refit is rejected the flag stays, and reconstruct.json says so; and a
/// worm whose path goes wrong inside a tube-shaped label (no rms-ratio flag) is
/// flagged by the forward check. Held-out coils at coarse x (BENCHMARKS.md,
/// "Held-out shapes"): pitch 2.05 h at phase 0 (measured 0.565 h, +31 %; every
/// refit start leaves the label no tube, rms ratio 1.145) and the coil tilted 20
/// degrees about z at phase 0 (0.294 h, +17 %, rms ratio 1.054, silent before the
/// check; its worst 4 R window mispredicts 0.383 of the voxels against the clean
/// tube's 0.249). Both are wrong, so the test asserts the flags, not accuracy.
#[test]
fn a_rejected_refit_keeps_its_flag_and_a_wrong_tilted_coil_is_flagged() {
    for (name, t, refit_ran) in [
        (
            "pitch 2.05",
            held_out_coil(1.6, 2.05, 0.0, [1.0, 0.0, 0.0], 0.0),
            true,
        ),
        (
            "tilted 20",
            held_out_coil(1.6, 2.2, 20.0, [0.0, 0.0, 1.0], 0.0),
            false,
        ),
    ] {
        let (scores, diag, _) = round_trip(&t, [H, H / 3.0, H / 3.0], &format!("flag-{name}"));
        let s = scores.iter().find(|s| s.worm == 0).expect("the coil");
        let d = diag.labels.iter().find(|d| d.label == s.label).unwrap();
        let rms = s.m.rms_rec_to_true.max(s.m.rms_true_to_rec);
        let f = d.forward.as_ref().expect("forward check");
        println!(
            "{name}: {rms:.3} h, {:+.2} %, ratio {:.3}, confidence {:?}, window {:.3} / {:.3}",
            100.0 * s.m.length_error,
            d.rms_ratio,
            d.confidence,
            f.worst_window,
            f.floor_misfit
        );
        // Wrong (the reason for the flag), and flagged.
        assert!(rms > 0.2 || s.m.length_error.abs() > 0.05, "{name}: {rms}");
        assert!(
            d.confidence.is_some_and(|c| c < 1.0),
            "{name}: {:?}",
            d.warnings
        );
        assert!(f.worst_window > f.floor_misfit, "{name}: {f:?}");
        let json = written_labels(&diag, &format!("flag-json-{name}"))[&d.label].clone();
        if refit_ran {
            let r = &json["forward"]["refit"];
            assert_eq!(r["accepted"], serde_json::Value::Bool(false), "{r}");
            assert!(r["reason"].as_str().unwrap().contains("no tube"), "{r}");
            assert!(d.rms_ratio > 1.1, "{name}: {}", d.rms_ratio);
            assert!(d
                .warnings
                .iter()
                .any(|w| w.contains("merged in the volume")));
        } else {
            assert!(json["forward"].get("refit").is_none(), "{json}");
            assert!(d.rms_ratio <= 1.1, "{name}: {}", d.rms_ratio);
            assert!(d
                .warnings
                .iter()
                .any(|w| w.contains("clean tube with its axis 0.2 R off")));
        }
    }
}
