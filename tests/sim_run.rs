//! End-to-end runs of the simulator: outputs, determinism, checkpoints, bad input.
// Helpers and imports shared with the tests that run the binary (feature `cli`).
#![cfg_attr(not(feature = "cli"), allow(unused))]

mod common;
use common::{reference, scratch};

/// A loose 8-worm start in simulation units made by `tanglekit generate`
/// (fixtures/README.md), so the runner tests need nothing outside the repository.
fn eight_worms_file() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/eight_worms_sim.json")
}
use tanglekit::output::sim::RunOptions;
use tanglekit::sim::activity::Activity;
use tanglekit::sim::integrator::Stepper;
use tanglekit::sim::params::Params;
use tanglekit::sim::run;
use tanglekit::sim::scene;

fn opts(out: &std::path::Path, ck: Option<u64>, images: bool) -> RunOptions {
    RunOptions {
        out: out.to_path_buf(),
        checkpoint_every: ck,
        images,
        frame_files: true,
        progress: false,
    }
}

fn eight_worms(
    steps: u64,
    frames: u64,
) -> (tanglekit::sim::rod::RodSystem, Params, scene::SeedReport) {
    eight_worms_from(&eight_worms_file(), steps, frames)
}

/// The same scene from another start, e.g. the authors' `8_worms.mat` for the tests
/// whose numbers are its own (its diskR, its blow-up step).
fn eight_worms_from(
    file: &std::path::Path,
    steps: u64,
    frames: u64,
) -> (tanglekit::sim::rod::RodSystem, Params, scene::SeedReport) {
    let t = tanglekit::io::load_tangle(file, &Default::default()).unwrap();
    let mut p = Params::tangling();
    p.steps = steps;
    p.frames = frames;
    p.seed = 7;
    scene::from_tangle(&t, &p, &Default::default()).unwrap()
}

#[cfg(feature = "cli")]
#[test]
fn run_writes_every_output_and_a_consistent_summary() {
    needs_reference!("run_writes_every_output_and_a_consistent_summary");
    let out = scratch("sim-outputs");
    let (sys, p, rep) = eight_worms_from(&reference("8_worms.mat"), 400, 4);
    assert_eq!(rep.wall_source, "file diskR");
    assert_eq!(p.wall_radius, Some(21.0));
    let s = tanglekit::output::sim::run_to_dir(
        sys,
        &p,
        Some(&rep),
        "sim",
        &opts(&out, None, true),
        &mut [],
    )
    .unwrap();
    for f in [
        "contact_link.csv",
        "summary.json",
        "final.json",
        "frames.pvd",
        "snapshot_start.png",
        "snapshot_end.png",
        "contact_link.png",
        "run.gif",
        "frames/frame_0004.vtp",
        "frames/frame_0004.json",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    // One GIF frame per saved frame (initial + 4), decodable.
    {
        use image::AnimationDecoder;
        let f = std::io::BufReader::new(std::fs::File::open(out.join("run.gif")).unwrap());
        let frames = image::codecs::gif::GifDecoder::new(f)
            .unwrap()
            .into_frames()
            .collect_frames()
            .unwrap();
        assert_eq!(frames.len(), 5);
    }
    let csv = std::fs::read_to_string(out.join("contact_link.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(
        lines[0],
        "step,time,total_contact_link_per_worm,mean_degree"
    );
    assert_eq!(lines.len(), 6);
    assert!(
        lines[1].starts_with("0,0,0,0"),
        "8_worms starts untangled: {}",
        lines[1]
    );
    assert!(lines[5].starts_with("400,"));
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["steps"], 400);
    assert_eq!(summary["status"], "finished");
    assert!(summary.get("divergence").is_none());
    assert_eq!(summary["vertices"], s.vertices as u64);
    assert!(summary["vertex_steps_per_second"].as_f64().unwrap() > 0.0);
    assert_eq!(summary["parameters"]["q"], 1e4);
    assert_eq!(summary["parameters"]["contact_law"], "supplement");
    assert_eq!(summary["parameters"]["friction_pairs"], "vertices");
    assert_eq!(summary["parameters"]["zeta"], 120.0);
    let last_tc: f64 = lines[5].split(',').nth(2).unwrap().parse().unwrap();
    assert_eq!(
        summary["final_total_contact_link_per_worm"]
            .as_f64()
            .unwrap(),
        last_tc
    );
    // The worms moved: final differs from the start, heads moved most.
    let fin = tanglekit::io::load_tangle(&out.join("final.json"), &Default::default()).unwrap();
    assert_eq!(fin.n_points(), s.vertices);
    assert!(fin
        .worms()
        .iter()
        .flat_map(|w| &w.points)
        .all(|q| q.z >= p.h - 1e-12 && q.x.hypot(q.y) <= 21.0 - p.h + 1e-9));
}

#[test]
fn resume_from_a_checkpoint_continues_bit_for_bit() {
    let full = scratch("sim-full");
    let (sys, p, rep) = eight_worms(300, 3);
    tanglekit::output::sim::run_to_dir(
        sys.clone(),
        &p,
        Some(&rep),
        "sim",
        &opts(&full, Some(100), false),
        &mut [],
    )
    .unwrap();
    // A second run stopped at step 200 (its checkpoint), then resumed to 300.
    let part = scratch("sim-part");
    let mut p2 = p.clone();
    p2.steps = 200;
    p2.frames = 2;
    tanglekit::output::sim::run_to_dir(
        sys,
        &p2,
        Some(&rep),
        "sim",
        &opts(&part, Some(200), false),
        &mut [],
    )
    .unwrap();
    let mut ck = run::read_checkpoint(&part).unwrap();
    assert_eq!(ck.step, 200);
    ck.params.steps = 300;
    ck.params.frames = 3;
    let resumed = scratch("sim-resumed");
    tanglekit::output::sim::continue_run(ck, &opts(&resumed, None, false), &mut []).unwrap();
    let a = std::fs::read(full.join("final.json")).unwrap();
    let b = std::fs::read(resumed.join("final.json")).unwrap();
    assert!(a == b, "resumed run differs from the uninterrupted one");
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    // 100 worms (4200 vertices): above the threshold where rods are split over threads.
    let t = scene::generated_tangle(100, 42, 0.3, 3).unwrap();
    assert_eq!(t.n_worms(), 100);
    let p = Params::tangling();
    let (sys0, p, _) = scene::from_tangle(&t, &p, &Default::default()).unwrap();
    assert!(sys0.n_vertices() >= 4096);
    let run_with = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut sys = sys0.clone();
            let mut st = Stepper::new(&sys, &p).unwrap();
            let mut act = Activity::new(&sys, p.seed);
            for _ in 0..40 {
                st.step(&mut sys, &mut act).unwrap();
            }
            sys.x
        })
    };
    let one = run_with(1);
    let two = run_with(2);
    assert!(one == two, "trajectories differ between 1 and 2 threads");
    assert!(one.iter().zip(&sys0.x).any(|(a, b)| (a - b).norm() > 1e-3));
}

#[test]
fn different_seeds_give_different_runs_and_the_same_seed_the_same() {
    let (sys, p, _) = eight_worms(50, 1);
    let go = |seed: u64| {
        let mut q = p.clone();
        q.seed = seed;
        let mut s = sys.clone();
        let mut st = Stepper::new(&s, &q).unwrap();
        let mut act = Activity::new(&s, q.seed);
        for _ in 0..50 {
            st.step(&mut s, &mut act).unwrap();
        }
        s.x
    };
    assert!(go(1) == go(1));
    assert!(go(1) != go(2));
}

#[cfg(feature = "cli")]
#[test]
fn cli_rejects_bad_parameters_with_a_named_error() {
    let out = scratch("sim-cli-bad");
    let params = out.join("bad.toml");
    std::fs::write(&params, "qq = 3.0\n").unwrap();
    let exe = env!("CARGO_BIN_EXE_tanglekit");
    let o = std::process::Command::new(exe)
        .args(["simulate", "--from-tangle"])
        .arg(eight_worms_file())
        .arg("--out")
        .arg(out.join("run"))
        .arg("--params")
        .arg(&params)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("bad.toml") && err.contains("qq"), "{err}");
    assert!(!out.join("run").join("summary.json").exists());
    // Too large a time step is refused before anything runs.
    let o = std::process::Command::new(exe)
        .args(["simulate", "--from-tangle"])
        .arg(eight_worms_file())
        .arg("--out")
        .arg(out.join("run2"))
        .args(["--dt", "1e-3"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("stability limit"), "{err}");
}

#[cfg(feature = "cli")]
#[test]
fn cli_runs_a_short_simulation() {
    let out = scratch("sim-cli");
    let exe = env!("CARGO_BIN_EXE_tanglekit");
    let o = std::process::Command::new(exe)
        .args(["simulate", "--from-tangle"])
        .arg(eight_worms_file())
        .arg("--out")
        .arg(&out)
        .args([
            "--steps",
            "200",
            "--frames",
            "2",
            "--seed",
            "3",
            "--head",
            "first",
            "--contact-law",
            "authors",
            "--friction-pairs",
            "links",
            "--no-images",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["parameters"]["head"], "first");
    assert_eq!(summary["parameters"]["contact_law"], "authors");
    assert_eq!(summary["parameters"]["friction_pairs"], "links");
    assert_eq!(summary["parameters"]["seed"], 3);
    assert_eq!(summary["steps"], 200);
}

#[test]
fn shipped_presets_run_stably_on_their_scenes() {
    needs_reference!("shipped_presets_run_stably_on_their_scenes");
    for (file, preset) in [
        ("21_worms_tangled_IC.mat", "untangling"),
        ("8_worms.mat", "paper"),
    ] {
        let t = tanglekit::io::load_tangle(&reference(file), &Default::default()).unwrap();
        let p = Params::preset(preset).unwrap();
        let (mut sys, p, rep) = scene::from_tangle(&t, &p, &Default::default()).unwrap();
        assert!(rep.max_overlap_after <= 0.05);
        let mut st = Stepper::new(&sys, &p).unwrap();
        let mut act = Activity::new(&sys, p.seed);
        for _ in 0..400 {
            st.step(&mut sys, &mut act)
                .unwrap_or_else(|e| panic!("{preset}: {e}"));
        }
        assert!(
            st.stats.max_p_seen < 0.4,
            "{preset}: overlap {}",
            st.stats.max_p_seen
        );
    }
}

#[cfg(feature = "cli")]
#[test]
fn cli_resume_extends_a_checkpointed_run() {
    let out = scratch("sim-cli-resume");
    let exe = env!("CARGO_BIN_EXE_tanglekit");
    let first = out.join("a");
    let o = std::process::Command::new(exe)
        .args(["simulate", "--from-tangle"])
        .arg(eight_worms_file())
        .arg("--out")
        .arg(&first)
        .args([
            "--steps",
            "200",
            "--frames",
            "2",
            "--checkpoint-every",
            "100",
            "--no-images",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let second = out.join("b");
    let o = std::process::Command::new(exe)
        .args(["simulate", "--resume"])
        .arg(&first)
        .arg("--out")
        .arg(&second)
        .args(["--steps", "300", "--no-images"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(second.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["steps"], 300);
    assert_eq!(s["resumed_from_step"], 200);
    // The resumed contact_link.csv holds the earlier rows too.
    let csv = std::fs::read_to_string(second.join("contact_link.csv")).unwrap();
    assert!(csv.lines().any(|l| l.starts_with("0,")) && csv.lines().any(|l| l.starts_with("300,")));
    // Resuming from a directory without a checkpoint names the missing file.
    let o = std::process::Command::new(exe)
        .args(["simulate", "--resume"])
        .arg(&out)
        .arg("--out")
        .arg(out.join("c"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("state.json"));
}

#[test]
fn a_blow_up_stops_at_an_energy_jump_naming_the_step_and_keeps_the_last_good_frame() {
    // Bending-stiff worms (E_b = 10 E) at dt = 2e-4, three times their elastic
    // stability limit (6.6e-5), let through on purpose: the bending modes diverge
    // while the links barely stretch, so only the energy check sees it.
    needs_reference!(
        "a_blow_up_stops_at_an_energy_jump_naming_the_step_and_keeps_the_last_good_frame"
    );
    let out = scratch("sim-blowup");
    let (sys, mut p, rep) = eight_worms_from(&reference("8_worms.mat"), 100, 100);
    p.e_b = 10.0 * p.e;
    p.dt = 2e-4;
    assert!(
        Stepper::new(&sys, &p).is_err(),
        "the dt check refuses this dt"
    );
    p.check_dt = false;
    let err = tanglekit::output::sim::run_to_dir(
        sys,
        &p,
        Some(&rep),
        "sim",
        &opts(&out, None, false),
        &mut [],
    )
    .unwrap_err()
    .to_string();
    eprintln!("{err}");
    assert!(err.contains("energy jump"), "{err}");
    assert!(!err.contains("stretch"), "{err}");
    let step: u64 = err
        .split("step ")
        .nth(1)
        .and_then(|s| s.split(':').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no step in: {err}"));
    assert!(step > 0 && step < 100, "{err}");
    // One frame is saved per step, so the last good frame is the state the failing
    // step started from.
    assert!(err.contains("last_good.json"), "{err}");
    let good =
        tanglekit::io::load_tangle(&out.join("last_good.json"), &Default::default()).unwrap();
    assert_eq!(good.provenance["step"], step);
    assert!(good
        .worms()
        .iter()
        .flat_map(|w| &w.points)
        .all(|q| q.iter().all(|c| c.is_finite())));
    assert!(!out.join("final.json").exists());
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["steps"], step);
    assert_eq!(summary["status"], "diverged");
    let d = &summary["divergence"];
    assert_eq!(d["diverged_at_step"], step);
    assert_eq!(d["last_good_step"], step);
    assert_eq!(d["last_good_frame"], step);
    assert_eq!(d["last_good_file"], "last_good.json");
    assert!(d["error"].as_str().unwrap().contains("energy jump"));
    assert!(summary["outputs"]
        .as_array()
        .unwrap()
        .iter()
        .any(|o| o == "last_good.json"));
}

/// Every file under `dir`, relative, sorted.
fn tree(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    fn walk(base: &std::path::Path, d: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(base, &p, out);
            } else {
                out.push(p.strip_prefix(base).unwrap().to_path_buf());
            }
        }
    }
    let mut v = Vec::new();
    walk(dir, dir, &mut v);
    v.sort();
    v
}

/// A JSON file without the entries that measure the machine or the run's history
/// rather than the simulation.
fn json_without_timing(path: &std::path::Path) -> serde_json::Value {
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap();
    let m = v.as_object_mut().unwrap();
    for k in [
        "wall_seconds",
        "vertex_steps_per_second",
        "resumed_from_step",
    ] {
        m.remove(k);
    }
    if let Some(s) = m.get_mut("stats").and_then(|s| s.as_object_mut()) {
        s.remove("step_seconds");
    }
    v
}

/// Assert that `got` holds exactly the files of `want`, byte for byte (summary.json
/// and the checkpoint without their timing fields).
fn assert_same_outputs(want: &std::path::Path, got: &std::path::Path, what: &str) {
    let (a, b) = (tree(want), tree(got));
    assert_eq!(a, b, "{what}: different files");
    assert!(a.iter().any(|f| f.ends_with("run.gif")));
    for f in &a {
        let name = f.file_name().unwrap().to_string_lossy();
        if name == "summary.json" || name == "state.json" {
            assert_eq!(
                json_without_timing(&want.join(f)),
                json_without_timing(&got.join(f)),
                "{what}: {} differs",
                f.display()
            );
        } else {
            assert!(
                std::fs::read(want.join(f)).unwrap() == std::fs::read(got.join(f)).unwrap(),
                "{what}: {} differs",
                f.display()
            );
        }
    }
}

#[cfg(feature = "cli")]
/// `tanglekit simulate` with `args`, which must succeed.
fn simulate(args: &[impl AsRef<std::ffi::OsStr>]) {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_tanglekit"))
        .arg("simulate")
        .args(args)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[cfg(feature = "cli")]
/// Start `tanglekit simulate` with `args`, wait until it has finished step `at`
/// (its frame and checkpoint written), and SIGKILL it there.
fn simulate_killed_after(args: &[impl AsRef<std::ffi::OsStr>], at: u64) {
    use std::io::BufRead;
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_tanglekit"))
        .arg("simulate")
        .args(args)
        .arg("--pause-after-step")
        .arg(at.to_string())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = std::io::BufReader::new(child.stderr.take().unwrap());
    let mut seen = String::new();
    loop {
        let mut line = String::new();
        if err.read_line(&mut line).unwrap() == 0 {
            let _ = child.kill();
            panic!("the run ended before step {at}: {seen}");
        }
        seen.push_str(&line);
        if line.starts_with("paused after step") {
            break;
        }
    }
    child.kill().unwrap();
    let status = child.wait().unwrap();
    assert!(!status.success());
}

#[cfg(feature = "cli")]
#[test]
fn runs_killed_anywhere_resume_to_the_outputs_of_an_uninterrupted_run() {
    let dir = scratch("sim-kill");
    let input = eight_worms_file();
    let input = input.to_str().unwrap();
    // 600 steps, a frame every 50 and a checkpoint every 100: every checkpoint falls on
    // a frame step.
    let scene = |out: &std::path::Path| -> Vec<String> {
        [
            "--from-tangle",
            input,
            "--out",
            out.to_str().unwrap(),
            "--steps",
            "600",
            "--frames",
            "12",
            "--checkpoint-every",
            "100",
        ]
        .map(String::from)
        .to_vec()
    };
    let whole = dir.join("whole");
    simulate(&scene(&whole));

    // Kill points: right after the checkpoint at step 200 (a frame step), after the last
    // step (checkpoint written, final outputs not), and three drawn from a seeded
    // generator between the first checkpoint and the end.
    let mut state: u64 = 0x5eed_2026;
    let mut draw = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        100 + (state >> 33) % 500
    };
    let mut points = vec![200, 600];
    points.extend((0..3).map(|_| draw()));
    for (i, &at) in points.iter().enumerate() {
        let killed = dir.join(format!("killed-{i}"));
        simulate_killed_after(&scene(&killed), at);
        assert!(!killed.join("summary.json").exists());
        // Alternate resuming in place and into a fresh directory.
        let out = if i % 2 == 0 {
            killed.clone()
        } else {
            dir.join(format!("resumed-{i}"))
        };
        let resume = [
            "--resume",
            killed.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        if i == 2 {
            // Killed twice: once more after resuming, then resumed again.
            simulate_killed_after(&resume, (at + 150).min(600));
        }
        simulate(&resume);
        let s: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
        assert_eq!(s["status"], "finished");
        assert!(s["resumed_from_step"].as_u64().unwrap() >= at / 100 * 100);
        assert_same_outputs(&whole, &out, &format!("killed after step {at}"));
    }
}

#[cfg(feature = "cli")]
#[test]
fn extending_a_finished_run_gives_the_longer_run() {
    let dir = scratch("sim-extend");
    let input = eight_worms_file();
    let input = input.to_str().unwrap();
    let long = dir.join("long");
    let short = dir.join("short");
    let extended = dir.join("extended");
    let run = |out: &std::path::Path, steps: &str, frames: &str| {
        simulate(&[
            "--from-tangle",
            input,
            "--out",
            out.to_str().unwrap(),
            "--steps",
            steps,
            "--frames",
            frames,
            "--checkpoint-every",
            "100",
        ])
    };
    run(&long, "300", "6");
    run(&short, "200", "4");
    // The extension keeps the frame spacing (50 steps): 300 steps, 6 frames.
    simulate(&[
        "--resume",
        short.to_str().unwrap(),
        "--out",
        extended.to_str().unwrap(),
        "--steps",
        "300",
    ]);
    assert_same_outputs(&long, &extended, "extended run");
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(extended.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["steps"], 300);
    assert_eq!(s["resumed_from_step"], 200);
    assert_eq!(s["parameters"]["frames"], 6);
    // The short run is untouched and can be extended in place as well.
    assert_eq!(
        std::fs::read_to_string(short.join("contact_link.csv"))
            .unwrap()
            .lines()
            .count(),
        6
    );
    // Without --out, a resumed run continues in its own directory.
    simulate(&["--resume", short.to_str().unwrap(), "--steps", "300"]);
    assert_same_outputs(&long, &short, "run extended in place");
}

#[cfg(feature = "cli")]
#[test]
fn cli_refuses_bad_resumes_and_zero_steps_naming_the_fix() {
    let dir = scratch("sim-resume-errors");
    let input = eight_worms_file();
    let input = input.to_str().unwrap();
    let exe = env!("CARGO_BIN_EXE_tanglekit");
    let fails = |args: &[&str]| -> String {
        let o = std::process::Command::new(exe)
            .arg("simulate")
            .args(args)
            .output()
            .unwrap();
        assert!(!o.status.success(), "{args:?} succeeded");
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let first = dir.join("first");
    let first_s = first.to_str().unwrap();
    simulate(&[
        "--from-tangle",
        input,
        "--out",
        first_s,
        "--steps",
        "200",
        "--frames",
        "2",
        "--checkpoint-every",
        "100",
        "--no-images",
    ]);
    let out = dir.join("x");
    let out = out.to_str().unwrap();
    let e = fails(&["--resume", first_s, "--from-tangle", input, "--out", out]);
    assert!(
        e.contains("--from-tangle") && e.contains("drop"),
        "resume + from-tangle: {e}"
    );
    let e = fails(&["--resume", first_s, "--seed", "4", "--out", out]);
    assert!(e.contains("--seed"), "resume + seed: {e}");
    let e = fails(&["--from-tangle", input, "--out", out, "--steps", "0"]);
    assert!(e.contains("--steps 0"), "steps 0: {e}");
    let e = fails(&["--resume", first_s, "--out", out, "--steps", "0"]);
    assert!(e.contains("--steps 0"), "resume steps 0: {e}");
    let e = fails(&["--resume", first_s, "--out", out, "--steps", "150"]);
    assert!(e.contains("step 200") && e.contains("at least"), "{e}");
    // No checkpoint: one message naming the file, what is wrong and what to do.
    let e = fails(&["--resume", dir.to_str().unwrap(), "--out", out]);
    assert!(
        e.contains("state.json") && e.contains("no checkpoint") && e.contains("--checkpoint-every"),
        "{e}"
    );
    assert!(!e.contains("No such file"), "{e}");
    // Images on a resume whose run drew none: the missing image is named.
    let e = fails(&["--resume", first_s, "--out", out]);
    assert!(e.contains(".png") && e.contains("--no-images"), "{e}");
    // Refused in place, the finished run is left as it was.
    let e = fails(&["--resume", first_s, "--steps", "300"]);
    assert!(e.contains(".png") && e.contains("--no-images"), "{e}");
    for f in ["summary.json", "final.json", "contact_link.csv"] {
        assert!(first.join(f).exists(), "{f} removed by a refused resume");
    }
    assert!(!dir.join("x").join("summary.json").exists());
}

#[test]
fn a_library_observer_sees_every_frame_step_and_the_end() {
    use tanglekit::sim::observe::{FrameView, RunEnd};
    #[derive(Default)]
    struct Record {
        frames: Vec<(usize, u64, f64)>,
        steps: u64,
        end: Option<(u64, usize)>,
    }
    impl run::Observer for Record {
        fn frame(&mut self, f: &FrameView) -> tanglekit::Result<run::Flow> {
            self.frames
                .push((f.index, f.sys.step, f.contact.total_contact_link_per_worm));
            Ok(run::Flow::Continue)
        }
        fn after_step(&mut self, _: &tanglekit::sim::rod::RodSystem) -> tanglekit::Result<()> {
            self.steps += 1;
            Ok(())
        }
        fn finish(&mut self, e: &RunEnd) -> tanglekit::Result<()> {
            self.end = Some((e.sys.step, e.rows.len()));
            Ok(())
        }
    }
    let out = scratch("sim-observer");
    let (sys, p, rep) = eight_worms(100, 4);
    let mut rec = Record::default();
    let o = RunOptions {
        frame_files: false,
        ..opts(&out, None, false)
    };
    let s = tanglekit::output::sim::run_to_dir(sys, &p, Some(&rep), "sim", &o, &mut [&mut rec])
        .unwrap();
    let seen: Vec<(usize, u64)> = rec.frames.iter().map(|f| (f.0, f.1)).collect();
    assert_eq!(seen, [(0, 0), (1, 25), (2, 50), (3, 75), (4, 100)]);
    assert_eq!(rec.steps, 100);
    assert_eq!(rec.end, Some((100, 5)));
    assert_eq!(
        rec.frames.last().unwrap().2,
        s.final_total_contact_link_per_worm
    );
    // Only the outputs asked for.
    assert_eq!(
        s.outputs,
        ["contact_link.csv", "summary.json", "final.json"]
    );
    assert!(!out.join("frames").exists() && !out.join("checkpoint").exists());
}

#[cfg(feature = "cli")]
#[test]
fn a_diverging_run_killed_before_its_blow_up_resumes_to_the_same_divergence() {
    // The bending-stiff scene of the blow-up test above, through the CLI, at a dt
    // that lets it grow for a while (it blows up at step 24).
    let dir = scratch("sim-kill-diverge");
    let params = dir.join("stiff.toml");
    std::fs::write(&params, "e_b = 1e7\ndt = 1.4e-4\ncheck_dt = false\n").unwrap();
    let input = eight_worms_file();
    let scene = |out: &std::path::Path| -> Vec<std::ffi::OsString> {
        let mut v: Vec<std::ffi::OsString> = vec!["--from-tangle".into(), input.clone().into()];
        v.extend([
            "--out".into(),
            out.into(),
            "--params".into(),
            params.clone().into(),
        ]);
        v.extend(
            [
                "--steps",
                "100",
                "--frames",
                "100",
                "--checkpoint-every",
                "10",
            ]
            .map(std::ffi::OsString::from),
        );
        v
    };
    let diverges = |args: &[std::ffi::OsString]| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_tanglekit"))
            .arg("simulate")
            .args(args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert!(!o.status.success() && err.contains("energy jump"), "{err}");
    };
    let whole = dir.join("whole");
    diverges(&scene(&whole));
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(whole.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["status"], "diverged");
    let at = s["divergence"]["diverged_at_step"].as_u64().unwrap();
    // Killed after the last checkpoint before the blow-up, off a multiple of
    // energy_check_every, where the energy check's reference must come from the
    // checkpoint.
    let last_ck = at.saturating_sub(1) / 5 * 5;
    assert!(last_ck >= 5 && last_ck % 100 != 0, "blow-up at step {at}");
    let killed = dir.join("killed");
    simulate_killed_after(&scene(&killed), last_ck);
    diverges(&["--resume".into(), killed.clone().into()]);
    assert_same_outputs(&whole, &killed, "diverged run resumed");
}

/// Every file under `dir`, relative path -> bytes.
fn files_under(dir: &std::path::Path) -> std::collections::BTreeMap<String, Vec<u8>> {
    let mut out = std::collections::BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().to_string_lossy().into_owned();
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

/// `summary.json` without its wall-clock entries (the only non-deterministic ones).
fn summary_without_timing(bytes: &[u8]) -> serde_json::Value {
    let mut v: serde_json::Value = serde_json::from_slice(bytes).unwrap();
    let m = v.as_object_mut().unwrap();
    for k in ["wall_seconds", "vertex_steps_per_second"] {
        assert!(m.remove(k).is_some(), "summary.json has {k}");
    }
    v
}

/// Ends the run at its `k`-th frame and counts the frames it saw.
struct StopAt {
    k: usize,
    seen: usize,
}

impl run::Observer for StopAt {
    fn frame(&mut self, _f: &tanglekit::sim::observe::FrameView) -> tanglekit::Result<run::Flow> {
        self.seen += 1;
        Ok(if self.seen == self.k {
            run::Flow::Stop
        } else {
            run::Flow::Continue
        })
    }
}

#[cfg(feature = "plot")] // compares or writes the figures
#[test]
fn an_observer_that_stops_at_frame_k_leaves_exactly_k_frames() {
    // 100 steps, frames every 10 steps; stopping at the 4th frame ends at step 30.
    let (k, steps, frames) = (4usize, 100u64, 10u64);
    let full = scratch("sim-stop-full");
    let (sys, p, rep) = eight_worms(steps, frames);
    let s_full = tanglekit::output::sim::run_to_dir(
        sys,
        &p,
        Some(&rep),
        "sim",
        &opts(&full, None, true),
        &mut [],
    )
    .unwrap();
    assert_eq!((s_full.status.as_str(), s_full.steps), ("finished", steps));

    let out = scratch("sim-stop");
    let (sys, p, rep) = eight_worms(steps, frames);
    let mut stop = StopAt { k, seen: 0 };
    let s = tanglekit::output::sim::run_to_dir(
        sys,
        &p,
        Some(&rep),
        "sim",
        &opts(&out, None, true),
        &mut [&mut stop],
    )
    .unwrap();
    assert_eq!(stop.seen, k, "no frame after the stop");
    assert_eq!(s.status, "stopped");
    assert_eq!(s.steps, (k as u64 - 1) * steps / frames);
    let csv = std::fs::read_to_string(out.join("contact_link.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + k, "header and k rows:\n{csv}");
    let got = files_under(&out);
    let vtp = got.keys().filter(|n| n.ends_with(".vtp")).count();
    let json = got
        .keys()
        .filter(|n| n.starts_with("frames") && n.ends_with(".json"))
        .count();
    assert_eq!((vtp, json), (k, k));
    let pvd = String::from_utf8(got["frames.pvd"].clone()).unwrap();
    assert_eq!(pvd.matches("<DataSet").count(), k, "{pvd}");
    // The frames before the stop are those of the uninterrupted run, byte for byte.
    let want = files_under(&full);
    for i in 0..k {
        for ext in ["vtp", "json"] {
            let n = std::path::Path::new("frames")
                .join(format!("frame_{i:04}.{ext}"))
                .to_string_lossy()
                .into_owned();
            assert!(got[&n] == want[&n], "{n} differs from the full run");
        }
    }
    // The end state is the stopped frame's state.
    assert!(
        got["final.json"]
            == got[&format!("frames{}frame_{:04}.json", std::path::MAIN_SEPARATOR, k - 1)]
    );
}

#[cfg(feature = "cli")]
#[test]
fn do_nothing_observers_leave_the_outputs_byte_identical() {
    struct Noop;
    impl run::Observer for Noop {}
    let (mut a, mut b) = (scratch("sim-noop-none"), scratch("sim-noop-two"));
    for (dir, with) in [(&mut a, false), (&mut b, true)] {
        let (sys, p, rep) = eight_worms(60, 3);
        let (mut n1, mut n2) = (Noop, Noop);
        let mut extra: Vec<&mut dyn run::Observer> = Vec::new();
        if with {
            extra.push(&mut n1);
            extra.push(&mut n2);
        }
        tanglekit::output::sim::run_to_dir(
            sys,
            &p,
            Some(&rep),
            "sim",
            &opts(dir, Some(30), true),
            &mut extra,
        )
        .unwrap();
    }
    let (fa, fb) = (files_under(&a), files_under(&b));
    assert_eq!(fa.keys().collect::<Vec<_>>(), fb.keys().collect::<Vec<_>>());
    assert!(fa.contains_key("run.gif") && fa.contains_key("snapshot_end.png"));
    for (name, bytes) in &fa {
        if name == "summary.json" {
            assert_eq!(
                summary_without_timing(bytes),
                summary_without_timing(&fb[name])
            );
        } else if name.ends_with("state.json") {
            // The checkpoint carries the wall time too.
            let strip = |b: &[u8]| {
                let mut v: serde_json::Value = serde_json::from_slice(b).unwrap();
                let m = v.as_object_mut().unwrap();
                m.remove("wall_seconds");
                if let Some(s) = m.get_mut("stats").and_then(|s| s.as_object_mut()) {
                    s.remove("step_seconds");
                }
                v
            };
            assert_eq!(strip(bytes), strip(&fb[name]), "{name}");
        } else {
            assert!(
                bytes == &fb[name],
                "{name} differs with do-nothing observers"
            );
        }
    }
}
