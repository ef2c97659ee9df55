//! The typed reports (`tanglekit::io::report`): each one written and read back equal,
//! the file each stage really writes read by its typed reader and equal to the report
//! built in memory from the same input, and readers that refuse another schema, another
//! version or an older file by name.
// Helpers and imports shared with the tests that run the binary (feature `cli`).
#![cfg_attr(not(feature = "cli"), allow(unused))]

mod common;
use common::scratch;
use std::path::{Path, PathBuf};
#[cfg(feature = "cli")]
use std::process::Command;
use tanglekit::io::report::{read_report, write_report, Report};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(name)
}

#[cfg(feature = "cli")]
fn tanglekit(args: &[&str]) {
    let out = Command::new(env!("CARGO_BIN_EXE_tanglekit"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "tanglekit {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[cfg(feature = "cli")]
fn tanglekit_fails(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_tanglekit"))
        .args(args)
        .output()
        .unwrap();
    assert!(!out.status.success(), "tanglekit {args:?} succeeded");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `report` written to `dir/name` and read back is `report`, and its file starts with
/// the schema and version.
fn round_trip<R: Report + PartialEq + std::fmt::Debug>(report: &R, dir: &Path, name: &str) {
    let p = dir.join(name);
    write_report(&p, report).unwrap();
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap();
    assert_eq!(v["schema"], R::SCHEMA, "{name}");
    assert_eq!(v["version"], R::VERSION, "{name}");
    let back: R = read_report(&p).unwrap();
    assert_eq!(&back, report, "{name} changed on the way through its file");
}

/// The JSON of `path` changed by `edit`, written to `dir/name`.
fn edited(
    path: &Path,
    dir: &Path,
    name: &str,
    edit: impl FnOnce(&mut serde_json::Value),
) -> PathBuf {
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap();
    edit(&mut v);
    let out = dir.join(name);
    std::fs::create_dir_all(&out).unwrap();
    let p = out.join(path.file_name().unwrap());
    std::fs::write(&p, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    p
}

#[test]
fn analysis_json_round_trips_and_is_what_the_analysis_says() {
    use tanglekit::analysis::report::{self, AnalysisReport, Matrix, MatrixFormat};
    use tanglekit::analysis::{self as an, AnalyzeOptions};
    let dir = scratch("reports-analysis");
    let t =
        tanglekit::io::load_tangle(&fixture("example_tangle.json"), &Default::default()).unwrap();
    for (name, dense_limit) in [("dense", 300), ("sparse", 2)] {
        let a = an::analyze(
            &t,
            &AnalyzeOptions {
                dense_limit,
                ..Default::default()
            },
        )
        .unwrap();
        let out = dir.join(name);
        tanglekit::output::analysis::write_outputs(&a, &t, &out).unwrap();
        let file = report::read_analysis_report(&out.join("analysis.json")).unwrap();
        // The file is the in-memory report plus the matrices.
        let bare = AnalysisReport {
            matrix_format: None,
            linking_matrix: None,
            min_distance_matrix: None,
            contact_link_matrix: None,
            ..file.clone()
        };
        assert_eq!(bare, AnalysisReport::new(&a, &t), "{name}");
        assert!(file.tangle_spacing.is_some() && file.n_worms == 16);
        match (name, &file.matrix_format, &file.linking_matrix) {
            ("dense", Some(MatrixFormat::Dense), Some(Matrix::Dense(rows))) => {
                let lk = tanglekit::topology::linking_matrix(&a.table).unwrap();
                assert_eq!(rows.len(), 16);
                assert_eq!(rows[3][7], lk[[3, 7]]);
            }
            ("sparse", Some(MatrixFormat::Sparse), Some(Matrix::Sparse(p))) => {
                assert_eq!(
                    (p.file.as_str(), p.pairs),
                    ("pairs.csv", a.table.records.len())
                );
            }
            other => panic!("{name}: matrices {:?}", (other.1, other.2.is_some())),
        }
        round_trip(&file, &dir, &format!("{name}.json"));
    }
}

#[cfg(feature = "cli")]
#[test]
fn reconstruct_json_round_trips_and_is_the_librarys_diagnostics() {
    let dir = scratch("reports-reconstruct");
    let vol = dir.join("vol.nii.gz");
    let out = dir.join("rec");
    tanglekit(&[
        "voxelize",
        s(&fixture("example_tangle.json")),
        "--voxel-size",
        "0.1",
        "--out",
        s(&vol),
    ]);
    tanglekit(&["reconstruct", s(&vol), "--no-analysis", "--out", s(&out)]);
    let file =
        tanglekit::reconstruct::read_reconstruct_report(&out.join("reconstruct.json")).unwrap();
    let (_, diag) = tanglekit::reconstruct::reconstruct_volume(&vol, &Default::default()).unwrap();
    assert_eq!(file, diag);
    assert_eq!(file.n_worms, 16);
    round_trip(&file, &dir, "reconstruct.json");
}

#[cfg(feature = "cli")]
/// TrackMate CSV of `count` synthetic tracks, and the CLI's fit of them with l.
fn fitted_tracks(dir: &Path, count: &str) -> (PathBuf, PathBuf) {
    let tracks = dir.join("tracks.csv");
    tanglekit(&[
        "synth-tracks",
        "--alpha",
        "0.8",
        "--lambda",
        "0.19",
        "--speed",
        "3",
        "--rot-noise",
        "0.08",
        "--pos-noise",
        "0.003",
        "--fps",
        "30",
        "--duration",
        "60",
        "--count",
        count,
        "--seed",
        "3",
        "--out",
        s(&tracks),
    ]);
    let out = dir.join("gait");
    tanglekit(&[
        "fit-gait",
        s(&tracks),
        "--cutoff",
        "1.5s",
        "--ell",
        "1.5",
        "--out",
        s(&out),
    ]);
    (tracks, out.join("gait.json"))
}

#[cfg(feature = "cli")]
#[test]
fn gait_json_round_trips_and_is_the_librarys_report() {
    use tanglekit::gait::{self, report::GaitReport, tracks, FitOptions};
    let dir = scratch("reports-gait");
    let (tracks_file, gait_json) = fitted_tracks(&dir, "4");
    let file = gait::report::read_gait_report(&gait_json).unwrap();
    let set = tracks::read_tracks(&tracks_file, &Default::default()).unwrap();
    let opts = FitOptions {
        cutoff: Some(1.5),
        ell: Some(1.5),
        ..Default::default()
    };
    let fits = gait::fit_trackset(&set, &opts);
    assert_eq!(file, GaitReport::new(&set, &fits, &opts));
    assert_eq!(file.tracks.len(), 4);
    let paper = file.summary.paper.as_ref().unwrap();
    assert!(paper.median_gamma.is_some() && paper.n_tracks == 4);
    assert!(file.cutoff_scan.is_some() && file.filter.is_some());
    round_trip(&file, &dir, "gait.json");

    // With the likelihood alone there is no filter, scan or comparison to write.
    let lik = FitOptions {
        methods: gait::Methods::parse("likelihood").unwrap(),
        ..Default::default()
    };
    let r = GaitReport::new(&set, &gait::fit_trackset(&set, &lik), &lik);
    assert!(r.filter.is_none() && r.cutoff_scan.is_none() && r.summary.paper.is_none());
    assert!(r.tracks.iter().all(|t| t
        .likelihood
        .as_ref()
        .is_some_and(|l| l.estimate.loop_number.is_none())));
    round_trip(&r, &dir, "likelihood.json");
}

#[test]
fn phase_json_round_trips_with_a_lattice_and_with_a_cross_section() {
    use tanglekit::meanfield::obstacles::{ObstacleSource, Spacing};
    use tanglekit::meanfield::phase::{self, Axis, PhaseReport, TrajectoryScore};
    use tanglekit::meanfield::{Lattice, Obstacles, Settings};
    let dir = scratch("reports-phase");
    let base = Settings {
        step: 0.1,
        ..Settings::paper(1.0, 1.0)
    };
    let (ga, ra) = (
        Axis::parse("0.2:2:3", true, "--gamma").unwrap(),
        Axis::parse("0.5:4:2", false, "--loop-number").unwrap(),
    );
    let obstacles = Obstacles::Lattice(Lattice::Triangular);
    let d = phase::compute(ga, ra, &base, &obstacles, 10, 5).unwrap();
    let points = dir.join("points.csv");
    std::fs::write(&points, "A,0.5,1.5,tangled\nB,1,2\n").unwrap();
    let overlays = phase::read_point_overlays(&points).unwrap();
    let traj = vec![TrajectoryScore {
        label: "A".into(),
        gamma: 0.5,
        loop_number: 1.5,
        score: 3,
    }];
    let r = PhaseReport::new(
        &d,
        &base,
        10,
        5,
        ObstacleSource::lattice(Lattice::Triangular),
        0.25,
        overlays.clone(),
        0,
        traj.clone(),
    );
    assert_eq!(
        (r.cells, r.settings.gamma, r.settings.loop_number),
        (6, ga, ra)
    );
    assert_eq!(r.settings.obstacles.lattice, "triangular");
    round_trip(&r, &dir, "lattice.json");
    // The cross-section's fields sit beside the others in `settings`.
    let section = ObstacleSource::section(Path::new("t.json"), 2.5, Spacing::MeanNearest, 0.7, 31);
    let r = PhaseReport::new(&d, &base, 10, 5, section, 0.25, overlays, 2, traj);
    round_trip(&r, &dir, "section.json");
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("section.json")).unwrap()).unwrap();
    assert_eq!(v["settings"]["lattice"], "amorphous");
    assert_eq!(v["settings"]["n_obstacles"], 31);
    assert_eq!(v["settings"]["spacing_from"], "mean nearest neighbour");
}

#[cfg(feature = "cli")]
#[test]
fn summary_and_run_gait_json_are_what_the_run_returned() {
    use tanglekit::ensemble::heads::{read_run_gait, HeadTracks};
    use tanglekit::output::sim::RunOptions;
    use tanglekit::sim::params::Params;
    use tanglekit::sim::run;
    let dir = scratch("reports-sim");
    let t =
        tanglekit::io::load_tangle(&fixture("eight_worms_sim.json"), &Default::default()).unwrap();
    let mut p = Params::tangling();
    p.steps = 120;
    p.frames = 2;
    let (sys, p, rep) = tanglekit::sim::scene::from_tangle(&t, &p, &Default::default()).unwrap();
    let out = dir.join("run");
    let opts = RunOptions {
        out: out.clone(),
        checkpoint_every: None,
        images: false,
        frame_files: false,
        progress: false,
    };
    let mut heads = HeadTracks::default();
    let summary =
        tanglekit::output::sim::run_to_dir(sys, &p, Some(&rep), "sim", &opts, &mut [&mut heads])
            .unwrap();
    let file = run::read_summary(&out.join("summary.json")).unwrap();
    assert_eq!(file, summary);
    assert_eq!(file.seeding.as_ref(), Some(&rep));
    assert_eq!((file.steps, file.status.as_str()), (120, "finished"));
    round_trip(&file, &dir, "summary.json");
    let g = read_run_gait(&out.join("gait.json")).unwrap();
    assert_eq!(g.method, "likelihood");
    round_trip(&g, &dir, "gait.json");

    // A run's gait.json is not fit-gait's: phase-diagram says so instead of failing on
    // a missing key.
    let e = tanglekit_fails(&[
        "phase-diagram",
        "--gamma",
        "0.5:1:2",
        "--loop-number",
        "1:2:2",
        "--samples",
        "4",
        "--gaits",
        s(&out.join("gait.json")),
        "--out",
        s(&dir.join("phase")),
    ]);
    assert!(
        e.contains(
            "gait.json is a 'tanglekit.run_gait' report; this reader takes 'tanglekit.gait'"
        ) && e.contains("tanglekit fit-gait"),
        "{e}"
    );
}

#[test]
fn ensemble_json_and_plan_json_round_trip_and_merge_reads_members_by_schema() {
    use tanglekit::ensemble::{self, EnsembleOptions, Plan, Shard};
    let dir = scratch("reports-ensemble");
    let plan_file = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("examples/plans/tiny.toml");
    let plan = Plan::read(&plan_file).unwrap();
    let out = dir.join("ens");
    let opts = EnsembleOptions {
        out: out.clone(),
        shard: Shard::ALL,
        jobs: 2,
        progress: false,
        pause_after_step: None,
    };
    ensemble::run(&plan, &opts).unwrap();
    let file = ensemble::read_report(&out.join("ensemble.json")).unwrap();
    assert_eq!(file, ensemble::merge(&out).unwrap());
    assert_eq!(file.n_members, 6);
    round_trip(&file, &dir, "ensemble.json");
    let recorded: Plan = read_report(&out.join("plan.json")).unwrap();
    assert_eq!(recorded, plan);
    round_trip(&plan, &dir, "plan.json");

    // A member's summary.json from before versioned reports: merge names the file and
    // says to rerun the member.
    let member = out.join("members").join(&plan.members[2].id);
    let summary = member.join("summary.json");
    let mut v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&summary).unwrap()).unwrap();
    v.as_object_mut().unwrap().remove("schema");
    std::fs::write(&summary, serde_json::to_string(&v).unwrap()).unwrap();
    let e = ensemble::merge(&out).unwrap_err().to_string();
    assert!(
        e.contains(&summary.display().to_string())
            && e.contains("no \"schema\" field")
            && e.contains("rerun the member"),
        "{e}"
    );
}

#[cfg(feature = "cli")]
#[test]
fn readers_name_the_file_what_they_found_and_what_they_read() {
    let dir = scratch("reports-versions");
    let (_, gait_json) = fitted_tracks(&dir, "2");
    let phase = |gaits: &Path| {
        tanglekit_fails(&[
            "phase-diagram",
            "--gamma",
            "0.5:1:2",
            "--loop-number",
            "1:2:2",
            "--samples",
            "4",
            "--gaits",
            s(gaits),
            "--out",
            s(&dir.join("phase")),
        ])
    };
    let newer = edited(&gait_json, &dir, "newer", |v| v["version"] = 3.into());
    let e = phase(&newer);
    assert!(
        e.contains(&newer.display().to_string())
            && e.contains("gait.json has version 3; this tanglekit reads version 1")
            && e.contains("newer tanglekit"),
        "{e}"
    );
    let older = edited(&gait_json, &dir, "older", |v| {
        v.as_object_mut().unwrap().remove("schema");
    });
    let e = phase(&older);
    assert!(
        e.contains("gait.json has no \"schema\" field") && e.contains("rerun `tanglekit fit-gait`"),
        "{e}"
    );
    let cut = edited(&gait_json, &dir, "cut", |v| {
        v.as_object_mut().unwrap().remove("tracks");
    });
    let e = phase(&cut);
    assert!(
        e.contains("does not match tanglekit.gait version 1")
            && e.contains("missing field `tracks`"),
        "{e}"
    );
    // The same checks guard every report, e.g. analysis.json.
    let out = dir.join("an");
    tanglekit(&[
        "analyze",
        s(&fixture("example_tangle.json")),
        "--out",
        s(&out),
    ]);
    let old = edited(&out.join("analysis.json"), &dir, "an-old", |v| {
        v["version"] = 0.into()
    });
    let e = tanglekit::analysis::report::read_analysis_report(&old)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("analysis.json has version 0; this tanglekit reads version 1")
            && e.contains("rerun `tanglekit analyze`"),
        "{e}"
    );
}
