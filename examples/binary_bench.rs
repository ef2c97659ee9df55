//! Binary masks: worms separated from one foreground, against the truth.
//! `cargo run --release --example binary_bench -- [CASE ...] [--voxel F] [--noise]
//! [--labels] [--roughness F] [--holes F] [--speckle F] [--blur S]`
//!
//! Each tangle is voxelized at h/3 (or `--voxel F` x h) as a binary mask (every worm 1;
//! `--labels`: one label per worm) with the segmentation errors asked for (`--noise`:
//! roughness 0.1 and speckle 1e-4),
//! reconstructed without labels (worm radius estimated) and matched one to one to the
//! true worms ([`tanglekit::reconstruct::metrics::match_worms`]). A worm is recovered
//! when matched within 0.2 h RMS both ways and 5 % length (issue 9's rule). T_c is
//! the total contact link per worm at r = 1.25 h of truth and reconstruction (both at
//! the true h). Cases: `parallel`, `cross`, `hard`, `random`, `dense`, `ref21`, `sim8`
//! (tangles written by `tanglekit simulate` beforehand, see BENCHMARKS.md); default all
//! but `sim8`.

use std::path::PathBuf;
use std::time::Instant;
use tanglekit::io::{load_tangle, LoadOptions};
use tanglekit::reconstruct::{self, metrics, synth, ReconstructOptions, VoxelizeOptions};
use tanglekit::topology::{self, PairTableOptions};
use tanglekit::{Tangle, Worm, P3};

const H: f64 = 0.3;

fn load(p: &std::path::Path) -> Tangle {
    load_tangle(
        p,
        &LoadOptions {
            worm_radius: Some(H),
            frame: None,
        },
    )
    .expect("tangle")
}

fn line(a: P3, b: P3, n: usize) -> Vec<P3> {
    (0..=n)
        .map(|i| a + (b - a) * (i as f64 / n as f64))
        .collect()
}

fn tc(t: &Tangle) -> f64 {
    let table = topology::pair_table(
        t,
        1.25 * H,
        PairTableOptions {
            all_pairs: true,
            progress: false,
        },
    )
    .unwrap();
    topology::contact_summary(&table, 1.25 * H)
        .unwrap()
        .total_contact_link_per_worm
}

fn run(name: &str, t: &Tangle, vs: [f64; 3], noise: &VoxelizeOptions) {
    let v = reconstruct::voxelize(
        t,
        &VoxelizeOptions {
            voxel_size: vs,
            ..noise.clone()
        },
    )
    .unwrap();
    let vol = v.to_label_volume(name);
    if std::env::var_os("DEBUG").is_some() {
        dump(&vol);
    }
    let t0 = Instant::now();
    let mut ropts = ReconstructOptions::default();
    // Debugging overrides of the fit's settings (not part of the benchmark).
    let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f64>().ok());
    if let Some(r) = env("FIT_RADIUS") {
        ropts.centreline.worm_radius = Some(r);
    }
    if let Some(w) = env("FIT_SHELL") {
        ropts.centreline.shell_weight = w;
    }
    if let Some(c) = env("FIT_CORE") {
        ropts.centreline.core_fraction = c;
    }
    if let Some(c) = env("FIT_ITER") {
        ropts.centreline.iterations = c as usize;
    }
    if let Some(c) = env("FIT_SMOOTH") {
        ropts.centreline.smooth = c;
    }
    let (rec, diag) = reconstruct::reconstruct_labels(&vol, &ropts).unwrap();
    let secs = t0.elapsed().as_secs_f64();
    let rl: Vec<Vec<P3>> = rec.worms().iter().map(|w| w.points.clone()).collect();
    let tl: Vec<Vec<P3>> = t.worms().iter().map(|w| w.points.clone()).collect();
    let m = metrics::match_worms(&rl, &tl, H);
    let ok = m
        .iter()
        .flatten()
        .filter(|x| x.recovered(0.2, 0.05))
        .count();
    let rms: Vec<f64> = m
        .iter()
        .flatten()
        .map(|x| x.m.rms_rec_to_true.max(x.m.rms_true_to_rec))
        .collect();
    let worst = rms.iter().cloned().fold(0.0, f64::max);
    let mut srt = rms.clone();
    srt.sort_by(|a, b| a.total_cmp(b));
    let med = srt.get(srt.len() / 2).copied().unwrap_or(f64::NAN);
    let wlen = m
        .iter()
        .flatten()
        .map(|x| x.m.length_error.abs())
        .fold(0.0, f64::max);
    let mut r2 = rec.clone();
    r2.set_worm_radius(Some(H)).unwrap();
    let (tt, tr) = (tc(t), tc(&r2));
    println!(
        "{name:10} {:>4}x{:>4}x{:>4} comps {:>3} true {:>3} found {:>3} recovered {:>3} ({:5.1} %)  rms median {med:.3} worst {worst:.3} h  |dL| worst {:5.1} %  T_c {tt:.3} -> {tr:.3} ({})  {secs:.2} s",
        v.dims[0],
        v.dims[1],
        v.dims[2],
        diag.components.len(),
        t.n_worms(),
        rec.n_worms(),
        ok,
        100.0 * ok as f64 / t.n_worms() as f64,
        100.0 * wlen,
        if tt > 0.05 {
            format!("{:+.1} %", 100.0 * (tr - tt) / tt)
        } else {
            format!("{:+.3}", tr - tt)
        },
    );
    if std::env::var_os("VERBOSE").is_some() {
        for (ti, x) in m.iter().enumerate() {
            match x {
                Some(x) => println!(
                    "   worm {ti:2} -> {:2}  rms {:.3}/{:.3} len {:+.3} cov {:.2}",
                    x.rec, x.m.rms_rec_to_true, x.m.rms_true_to_rec, x.m.length_error, x.m.coverage
                ),
                None => println!("   worm {ti:2} unmatched"),
            }
        }
        for l in &diag.labels {
            println!(
                "   label {} vox {} islands {} holes {} core {} frac {:.2} h {:.4} h_vol {:.4} pieces {}/{} len {:.3} len_vol {:.3} rms_ratio {:.3} gap {:.2}",
                l.label,
                l.n_voxels,
                l.island_voxels_removed,
                l.pinholes_filled,
                l.n_core_voxels,
                l.core_fraction_used,
                l.radius_used,
                l.radius_from_volume,
                l.pieces_chained,
                l.core_pieces,
                l.length,
                l.length_from_volume,
                l.rms_ratio,
                l.eigen_gap_ratio
            );
        }
        for w in &diag.warnings {
            println!("   warning: {w}");
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut cases: Vec<String> = Vec::new();
    let mut f = 1.0 / 3.0;
    let mut noise = VoxelizeOptions {
        binary: true,
        ..Default::default()
    };
    let mut i = 0;
    while i < args.len() {
        match args[i].as_str() {
            "--voxel" => {
                f = args[i + 1].parse().unwrap();
                i += 1;
            }
            "--noise" => {
                noise.roughness = 0.1;
                noise.speckle = 1e-4;
            }
            "--labels" => noise.binary = false,
            "--roughness" | "--holes" | "--speckle" | "--blur" => {
                let x: f64 = args[i + 1].parse().unwrap();
                match args[i].as_str() {
                    "--roughness" => noise.roughness = x,
                    "--holes" => noise.holes = x,
                    "--speckle" => noise.speckle = x,
                    _ => noise.blur = x,
                }
                i += 1;
            }
            c => cases.push(c.to_string()),
        }
        i += 1;
    }
    if cases.is_empty() {
        cases = ["parallel", "cross", "hard", "random", "dense", "ref21"]
            .map(String::from)
            .to_vec();
    }
    let vs = [f * H; 3];
    let refdir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/reference");
    for c in &cases {
        match c.as_str() {
            "parallel" => {
                let a = line(P3::new(0.0, 0.0, 0.0), P3::new(30.0 * H, 0.0, 0.0), 60);
                let b = line(
                    P3::new(3.0 * H, 2.1 * H, 0.0),
                    P3::new(33.0 * H, 2.1 * H, 0.0),
                    60,
                );
                let t = Tangle::new(vec![Worm::new(0, a), Worm::new(1, b)], Some(H), "mm").unwrap();
                run("parallel", &t, vs, &noise);
            }
            "cross" => {
                let mut worms = Vec::new();
                for (k, ang) in [90.0f64, 45.0, 25.0].iter().enumerate() {
                    let o = P3::new(0.0, 0.0, 40.0 * H * k as f64);
                    let d = P3::new(ang.to_radians().cos(), ang.to_radians().sin(), 0.0);
                    worms.push(Worm::new(
                        2 * k,
                        line(
                            o - P3::new(15.0 * H, 0.0, 0.0),
                            o + P3::new(15.0 * H, 0.0, 0.0),
                            60,
                        ),
                    ));
                    let o2 = o + P3::new(0.0, 0.0, 2.05 * H);
                    worms.push(Worm::new(
                        2 * k + 1,
                        line(o2 - d * 15.0 * H, o2 + d * 15.0 * H, 60),
                    ));
                }
                let t = Tangle::new(worms, Some(H), "mm").unwrap();
                run("cross", &t, vs, &noise);
            }
            "hard" => run("hard", &synth::hard_cases(H).unwrap(), vs, &noise),
            "random" => {
                for seed in [1u64, 2, 3] {
                    let t = synth::random_tangle(seed, 6, 40.0 * H, H).unwrap();
                    run(&format!("random{seed}"), &t, vs, &noise);
                }
            }
            "dense" => {
                for seed in [11u64, 12, 13] {
                    let t = synth::random_tangle_in(seed, 10, 40.0 * H, H, Some(14.0 * H)).unwrap();
                    run(&format!("dense{seed}"), &t, vs, &noise);
                }
            }
            "ref21" => run(
                "ref21",
                &load(&refdir.join("21_worms_tangled_IC.mat")),
                vs,
                &noise,
            ),
            "example" => {
                // The bundled example (h = 0.25) scaled so that its radius is H: the
                // same tangle in the units every other case is scored in.
                let ex = load_tangle(
                    &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/example_tangle.json"),
                    &LoadOptions::default(),
                )
                .expect("example tangle");
                let s = H / ex.worm_radius().expect("example radius");
                let worms = ex
                    .worms()
                    .iter()
                    .map(|w| Worm::new(w.id, w.points.iter().map(|p| p * s).collect()))
                    .collect();
                let t = Tangle::new(worms, Some(H), "mm").unwrap();
                run("example", &t, vs, &noise);
            }
            "sim8" => {
                for seed in [1, 2, 3] {
                    let p = PathBuf::from(format!("out/sim8_seed{seed}.json"));
                    if p.exists() {
                        run(&format!("sim8s{seed}"), &load(&p), vs, &noise);
                    } else {
                        println!("sim8: {} missing (see BENCHMARKS.md)", p.display());
                    }
                }
            }
            "sim8final" => {
                for seed in [2, 3] {
                    let p = PathBuf::from(format!("out/sim8_final{seed}.json"));
                    if p.exists() {
                        run(&format!("sim8f{seed}"), &load(&p), vs, &noise);
                    }
                }
            }
            other => panic!("unknown case {other}"),
        }
    }
}

/// Debug: the traces of each component (`DEBUG=1`).
#[allow(dead_code)]
fn dump(vol: &reconstruct::LabelVolume) {
    let grid = reconstruct::centreline::Grid { affine: vol.affine };
    for (ci, (_, vox)) in vol.labels.iter().enumerate() {
        let s = reconstruct::separate::separate(vox, &grid, ci, &Default::default());
        println!(
            "  comp {ci}: {} voxels, core {}, h {:.3}, strands {}, dropped {}, unassigned {}",
            vox.len(),
            s.n_core_voxels,
            s.radius_used,
            s.strands.len(),
            s.n_traces_dropped,
            s.unassigned_voxels
        );
        for st in &s.strands {
            let l: f64 = st.trace.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
            let (a, b) = (st.trace[0], st.trace[st.trace.len() - 1]);
            println!(
                "    len {:.2} h  {:?} -> {:?}  junctions {:?}",
                l / H,
                (a / H).map(|x| (x * 10.0).round() / 10.0).as_slice(),
                (b / H).map(|x| (x * 10.0).round() / 10.0).as_slice(),
                st.junctions
            );
        }
        for j in &s.junctions {
            println!(
                "    junction {} {} at {:?} angle {:.0}",
                j.id,
                j.kind,
                j.position.map(|x| (x / H * 10.0).round() / 10.0),
                j.angle_deg
            );
        }
    }
}
