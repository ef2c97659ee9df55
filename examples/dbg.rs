use tanglekit::reconstruct::{
    self, metrics, CentrelineOptions, ReconstructOptions, VoxelizeOptions,
};
fn main() {
    let h = 0.3;
    let t = tanglekit::io::load_tangle(
        std::path::Path::new("../shared/reference/8_worms.mat"),
        &tanglekit::io::LoadOptions {
            worm_radius: Some(h),
            frame: None,
        },
    )
    .unwrap();
    let t = tanglekit::Tangle::new(vec![t.worms[0].clone()], Some(h), "mm");
    let v = reconstruct::voxelize(
        &t,
        &VoxelizeOptions {
            voxel_size: [h / 3.0, h / 3.0, h],
            ..Default::default()
        },
    )
    .unwrap();
    let p = std::env::temp_dir().join("dbg.nii");
    v.write(&p).unwrap();
    let (rec, dg) = reconstruct::reconstruct_volume(
        &p,
        &ReconstructOptions {
            centreline: CentrelineOptions::default(),
            progress: false,
        },
    )
    .unwrap();
    println!("{}", serde_json::to_string(&dg.labels).unwrap());
    let r = &rec.worms[0].points;
    let tr = &t.worms[0].points;
    println!(
        "truth ends {:?} {:?}",
        tr[0].as_slice(),
        tr[tr.len() - 1].as_slice()
    );
    for (i, q) in r.iter().enumerate() {
        if i < 6 || i + 6 > r.len() || i % 20 == 0 {
            println!(
                "{i} {:?} d/h {:.3}",
                q.as_slice(),
                metrics::point_polyline(q, tr) / h
            );
        }
    }
}
