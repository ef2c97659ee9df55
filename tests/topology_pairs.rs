//! The cell-grid pair table against brute force over all pairs.

use rand::Rng;
use tanglekit::topology::{self, PairTableOptions};
use tanglekit::{Tangle, Worm, P3};

/// Random persistent walks in a cube of side `box_side`, plus pairs of crossing straight
/// worms whose gap is just inside and just outside `gap`.
fn random_tangle(seed: u64, n: usize, points: usize, box_side: f64, gap: f64) -> Tangle {
    let mut rng = tanglekit::util::rng_for(seed, 0);
    let mut worms = Vec::new();
    for id in 0..n {
        let mut x = P3::new(
            rng.gen_range(0.0..box_side),
            rng.gen_range(0.0..box_side),
            rng.gen_range(0.0..box_side),
        );
        let mut dir = P3::new(
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
        )
        .normalize();
        let mut pts = vec![x];
        for _ in 1..points {
            let kick = P3::new(
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
            );
            dir = (dir + 0.6 * kick).normalize();
            x += 0.6 * dir;
            pts.push(x);
        }
        worms.push(Worm::new(id, pts));
    }
    // Crossing pairs at gap (1 -+ 1e-9): one in contact, one not.
    for (k, g) in [gap * (1.0 - 1e-9), gap * (1.0 + 1e-9), gap]
        .into_iter()
        .enumerate()
    {
        let base = P3::new(box_side + 5.0 + 10.0 * k as f64, 0.0, 0.0);
        let along = |d: P3, off: P3| -> Vec<P3> {
            (0..7)
                .map(|i| base + off + (i as f64 - 3.0) * 0.6 * d)
                .collect()
        };
        let id = worms.len();
        worms.push(Worm::new(id, along(P3::x(), P3::zeros())));
        worms.push(Worm::new(id + 1, along(P3::y(), P3::new(0.0, 0.0, g))));
    }
    Tangle::new(worms, Some(0.3), "sim").unwrap()
}

fn brute_records(t: &Tangle) -> Vec<(usize, usize, f64, f64)> {
    let mut out = Vec::new();
    for i in 0..t.n_worms() {
        for j in i + 1..t.n_worms() {
            let a = &t.worms()[i].points;
            let b = &t.worms()[j].points;
            out.push((
                i,
                j,
                topology::linking_number(a, b),
                topology::min_distance(a, b),
            ));
        }
    }
    out
}

#[test]
fn grid_candidates_equal_all_pairs_below_the_cutoff() {
    let r_max = 0.375;
    for (seed, n, side) in [(1, 60, 6.0), (2, 120, 8.0), (3, 30, 3.0)] {
        let t = random_tangle(seed, n, 25, side, 2.0 * r_max);
        let brute = brute_records(&t);
        let sparse = topology::pair_table(
            &t,
            r_max,
            PairTableOptions {
                all_pairs: false,
                progress: false,
            },
        )
        .unwrap();
        let dense = topology::pair_table(
            &t,
            r_max,
            PairTableOptions {
                all_pairs: true,
                progress: false,
            },
        )
        .unwrap();
        assert_eq!(dense.records.len(), brute.len());
        for (rec, b) in dense.records.iter().zip(&brute) {
            assert_eq!((rec.i, rec.j, rec.linking, rec.min_distance), *b);
        }
        let expect: Vec<_> = brute.iter().filter(|b| b.3 < 2.0 * r_max).collect();
        assert!(
            expect.len() > n / 2,
            "test tangle too sparse: {} pairs",
            expect.len()
        );
        assert!(
            brute
                .iter()
                .any(|b| b.3 >= 2.0 * r_max && b.3 < 2.0 * r_max * (1.0 + 1e-8)),
            "no pair just outside"
        );
        assert!(
            brute
                .iter()
                .any(|b| b.3 < 2.0 * r_max && b.3 > 2.0 * r_max * (1.0 - 1e-8)),
            "no pair just inside"
        );
        assert_eq!(sparse.records.len(), expect.len(), "seed {seed}");
        for (rec, b) in sparse.records.iter().zip(expect) {
            assert_eq!((rec.i, rec.j), (b.0, b.1));
            assert_eq!(rec.linking, b.2);
            assert!((rec.min_distance - b.3).abs() <= 1e-15 * b.3.max(1.0));
        }

        // Summaries: from the sparse table, against brute force over all pairs.
        for r in [0.25, 0.3, 0.375] {
            let s = topology::contact_summary(&sparse, r).unwrap();
            let nf = t.n_worms() as f64;
            let mut tc = 0.0;
            let mut deg = 0.0;
            let mut hist = Vec::new();
            for b in &brute {
                let c = if b.3 < 2.0 * r { b.2.abs() } else { 0.0 };
                tc += 2.0 * c / nf;
                if c >= 0.5 {
                    deg += 2.0 / nf;
                }
                if c > 0.0 {
                    hist.push(c);
                }
            }
            assert!(
                (s.total_contact_link_per_worm - tc).abs() < 1e-12,
                "{} vs {tc}",
                s.total_contact_link_per_worm
            );
            assert!((s.mean_degree - deg).abs() < 1e-12);
            assert_eq!(s.pair_contact_links, hist);
            let sweep = topology::radius_sweep(&sparse, &[r]).unwrap();
            assert_eq!(
                sweep[0].total_contact_link_per_worm,
                s.total_contact_link_per_worm
            );
            assert_eq!(sweep[0].mean_degree, s.mean_degree);
            let c = topology::contact_link_matrix(&sparse, r).unwrap();
            assert!((c.sum() / nf - tc).abs() < 1e-12);
            assert_eq!(c, topology::contact_link_matrix(&dense, r).unwrap());
        }
    }
}

#[test]
fn pair_table_does_not_depend_on_the_thread_count() {
    let t = random_tangle(9, 200, 30, 8.0, 0.75);
    let build = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                topology::pair_table(
                    &t,
                    0.375,
                    PairTableOptions {
                        all_pairs: false,
                        progress: false,
                    },
                )
                .unwrap()
            })
    };
    let one = build(1);
    assert!(one.records.len() > 100);
    assert_eq!(one, build(2));
    assert_eq!(one, build(5));
}

#[test]
fn dense_matrices_and_radius_limits() {
    let t = random_tangle(4, 20, 15, 3.0, 0.75);
    let sparse = topology::pair_table(
        &t,
        0.375,
        PairTableOptions {
            all_pairs: false,
            progress: false,
        },
    )
    .unwrap();
    let dense = topology::pair_table(
        &t,
        0.375,
        PairTableOptions {
            all_pairs: true,
            progress: false,
        },
    )
    .unwrap();
    // Sparse tables refuse what they cannot know.
    assert!(topology::linking_matrix(&sparse).is_err());
    assert!(topology::min_distance_matrix(&sparse).is_err());
    assert!(topology::contact_summary(&sparse, 0.5).is_err());
    assert!(topology::radius_sweep(&sparse, &[0.3, 0.4]).is_err());
    assert!(topology::contact_summary(&sparse, f64::NAN).is_err());
    assert!(topology::pair_table(&t, -1.0, PairTableOptions::default()).is_err());
    // A NaN point or a one-point worm cannot reach pair_table: the tangle refuses it.
    let mut worms = t.worms().to_vec();
    worms[3].points[2].y = f64::NAN;
    let e = t.clone().with_worms(worms.clone()).unwrap_err().to_string();
    assert!(e.contains("worm 3") && e.contains("point 2"), "{e}");
    worms[3].points[2].y = 0.0;
    worms[3].points.truncate(1);
    let e = t.clone().with_worms(worms).unwrap_err().to_string();
    assert!(e.contains("worm 3") && e.contains("1 points"), "{e}");
    // An all-pairs table answers any radius, and its matrices are symmetric with zero diagonal.
    let lk = topology::linking_matrix(&dense).unwrap();
    let md = topology::min_distance_matrix(&dense).unwrap();
    let n = t.n_worms();
    for i in 0..n {
        assert_eq!(lk[[i, i]], 0.0);
        assert_eq!(md[[i, i]], 0.0);
        for j in 0..n {
            assert_eq!(lk[[i, j]], lk[[j, i]]);
            if i != j {
                let a = &t.worms()[i].points;
                let b = &t.worms()[j].points;
                let (lo, hi) = (i.min(j), i.max(j));
                let exact = topology::min_distance(&t.worms()[lo].points, &t.worms()[hi].points);
                assert_eq!(md[[i, j]], exact);
                assert!((topology::min_distance(a, b) - exact).abs() < 1e-15);
                assert!((lk[[i, j]] - topology::linking_number(a, b)).abs() < 1e-12);
            }
        }
    }
    let big = topology::contact_summary(&dense, 100.0).unwrap();
    assert_eq!(big.contacts.len(), n * (n - 1) / 2);
    let a = topology::adjacency_matrix(&dense, 0.375).unwrap();
    let s = topology::contact_summary(&dense, 0.375).unwrap();
    assert_eq!(a.sum() / n as f64, s.mean_degree);
    // Components against a breadth-first search over the adjacency matrix.
    for r in [0.3, 0.375, 100.0] {
        let s = topology::contact_summary(&dense, r).unwrap();
        let a = topology::adjacency_matrix(&dense, r).unwrap();
        let mut seen = vec![false; n];
        let mut sizes = Vec::new();
        for start in 0..n {
            if seen[start] {
                continue;
            }
            let mut stack = vec![start];
            seen[start] = true;
            let mut size = 0;
            while let Some(w) = stack.pop() {
                size += 1;
                assert_eq!(s.component[w], sizes.len(), "r={r} worm {w}");
                for v in 0..n {
                    if a[[w, v]] > 0.0 && !seen[v] {
                        seen[v] = true;
                        stack.push(v);
                    }
                }
            }
            sizes.push(size);
        }
        assert_eq!(s.n_components, sizes.len());
        assert_eq!(s.largest_component, *sizes.iter().max().unwrap());
    }
    let cm = topology::contact_matrix(&dense, 0.375).unwrap();
    assert_eq!(cm.sum() as usize, 2 * s.contacts.len());
    assert_eq!(s.contact_degree.iter().sum::<usize>(), 2 * s.contacts.len());
}
