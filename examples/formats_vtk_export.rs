//! Export the bundled example tangle for ParaView: a `.vtk` with per-point arrays and a
//! small `.vtp` + `.pvd` time series (the tangle translated frame by frame).
//!
//! `cargo run --release --example formats_vtk_export -- OUT_DIR`
use std::path::PathBuf;
use tanglekit::io::vtk::{write_pvd, write_vtk, write_vtp};
use tanglekit::P3;

fn main() -> anyhow::Result<()> {
    let out = PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| "out/vtk".into()));
    tanglekit::io::ensure_dir(&out)?;
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let t = tanglekit::io::load_tangle(
        &root.join("fixtures/example_tangle.json"),
        &Default::default(),
    )?;
    // two simple per-point fields: height above the floor and arc-length fraction
    let height: Vec<Vec<f64>> = t
        .worms()
        .iter()
        .map(|w| w.points.iter().map(|p| p.z).collect())
        .collect();
    let frac: Vec<Vec<f64>> = t
        .worms()
        .iter()
        .map(|w| {
            (0..w.points.len())
                .map(|i| i as f64 / (w.points.len() - 1) as f64)
                .collect()
        })
        .collect();
    let arrays = [
        ("height", height.as_slice()),
        ("arc_fraction", frac.as_slice()),
    ];
    write_vtk(&out.join("tangle.vtk"), &t, &arrays)?;
    let mut names = Vec::new();
    for k in 0..4 {
        let f = t.map_points(|p| p + P3::new(0.5 * k as f64, 0.0, 0.0))?;
        let name = format!("frame_{k:04}.vtp");
        write_vtp(&out.join(&name), &f, &arrays)?;
        names.push((0.1 * k as f64, name));
    }
    let refs: Vec<(f64, &str)> = names.iter().map(|(t, n)| (*t, n.as_str())).collect();
    write_pvd(&out.join("series.pvd"), &refs)?;
    println!("wrote {}", out.display());
    Ok(())
}
