use tanglekit::meanfield::sde::*;
fn main() {
    let times = [1.0, 5.0, 25.0];
    for &(origins, spacing) in &[(1usize, 1.0), (16, 2.5), (32, 2.5), (64, 1.0)] {
        for &(g, d) in &[(0.5, 0.4), (0.1, 0.0), (2.0, 0.0)] {
            let mc = rotation_index_sq_windows(g, d, &times, 10_000, origins, spacing, 0.05, 1);
            for (t, (m, se)) in times.iter().zip(mc) {
                let e = rotation_index_sq(g, d, *t);
                println!(
                    "o {origins} sp {spacing} g {g} d {d} t {t}: rel {:+.4} relse {:.4} z {:.2}",
                    (m - e) / e,
                    se / e,
                    (m - e) / se
                );
            }
        }
    }
}
