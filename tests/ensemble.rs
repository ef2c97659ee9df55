//! Ensembles: plan order and IDs, sharding and parallelism that leave the merged
//! files unchanged, skip and resume of members, SLURM's array variables, bad plans.
// Helpers and imports shared with the tests that run the binary (feature `cli`).
#![cfg_attr(not(feature = "cli"), allow(unused))]

mod common;
use common::scratch;
use std::path::{Path, PathBuf};
use tanglekit::ensemble::{self, EnsembleOptions, MemberOutcome, Plan, Shard};

fn tiny_plan() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("examples/plans/tiny.toml")
}

fn opts(out: &Path, shard: Shard, jobs: usize) -> EnsembleOptions {
    EnsembleOptions {
        out: out.to_path_buf(),
        shard,
        jobs,
        progress: false,
        pause_after_step: None,
    }
}

const MERGED: [&str; 4] = [
    "ensemble.csv",
    "ensemble.json",
    "ensemble_tc.png",
    "ensemble_phase.png",
];

fn assert_same_merge(a: &Path, b: &Path, what: &str) {
    for f in MERGED {
        let (x, y) = (
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
        );
        assert!(x == y, "{what}: {f} differs");
    }
}

#[test]
fn the_product_runs_in_key_order_with_readable_ids_and_each_members_parameters() {
    let plan = Plan::read(&tiny_plan()).unwrap();
    assert_eq!(plan.keys, ["alpha", "seed"]);
    let ids: Vec<&str> = plan.members.iter().map(|m| m.id.as_str()).collect();
    assert_eq!(
        ids,
        [
            "0000-alpha20-seed1",
            "0001-alpha20-seed2",
            "0002-alpha20-seed3",
            "0003-alpha40-seed1",
            "0004-alpha40-seed2",
            "0005-alpha40-seed3"
        ]
    );
    let p = plan.member_params(&plan.members[4]).unwrap();
    assert_eq!((p.alpha, p.seed, p.steps, p.frames), (40.0, 2, 300, 3));
    assert_eq!(plan.base.checkpoint_every, 100);
}

#[cfg(feature = "plot")] // compares or writes the figures
#[test]
fn merged_files_do_not_depend_on_sharding_or_jobs_and_hold_each_members_numbers() {
    let plan = Plan::read(&tiny_plan()).unwrap();
    let whole = scratch("ens-whole");
    let rep = ensemble::run(&plan, &opts(&whole, Shard::ALL, 2)).unwrap();
    assert!(rep.merged);
    assert_eq!(rep.members.len(), 6);
    assert!(rep.members.iter().all(|(_, o)| *o == MemberOutcome::Ran));

    let sharded = scratch("ens-sharded");
    for k in [2, 0] {
        let r = ensemble::run(&plan, &opts(&sharded, Shard { k, n: 3 }, 1)).unwrap();
        assert_eq!(r.members.len(), 2);
        assert!(!r.merged, "shard {k}/3 merged before shard 1 ran");
        assert!(!sharded.join("ensemble.csv").exists());
    }
    let err = ensemble::merge(&sharded).unwrap_err().to_string();
    assert!(
        err.contains("2 of 6 members not finished")
            && err.contains("0001-alpha20-seed2")
            && err.contains("0004-alpha40-seed2"),
        "{err}"
    );
    let r = ensemble::run(&plan, &opts(&sharded, Shard { k: 1, n: 3 }, 1)).unwrap();
    assert!(r.merged);
    assert_same_merge(&whole, &sharded, "3 shards on 1 job against 1 shard on 2");

    let csv = std::fs::read_to_string(whole.join("ensemble.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 7);
    assert!(lines[0].starts_with(
        "index,id,alpha,seed,status,steps,worms,contact_radius,final_total_contact_link_per_worm"
    ));
    let json: ensemble::EnsembleReport =
        serde_json::from_slice(&std::fs::read(whole.join("ensemble.json")).unwrap()).unwrap();
    assert_eq!(json.format, ensemble::ENSEMBLE_FORMAT);
    assert_eq!(json.n_members, 6);
    let mut finals = Vec::new();
    for m in &json.members {
        let dir = whole.join("members").join(&m.id);
        let s: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
        assert_eq!(
            s["final_total_contact_link_per_worm"].as_f64().unwrap(),
            m.final_total_contact_link_per_worm
        );
        assert_eq!(s["parameters"]["alpha"], m.values["alpha"]);
        assert_eq!(s["parameters"]["seed"], m.values["seed"]);
        assert_eq!(m.status, "finished");
        assert_eq!(m.steps, 300);
        assert_eq!(m.contact_link.len(), 4, "frames 0, 100, 200, 300");
        let peak = m
            .contact_link
            .iter()
            .map(|r| r.total_contact_link_per_worm)
            .fold(0.0, f64::max);
        assert_eq!(m.peak_total_contact_link_per_worm, peak);
        assert!(peak >= m.final_total_contact_link_per_worm);
        assert_eq!(m.tangled, m.final_total_contact_link_per_worm > 2.0);
        assert_eq!(
            m.contact_link[0].total_contact_link_per_worm, 0.0,
            "loose start"
        );
        finals.push(m.final_total_contact_link_per_worm);
    }
    // The members really differ (seeds and gaits reach the runs), and 300 steps
    // start to entangle the loose worms without tangling them.
    finals.sort_by(f64::total_cmp);
    finals.dedup();
    assert_eq!(finals.len(), 6, "{finals:?}");
    assert!(finals.iter().all(|&t| t > 0.1 && t < 2.0), "{finals:?}");
    assert_eq!(json.n_tangled, 0);

    // A rerun finds everything done and merges to the same bytes.
    let again = ensemble::run(&plan, &opts(&whole, Shard::ALL, 2)).unwrap();
    assert!(again
        .members
        .iter()
        .all(|(_, o)| *o == MemberOutcome::Skipped));
    assert_same_merge(&whole, &sharded, "rerun");
}

#[cfg(feature = "cli")]
#[test]
fn a_member_killed_mid_run_is_resumed_from_its_checkpoint_to_the_same_results() {
    let plan = Plan::read(&tiny_plan()).unwrap();
    let want = scratch("ens-resume-want");
    ensemble::run(&plan, &opts(&want, Shard::ALL, 2)).unwrap();

    // The ensemble killed after step 150 of its first member (checkpoint at 100 in
    // partial/), before the others started.
    let got = scratch("ens-resume-got");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_tanglekit"))
        .args(["ensemble", "run"])
        .arg(tiny_plan())
        .arg("--out")
        .arg(&got)
        .args(["--jobs", "1", "--shard", "0/1", "--pause-after-step", "150"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    {
        use std::io::BufRead;
        let mut err = std::io::BufReader::new(child.stderr.take().unwrap());
        let mut line = String::new();
        loop {
            line.clear();
            assert!(err.read_line(&mut line).unwrap() > 0, "the run ended early");
            if line.starts_with("paused after step 150") {
                break;
            }
        }
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(got
        .join("partial/0000-alpha20-seed1/checkpoint/state.json")
        .is_file());
    assert!(!got.join("members").exists());
    let r = ensemble::run(&plan, &opts(&got, Shard::ALL, 1)).unwrap();
    let outcome: Vec<MemberOutcome> = r.members.iter().map(|(_, o)| *o).collect();
    use MemberOutcome::{Ran, Resumed};
    assert_eq!(outcome, [Resumed, Ran, Ran, Ran, Ran, Ran]);
    assert!(!got.join("partial").exists());
    assert_same_merge(&want, &got, "resumed member");
    for f in [
        "contact_link.csv",
        "head_tracks.csv",
        "gait.json",
        "final.json",
    ] {
        let m = format!("members/0000-alpha20-seed1/{f}");
        assert_eq!(
            std::fs::read(want.join(&m)).unwrap(),
            std::fs::read(got.join(&m)).unwrap(),
            "{f}"
        );
    }
}

#[test]
fn shards_come_from_the_flag_or_slurms_array_variables() {
    assert_eq!(Shard::parse("2/4").unwrap(), Shard { k: 2, n: 4 });
    for bad in ["4/4", "1", "a/3", "0/0"] {
        let e = Shard::parse(bad).unwrap_err().to_string();
        assert!(
            e.contains(&format!("--shard {bad}")) && e.contains("K/N"),
            "{e}"
        );
    }
    let env = |pairs: &'static [(&'static str, &'static str)]| {
        move |k: &str| {
            pairs
                .iter()
                .find(|(n, _)| *n == k)
                .map(|(_, v)| v.to_string())
        }
    };
    assert_eq!(Shard::from_slurm(env(&[])).unwrap(), None);
    assert_eq!(
        Shard::from_slurm(env(&[
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_COUNT", "4")
        ]))
        .unwrap(),
        Some(Shard { k: 3, n: 4 })
    );
    // --array=1-4: ids 1..4 are shards 0..3 of 4.
    assert_eq!(
        Shard::from_slurm(env(&[
            ("SLURM_ARRAY_TASK_ID", "1"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_MAX", "4")
        ]))
        .unwrap(),
        Some(Shard { k: 0, n: 4 })
    );
    let e = Shard::from_slurm(env(&[("SLURM_ARRAY_TASK_ID", "1")]))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("SLURM_ARRAY_TASK_COUNT") && e.contains("--shard"),
        "{e}"
    );
}

#[cfg(feature = "plot")] // compares or writes the figures
#[test]
fn bad_plans_name_the_file_the_place_and_the_fix() {
    let dir = scratch("ens-bad");
    let fixture = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/eight_worms_sim.json");
    let head = format!(
        "[base]\nfrom_tangle = {:?}\nsteps = 10\n",
        fixture.display().to_string()
    );
    let cases: [(&str, String, &[&str]); 5] = [
        (
            "typo.toml",
            format!("{head}[vary]\nalpah = [1.0]\n"),
            &["member 0000-alpah1", "alpah"],
        ),
        (
            "type.toml",
            format!("{head}[vary]\nq = [\"big\"]\n"),
            &["member 0000-qbig", "'q'"],
        ),
        (
            "empty.toml",
            format!("{head}[vary]\nalpha = []\n"),
            &["[vary] alpha", "non-empty list"],
        ),
        (
            "basekey.toml",
            format!("{head}alpha = 3.0\n"),
            &["[base] alpha", "params = {"],
        ),
        (
            "nofile.toml",
            "[base]\nfrom_tangle = \"missing.json\"\n".into(),
            &["missing.json", "does not exist"],
        ),
    ];
    for (name, text, want) in cases {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        let e = Plan::read(&p).unwrap_err().to_string();
        assert!(e.starts_with(&p.display().to_string()), "{name}: {e}");
        for w in want {
            assert!(e.contains(w), "{name}: '{w}' not in {e}");
        }
    }
    // Another plan into a directory that holds one is refused.
    let out = scratch("ens-other-plan");
    let p1 = dir.join("one.toml");
    std::fs::write(&p1, format!("{head}[vary]\nseed = [1]\n")).unwrap();
    let p2 = dir.join("two.toml");
    std::fs::write(&p2, format!("{head}[vary]\nseed = [2]\n")).unwrap();
    ensemble::run(&Plan::read(&p1).unwrap(), &opts(&out, Shard::ALL, 1)).unwrap();
    let e = ensemble::run(&Plan::read(&p2).unwrap(), &opts(&out, Shard::ALL, 1))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("plan.json") && e.contains("another --out"),
        "{e}"
    );
}

#[cfg(feature = "cli")]
#[test]
fn the_cli_runs_and_merges_a_plan() {
    let out = scratch("ens-cli");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_tanglekit"))
        .args(["ensemble", "run"])
        .arg(tiny_plan())
        .arg("--out")
        .arg(&out)
        .args(["--shard", "1/2", "--jobs", "2"])
        .env_remove("SLURM_ARRAY_TASK_ID")
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(stdout.contains("shard 1/2: 3 members (3 run"), "{stdout}");
    assert!(out
        .join("members/0005-alpha40-seed3/summary.json")
        .is_file());
    assert!(!out.join("members/0004-alpha40-seed2").exists());
    let merge = std::process::Command::new(env!("CARGO_BIN_EXE_tanglekit"))
        .args(["ensemble", "merge"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(merge.status.code(), Some(1));
    let e = String::from_utf8_lossy(&merge.stderr);
    assert!(
        e.contains("3 of 6 members not finished") && e.contains("ensemble run"),
        "{e}"
    );
}

#[test]
fn the_shipped_fig4d_plans_give_large_and_small_gamma_at_one_r() {
    needs_reference!("the_shipped_fig4d_plans_give_large_and_small_gamma_at_one_r");
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let low = Plan::read(&root.join("examples/plans/fig4d_low_speed.toml")).unwrap();
    assert_eq!(low.members.len(), 6);
    assert_eq!(low.members[3].id, "0003-chirality2-seed1");
    let (small, large) = (
        low.member_params(&low.members[0]).unwrap(),
        low.member_params(&low.members[3]).unwrap(),
    );
    // Same speed and turning rate (so the same R); switching rates 16.7 x apart.
    assert_eq!((small.q, small.alpha), (large.q, large.alpha));
    assert!((small.lambda() / large.lambda() - 2.0 / 0.12).abs() < 1e-9);
    let start = tanglekit::io::load_tangle(
        low.member_tangle(&low.members[0]).as_ref().unwrap(),
        &Default::default(),
    )
    .unwrap();
    assert_eq!(start.n_worms(), 30);

    // The high-speed plan starts from the cluster the low-speed workflow writes; laid
    // out as in the repository, with a stand-in cluster.
    let dir = scratch("ens-fig4d");
    std::fs::create_dir_all(dir.join("examples/plans")).unwrap();
    std::fs::create_dir_all(dir.join("runs/fig4d")).unwrap();
    std::fs::copy(
        root.join("fixtures/eight_worms_sim.json"),
        dir.join("runs/fig4d/cluster.json"),
    )
    .unwrap();
    let text = std::fs::read_to_string(root.join("examples/plans/fig4d_high_speed.toml")).unwrap();
    let high = Plan::parse(&text, &dir.join("examples/plans/fig4d_high_speed.toml")).unwrap();
    let fast = high.member_params(&high.members[3]).unwrap();
    assert_eq!((fast.preset.as_str(), fast.chirality), ("untangling", 2.0));
    assert!(fast.alpha > 20.0 * large.alpha, "high speed turns faster");
}

#[test]
fn members_report_the_gait_measured_on_their_head_tracks() {
    // Loose worms without noise turn freely, so the fitted turning rate is near the
    // one driven: alpha = 10 pi against 20 pi, 4000 steps (0.4 time units, 2 to 4 turns
    // a worm). Measured: 36.7 and 65.5. (With the preset's rotational noise, D_R = 20,
    // the likelihood fit reads about twice the driven alpha on runs this short.)
    let dir = scratch("ens-gait");
    let fixture = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/eight_worms_sim.json");
    let plan = dir.join("gait.toml");
    std::fs::write(
        &plan,
        format!(
            "[base]\nfrom_tangle = {:?}\nsteps = 4000\nframes = 4\nimages = false\nframe_files = false\nparams = {{ d_r = 0.0, d_b = 0.0, d_tw = 0.0, d_f = 0.0 }}\n[vary]\nalpha = [31.41592653589793, 62.83185307179586]\n",
            fixture.display().to_string()
        ),
    )
    .unwrap();
    let out = dir.join("out");
    let rep = ensemble::run(&Plan::read(&plan).unwrap(), &opts(&out, Shard::ALL, 2)).unwrap();
    assert!(rep.merged);
    let json: ensemble::EnsembleReport =
        serde_json::from_slice(&std::fs::read(out.join("ensemble.json")).unwrap()).unwrap();
    for (m, alpha) in json
        .members
        .iter()
        .zip([10.0 * std::f64::consts::PI, 20.0 * std::f64::consts::PI])
    {
        let a = m.measured_alpha.expect("fitted");
        assert!(
            m.worms_fitted >= 6,
            "{}: {} of 8 worms fitted",
            m.id,
            m.worms_fitted
        );
        assert!(
            (a / alpha - 1.0).abs() < 0.25,
            "{}: measured alpha {a}, driven {alpha}",
            m.id
        );
        assert!(m.measured_speed.unwrap() > 0.0);
    }
    let head =
        std::fs::read_to_string(out.join("members/0000-alpha31.41592653589793/head_tracks.csv"))
            .unwrap();
    assert_eq!(head.lines().next(), Some("step,time,worm,x,y"));
}

#[cfg(feature = "cli")]
#[test]
fn members_are_placed_by_gamma_and_r_from_their_fit_and_the_spacing_of_their_frames() {
    // alpha = 2000 puts the SI's spacing window, 50/alpha to 100/alpha, at steps 250 to
    // 500 of a 500-step run (dt 1e-4), six of its ten saved frames.
    let dir = scratch("ens-phase");
    let fixture = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/eight_worms_sim.json");
    let plan = dir.join("phase.toml");
    std::fs::write(
        &plan,
        format!(
            "[base]\nfrom_tangle = {:?}\nsteps = 500\nframes = 10\nimages = false\nparams = {{ alpha = 2000.0 }}\n[vary]\nseed = [1, 2]\n",
            fixture.display().to_string()
        ),
    )
    .unwrap();
    let out = dir.join("out");
    let rep = ensemble::run(&Plan::read(&plan).unwrap(), &opts(&out, Shard::ALL, 2)).unwrap();
    assert!(rep.merged);
    let json = ensemble::read_report(&out.join("ensemble.json")).unwrap();
    let mut placed = 0;
    for m in &json.members {
        let d = out.join("members").join(&m.id);
        assert_eq!(m.driven_alpha, 2000.0);
        assert_eq!(m.spacing_window, [0.025, 0.05]);

        // l: the one-ended spacing (heads are the last vertices in this preset) of each
        // frame file in the window, computed here from the files.
        let mut ls = Vec::new();
        for (k, row) in m.contact_link.iter().enumerate() {
            if row.step >= 250 {
                let t = tanglekit::io::load_tangle(
                    &d.join(format!("frames/frame_{k:04}.json")),
                    &Default::default(),
                )
                .unwrap();
                ls.push(
                    tanglekit::geometry::spacing::tangle_spacing(&t)
                        .unwrap()
                        .spacing_last_end,
                );
            }
        }
        assert_eq!((ls.len(), m.spacing_frames), (6, 6), "{}", m.id);
        let l = ls.iter().sum::<f64>() / 6.0;
        let got = m.spacing.unwrap();
        assert!(
            (got / l - 1.0).abs() < 1e-12,
            "{}: l {got} against {l}",
            m.id
        );
        assert!(l > 1.0 && l < 10.0, "{}: l = {l} (worm radius 0.3)", m.id);
        assert_eq!(m.spacing_series.len(), 11, "every frame, 0 to 500 by 50");

        // gamma and R from the fitted medians of the member's gait.json.
        let g: serde_json::Value =
            serde_json::from_slice(&std::fs::read(d.join("gait.json")).unwrap()).unwrap();
        let (a, lam, v) = (
            g["median_alpha"].as_f64().unwrap(),
            g["median_lambda"].as_f64().unwrap(),
            g["median_speed"].as_f64().unwrap(),
        );
        let gamma = a / (2.0 * std::f64::consts::PI * lam);
        let r = v / (a * l);
        assert!((m.measured_gamma.unwrap() / gamma - 1.0).abs() < 1e-12);
        assert!((m.measured_loop_number.unwrap() / r - 1.0).abs() < 1e-9);
        assert!(m.phase_point().is_some());
        placed += 1;

        // The smoothed T_c(t): 5-point centred moving mean, shortened at the ends.
        let raw: Vec<f64> = m
            .contact_link
            .iter()
            .map(|r| r.total_contact_link_per_worm)
            .collect();
        let n = raw.len();
        let last3 = (raw[n - 3] + raw[n - 2] + raw[n - 1]) / 3.0;
        assert!((m.final_smoothed_total_contact_link_per_worm - last3).abs() < 1e-12);
        let mid = raw[3..8].iter().sum::<f64>() / 5.0;
        assert!((m.contact_link_smoothed[5] - mid).abs() < 1e-12);
        assert_eq!(m.tangled, m.final_total_contact_link_per_worm > 2.0);
    }
    assert_eq!(placed, 2);
    let csv = std::fs::read_to_string(out.join("ensemble.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    for col in [
        "final_total_contact_link_per_worm",
        "measured_gamma",
        "spacing",
        "measured_loop_number",
        "final_smoothed_total_contact_link_per_worm",
        "peak_smoothed_total_contact_link_per_worm",
    ] {
        assert!(header.contains(&col), "{col} missing from {header:?}");
    }
    for f in ["ensemble_tc.png", "ensemble_phase.png"] {
        let png = std::fs::read(out.join(f)).unwrap();
        assert!(png.starts_with(b"\x89PNG") && png.len() > 20_000, "{f}");
    }
}
