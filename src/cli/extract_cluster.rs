//! `tanglekit extract-cluster`: the largest cluster of touching worms, as a tangle file
//! that `simulate --from-tangle` starts from.

use super::TangleInput;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    #[command(flatten)]
    pub input: TangleInput,
    /// Output tangle (.json, .csv, .mat or .vtk)
    #[arg(long)]
    pub out: PathBuf,
    /// Contact radius r in the file's units: worms touch when their centrelines come
    /// closer than 2r (default h_eff = 1.25 h)
    #[arg(long)]
    pub contact_radius: Option<f64>,
}

pub fn run(a: &Args) -> anyhow::Result<()> {
    tanglekit::io::check_writable_format(&a.out)?;
    let t = a.input.load()?;
    let r = match (a.contact_radius, t.worm_radius()) {
        (Some(r), _) => r,
        (None, Some(h)) => tanglekit::topology::DEFAULT_CONTACT_FACTOR * h,
        (None, None) => anyhow::bail!(
            "{}: the file gives no worm radius, so the default contact radius 1.25 h is unknown; give --contact-radius R or --worm-radius H",
            a.input.file.display()
        ),
    };
    let (cluster, rep) = tanglekit::topology::largest_cluster(&t, r)?;
    tanglekit::io::save_tangle(&cluster, &a.out)?;
    println!(
        "{} of {} worms in the largest of {} clusters (sizes {:?}) at contact radius {r}; written to {}",
        rep.kept.len(),
        rep.n_worms_in,
        rep.n_clusters,
        &rep.cluster_sizes[..rep.cluster_sizes.len().min(8)],
        a.out.display()
    );
    Ok(())
}
