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
//! (tangles written by `tanglekit simulate` beforehand, see BENCHMARKS.md), `example`
//! (the bundled tangle scaled to h = 0.3) and `example-cli` (the bundled tangle at its
//! own h = 0.25, voxel 0.08333333, through a .nii.gz as the command line runs it);
//! default all but `sim8` and the examples. `--via-file`: every mask is written with
//! `tanglekit voxelize`'s writer and read back (float32 affine) instead of kept in
//! memory. `--sweep`: each case at voxel sizes h/2.9 .. h/3.1 by five grid phases,
//! through files, counting the runs below 85 %.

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

fn tc(t: &Tangle, h: f64) -> f64 {
    let table = topology::pair_table(
        t,
        1.25 * h,
        PairTableOptions {
            all_pairs: true,
            progress: false,
        },
    )
    .unwrap();
    topology::contact_summary(&table, 1.25 * h)
        .unwrap()
        .total_contact_link_per_worm
}

/// How a case is run: voxel size as a fraction of h (or in world units), and whether
/// the volume goes through a .nii.gz file as the command line's does.
#[derive(Clone, Copy)]
struct Setup {
    /// Voxel size in world units when set, else `frac` x h.
    voxel_world: Option<f64>,
    frac: f64,
    /// Written with the writer `tanglekit voxelize` uses and read back as
    /// `tanglekit reconstruct` reads it (float32 affine, gzip), instead of in memory.
    via_file: bool,
    /// Print nothing, return the count (sweeps).
    quiet: bool,
}

/// Recovered, true count; scored at the tangle's own h.
fn run(name: &str, t: &Tangle, setup: Setup, noise: &VoxelizeOptions) -> (usize, usize) {
    let h = t.worm_radius().expect("tangle with a worm radius");
    let vs = [setup.voxel_world.unwrap_or(setup.frac * h); 3];
    let v = reconstruct::voxelize(
        t,
        &VoxelizeOptions {
            voxel_size: vs,
            ..noise.clone()
        },
    )
    .unwrap();
    let vol = if setup.via_file {
        let dir = std::env::temp_dir().join(format!("binary_bench_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(format!("{name}.nii.gz"));
        v.write(&path).unwrap();
        let vol = reconstruct::read_labels(&path).unwrap();
        std::fs::remove_file(&path).ok();
        vol
    } else {
        v.to_label_volume(name)
    };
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
    let m = metrics::match_worms(&rl, &tl, h);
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
    if setup.quiet {
        return (ok, t.n_worms());
    }
    let mut r2 = rec.clone();
    r2.set_worm_radius(Some(h)).unwrap();
    let (tt, tr) = (tc(t, h), tc(&r2, h));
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
    (ok, t.n_worms())
}

/// The bundled example at its own h (0.25).
fn example_tangle() -> Tangle {
    load_tangle(
        &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/example_tangle.json"),
        &LoadOptions::default(),
    )
    .expect("example tangle")
}

/// `t` turned by `deg` about the axis `ax` through its centroid: the voxel lattice
/// then meets every worm at another phase. (Shifting a tangle does not: `voxelize`
/// puts the grid's origin at the tangle's bounding box.)
fn rotated(t: &Tangle, ax: P3, deg: f64) -> Tangle {
    let r =
        nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(ax), deg.to_radians());
    let all: Vec<P3> = t.worms().iter().flat_map(|w| w.points.clone()).collect();
    let c = all.iter().sum::<P3>() / all.len() as f64;
    let worms = t
        .worms()
        .iter()
        .map(|w| Worm::new(w.id, w.points.iter().map(|p| c + r * (p - c)).collect()))
        .collect();
    Tangle::new(worms, t.worm_radius(), "mm").unwrap()
}

/// Voxel sizes h/2.9 .. h/3.1 by grid phases (rotations of 0, 0.5, 1, 2 degrees about
/// x, y and z), every mask through a .nii.gz: how often a tangle falls below 85 %.
fn sweep(name: &str, t: &Tangle, noise: &VoxelizeOptions) {
    let mut below = 0;
    let mut runs = 0;
    let mut worst = 1.0f64;
    let mut total = (0, 0);
    for div in [2.9, 2.95, 3.0, 3.05, 3.1] {
        let mut row = format!("{name:10} h/{div:<4}");
        for (ax, deg) in [
            (P3::x(), 0.0),
            (P3::x(), 0.5),
            (P3::y(), 1.0),
            (P3::z(), 2.0),
            (P3::new(1.0, 1.0, 1.0), 1.0),
        ] {
            let tt = if deg == 0.0 {
                t.clone()
            } else {
                rotated(t, ax, deg)
            };
            let setup = Setup {
                voxel_world: None,
                frac: 1.0 / div,
                via_file: true,
                quiet: true,
            };
            let (ok, n) = run(name, &tt, setup, noise);
            let f = ok as f64 / n as f64;
            runs += 1;
            total.0 += ok;
            total.1 += n;
            worst = worst.min(f);
            if f < 0.85 {
                below += 1;
            }
            row += &format!("  {ok:>3}/{n}");
        }
        println!("{row}");
    }
    println!(
        "{name:10} sweep: {below} of {runs} runs below 85 %, worst {:.0} %, {}/{} worms recovered",
        100.0 * worst,
        total.0,
        total.1
    );
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut cases: Vec<String> = Vec::new();
    let mut f = 1.0 / 3.0;
    let mut via_file = false;
    let mut do_sweep = false;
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
            "--via-file" => via_file = true,
            "--sweep" => do_sweep = true,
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
    let setup = Setup {
        voxel_world: None,
        frac: f,
        via_file,
        quiet: false,
    };
    // Every case goes through `go`: one run, or the sweep.
    let go = |name: &str, t: &Tangle| {
        if do_sweep {
            sweep(name, t, &noise);
        } else {
            run(name, t, setup, &noise);
        }
    };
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
                go("parallel", &t);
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
                go("cross", &t);
            }
            "hard" => go("hard", &synth::hard_cases(H).unwrap()),
            "random" => {
                for seed in [1u64, 2, 3] {
                    let t = synth::random_tangle(seed, 6, 40.0 * H, H).unwrap();
                    go(&format!("random{seed}"), &t);
                }
            }
            "dense" => {
                for seed in [11u64, 12, 13] {
                    let t = synth::random_tangle_in(seed, 10, 40.0 * H, H, Some(14.0 * H)).unwrap();
                    go(&format!("dense{seed}"), &t);
                }
            }
            "ref21" => go("ref21", &load(&refdir.join("21_worms_tangled_IC.mat"))),
            "example-cli" => {
                // As a user runs it: `tanglekit voxelize fixtures/example_tangle.json
                // --voxel-size 0.08333333 --binary` then `tanglekit reconstruct`, at the
                // example's own h = 0.25 (BENCHMARKS.md).
                let ex = example_tangle();
                if do_sweep {
                    sweep("example-cli", &ex, &noise);
                } else {
                    let s = Setup {
                        voxel_world: Some(0.08333333),
                        via_file: true,
                        ..setup
                    };
                    run("example-cli", &ex, s, &noise);
                }
            }
            "example" => {
                // The bundled example (h = 0.25) scaled so that its radius is H: the
                // same tangle in the units every other case is scored in.
                let ex = example_tangle();
                let s = H / ex.worm_radius().expect("example radius");
                let worms = ex
                    .worms()
                    .iter()
                    .map(|w| Worm::new(w.id, w.points.iter().map(|p| p * s).collect()))
                    .collect();
                let t = Tangle::new(worms, Some(H), "mm").unwrap();
                go("example", &t);
            }
            "sim8" => {
                for seed in [1, 2, 3] {
                    let p = PathBuf::from(format!("out/sim8_seed{seed}.json"));
                    if p.exists() {
                        go(&format!("sim8s{seed}"), &load(&p));
                    } else {
                        println!("sim8: {} missing (see BENCHMARKS.md)", p.display());
                    }
                }
            }
            "sim8final" => {
                for seed in [2, 3] {
                    let p = PathBuf::from(format!("out/sim8_final{seed}.json"));
                    if p.exists() {
                        go(&format!("sim8f{seed}"), &load(&p));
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
