//! Simulator throughput and accuracy benchmarks (results in BENCHMARKS.md).
//!
//! `cargo run --release --example sim_bench -- scenes`   8 / 30 worms (authors' files), generated 100
//! `cargo run --release --example sim_bench -- scaling`  generated scenes up to 1000 worms
//! `cargo run --release --example sim_bench -- dt`       dt against trajectory error, noise-free
//! `cargo run --release --example sim_bench -- tangling SEEDS STEPS [DT] [NAME=VALUE ...]`
//! `cargo run --release --example sim_bench -- untangling SEEDS STEPS [DT] [NAME=VALUE ...]`
//!   SEEDS is a count (seeds 1..=N) or a range A..B (inclusive); NAME=VALUE pairs
//!   override parameters by name, e.g. `contact_law=authors` or `d_b=0`.
//! `scenes` (both presets), `scaling` and `dt` also take NAME=VALUE overrides.
//! Thread count: RAYON_NUM_THREADS.

use std::path::PathBuf;
use std::time::Instant;
use tanglekit::sim::activity::Activity;
use tanglekit::sim::integrator::Stepper;
use tanglekit::sim::params::Params;
use tanglekit::sim::rod::RodSystem;
use tanglekit::sim::scene;
use tanglekit::Tangle;

fn reference(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/reference")
        .join(name)
}

fn load(name: &str) -> Tangle {
    tanglekit::io::load_tangle(&reference(name), &Default::default()).expect("reference file")
}

/// CPU time of all threads of this process (Linux `/proc/self/task/*/schedstat`), seconds.
fn cpu_seconds() -> f64 {
    let mut ns = 0u64;
    if let Ok(rd) = std::fs::read_dir("/proc/self/task") {
        for t in rd.flatten() {
            if let Ok(s) = std::fs::read_to_string(t.path().join("schedstat")) {
                ns += s
                    .split_whitespace()
                    .next()
                    .and_then(|v| v.parse::<u64>().ok())
                    .unwrap_or(0);
            }
        }
    }
    ns as f64 * 1e-9
}

/// Steps per second and vertex-steps per second over `steps` steps after `warm` warm-up steps.
fn throughput(t: &Tangle, p: &Params, warm: u64, steps: u64) -> (usize, f64, f64, f64, f64) {
    let (mut sys, p, _) = scene::from_tangle(t, p, &Default::default()).unwrap();
    let mut st = Stepper::new(&sys, &p).unwrap();
    let mut act = Activity::new(&sys, p.seed);
    for _ in 0..warm {
        st.step(&mut sys, &mut act).unwrap();
    }
    let s0 = st.stats.substeps;
    let c0 = cpu_seconds();
    let t0 = Instant::now();
    for _ in 0..steps {
        st.step(&mut sys, &mut act).unwrap();
    }
    let dt = t0.elapsed().as_secs_f64();
    let cpu = cpu_seconds() - c0;
    let sub = (st.stats.substeps - s0) as f64 / steps as f64;
    let vs = steps as f64 * sys.n_vertices() as f64;
    (sys.n_vertices(), steps as f64 / dt, vs / dt, vs / cpu, sub)
}

/// Smallest centreline distance between links of different worms among the contact
/// candidates (infinity if none).
fn min_interworm_distance(st: &Stepper, sys: &RodSystem) -> f64 {
    let mut m = f64::INFINITY;
    for &(i, j) in &st.contact_list().links {
        let (ri, rj) = (
            st.rod_topology().edge_rod[i as usize].0,
            st.rod_topology().edge_rod[j as usize].0,
        );
        if ri == rj {
            continue;
        }
        let (a, c) = (
            st.rod_topology().edge_v[i as usize] as usize,
            st.rod_topology().edge_v[j as usize] as usize,
        );
        m = m.min(tanglekit::topology::segment_segment_distance(
            &sys.x[a],
            &sys.x[a + 1],
            &sys.x[c],
            &sys.x[c + 1],
        ));
    }
    m
}

/// T_c at `frames` + 1 equally spaced times, and the pass-through diagnostics: the
/// smallest centreline distance between different worms seen (checked after every
/// step, so a crossing pushed through would show as a distance near 0)
/// and the fraction of checks at which some pair was closer than h (worms
/// interpenetrating by more than half their thickness: a crossing being pushed through).
/// Also T_c at the wider radius 1.5 h at the same times (contacts the 1.25 h threshold,
/// equal to the link-link reach, only just misses).
fn tc_series(t: &Tangle, p: &Params, frames: u64) -> (Vec<f64>, Vec<f64>, f64, f64) {
    let (mut sys, p, _) = scene::from_tangle(t, p, &Default::default()).unwrap();
    let mut st = Stepper::new(&sys, &p).unwrap();
    let mut act = Activity::new(&sys, p.seed);
    let r = p.heff_link * p.h;
    let tc = |sys: &RodSystem| -> (f64, f64) {
        let t = scene::to_tangle(sys, &p, "sim").unwrap();
        (
            tanglekit::sim::run::contact_link_at(&t, r).unwrap().0,
            tanglekit::sim::run::contact_link_at(&t, 1.5 * p.h)
                .unwrap()
                .0,
        )
    };
    let (a, b) = tc(&sys);
    let (mut out, mut wide) = (vec![a], vec![b]);
    let every = p.steps / frames;
    let (mut dmin, mut checks, mut deep) = (f64::INFINITY, 0u64, 0u64);
    while sys.step < p.steps {
        st.step(&mut sys, &mut act).unwrap();
        let d = min_interworm_distance(&st, &sys);
        dmin = dmin.min(d);
        checks += 1;
        if d < p.h {
            deep += 1;
        }
        if sys.step % every == 0 {
            let (a, b) = tc(&sys);
            out.push(a);
            wide.push(b);
        }
    }
    (out, wide, dmin / p.h, deep as f64 / checks.max(1) as f64)
}

/// `NAME=VALUE` arguments as a JSON object (values parsed as JSON, else strings).
fn overrides(args: &[String]) -> serde_json::Value {
    let mut m = serde_json::Map::new();
    for a in args {
        if let Some((k, v)) = a.split_once('=') {
            let val = serde_json::from_str(v).unwrap_or_else(|_| serde_json::Value::from(v));
            m.insert(k.to_string(), val);
        }
    }
    serde_json::Value::Object(m)
}

fn with_overrides(p: &Params, over: &serde_json::Value) -> Params {
    p.apply_value(over)
        .unwrap_or_else(|e| panic!("bad parameter override: {e}"))
}

fn main() {
    let all: Vec<String> = std::env::args().skip(1).collect();
    let over = overrides(&all);
    let args: Vec<String> = all.into_iter().filter(|a| !a.contains('=')).collect();
    if over.as_object().is_some_and(|m| !m.is_empty()) {
        println!("overrides: {over}");
    }
    let what = args.first().map(String::as_str).unwrap_or("scenes");
    println!("threads: {}", rayon::current_num_threads());
    match what {
        "scenes" => {
            let p = with_overrides(&Params::tangling(), &over);
            println!("| scene | vertices | steps/s (wall) | vertex-steps/s (wall) | vertex-steps per CPU-second | mean substeps |");
            println!("|---|---|---|---|---|---|");
            for (name, t) in [
                ("8_worms.mat", load("8_worms.mat")),
                ("30_worms.mat", load("30_worms.mat")),
                (
                    "generated 100",
                    scene::generated_tangle(100, 42, 0.3, 1).unwrap(),
                ),
            ] {
                let (n, sps, vps, cps, sub) = throughput(&t, &p, 500, 3000);
                println!("| {name} | {n} | {sps:.0} | {vps:.3e} | {cps:.3e} | {sub:.2} |");
            }
            let pu = with_overrides(&Params::untangling(), &over);
            let (n, sps, vps, cps, sub) =
                throughput(&load("21_worms_tangled_IC.mat"), &pu, 500, 3000);
            println!("| 21_worms_tangled_IC.mat (untangling, dt 5e-5) | {n} | {sps:.0} | {vps:.3e} | {cps:.3e} | {sub:.2} |");
        }
        "scaling" => {
            let p = with_overrides(&Params::tangling(), &over);
            println!("| worms | vertices | steps/s (wall) | vertex-steps/s (wall) | vertex-steps per CPU-second | mean substeps |");
            println!("|---|---|---|---|---|---|");
            for n in [10usize, 30, 100, 300, 1000] {
                let t = scene::generated_tangle(n, 42, 0.3, 2).unwrap();
                let steps = (600_000 / (n as u64 * 42)).clamp(200, 3000);
                let (nv, sps, vps, cps, sub) = throughput(&t, &p, 200, steps);
                println!(
                    "| {} | {nv} | {sps:.1} | {vps:.3e} | {cps:.3e} | {sub:.2} |",
                    t.n_worms()
                );
            }
        }
        "dt" => {
            // Noise-free, deterministic activity-free? No: activity on but noise off, same seed:
            // the head directions then follow the same telegraph path at every dt only if the
            // switches coincide, so switching is off (chirality huge) and D_R = D_F = 0.
            let mut p = with_overrides(&Params::tangling(), &over);
            p.d_b = 0.0;
            p.d_tw = 0.0;
            p.d_r = 0.0;
            p.d_f = 0.0;
            p.chirality = 1e12;
            let one_worm = {
                let full = load("8_worms.mat");
                Tangle::new(vec![full.worms()[0].clone()], None, "sim").unwrap()
            };
            for (label, t, t_end) in [
                ("one worm (no contacts), t = 0.05", one_worm, 0.05),
                (
                    "8_worms.mat (contacts), t = 0.02",
                    load("8_worms.mat"),
                    0.02,
                ),
                ("8_worms.mat (contacts), t = 0.1", load("8_worms.mat"), 0.1),
            ] {
                let run = |dt: f64| -> (RodSystem, f64) {
                    let mut q = p.clone();
                    q.dt = dt;
                    let (mut sys, q, _) = scene::from_tangle(&t, &q, &Default::default()).unwrap();
                    let mut st = Stepper::new(&sys, &q).unwrap();
                    let mut act = Activity::new(&sys, q.seed);
                    let n = (t_end / dt).round() as u64;
                    let t0 = Instant::now();
                    for _ in 0..n {
                        st.step(&mut sys, &mut act).unwrap();
                    }
                    (sys, t0.elapsed().as_secs_f64())
                };
                let (refsys, _) = run(6.25e-6);
                println!("\n{label}; reference dt = 6.25e-6");
                println!("| dt | wall s | max vertex error / h | rms vertex error / h |");
                println!("|---|---|---|---|");
                for dt in [2e-4, 1e-4, 5e-5, 2.5e-5, 1.25e-5] {
                    let (s, w) = run(dt);
                    let errs: Vec<f64> =
                        s.x.iter()
                            .zip(&refsys.x)
                            .map(|(a, b)| (a - b).norm() / p.h)
                            .collect();
                    let max = errs.iter().cloned().fold(0.0, f64::max);
                    let rms = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
                    println!("| {dt:.2e} | {w:.2} | {max:.3e} | {rms:.3e} |");
                }
            }
        }
        "tangling" | "untangling" => {
            let seed_arg = args.get(1).map(String::as_str).unwrap_or("5");
            let (first, last): (u64, u64) = match seed_arg.split_once("..") {
                Some((a, b)) => (
                    a.parse().expect("seed range"),
                    b.parse().expect("seed range"),
                ),
                None => (1, seed_arg.parse().expect("seed count")),
            };
            let steps: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(40_000);
            let (file, mut p) = if what == "tangling" {
                ("8_worms.mat", Params::tangling())
            } else {
                ("21_worms_tangled_IC.mat", Params::untangling())
            };
            p.steps = steps;
            if let Some(dt) = args.get(3).and_then(|s| s.parse::<f64>().ok()) {
                p.dt = dt;
            }
            p = with_overrides(&p, &over);
            let t = load(file);
            println!(
                "{what}: {file}, {steps} steps, T_c at r = 1.25 h every {} steps",
                steps / 20
            );
            let mut finals = Vec::new();
            let mut maxes = Vec::new();
            for seed in first..=last {
                p.seed = seed;
                let t0 = Instant::now();
                let (s, wide, dmin, deep) = tc_series(&t, &p, 20);
                let wmax = wide.iter().cloned().fold(0.0, f64::max);
                let whalf = wide[wide.len() / 2..].iter().sum::<f64>()
                    / (wide.len() - wide.len() / 2) as f64;
                let fin = *s.last().unwrap();
                let max = s.iter().cloned().fold(0.0, f64::max);
                finals.push(fin);
                maxes.push(max);
                println!(
                    "seed {seed}: T_c start {:.2}, max {max:.2}, final {fin:.2}  ({:.0} s)  closest worms {dmin:.2} h, closer than h at {:.1} % of checks  at r = 1.5 h: max {wmax:.2}, final {:.2}, second-half mean {whalf:.2}  series {:?}",
                    s[0],
                    t0.elapsed().as_secs_f64(),
                    100.0 * deep,
                    wide.last().unwrap(),
                    s.iter().map(|v| (v * 100.0).round() / 100.0).collect::<Vec<_>>()
                );
            }
            let mean = finals.iter().sum::<f64>() / finals.len() as f64;
            let sd = (finals.iter().map(|f| (f - mean).powi(2)).sum::<f64>()
                / (finals.len().max(2) - 1) as f64)
                .sqrt();
            let n = finals.len();
            let pass = maxes.iter().filter(|&&m| m > 1.5).count();
            let passing = if what == "tangling" {
                format!("; max T_c > 1.5 in {pass} of {n}")
            } else {
                String::new()
            };
            println!(
                "final T_c: mean {mean:.2}, sd {sd:.2} over {n} seeds (seeds {first}..={last}){passing}; contact_law {:?}, friction_pairs {:?}",
                p.contact_law, p.friction_pairs
            );
        }
        other => eprintln!("unknown benchmark '{other}'"),
    }
}
