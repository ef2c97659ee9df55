//! Linking numbers of analytic links drawn as polylines.

use tanglekit::topology::curves::{
    helix, helix_axis_linking, hopf_link, reversed, torus_link, whitehead_link,
};
use tanglekit::topology::{linking_number, min_distance};
use tanglekit::P3;

#[test]
fn hopf_link_has_unit_linking_number() {
    for n in [8, 64, 1000] {
        let [a, b] = hopf_link(n);
        let lk = linking_number(&a, &b);
        assert!((lk.abs() - 1.0).abs() < 1e-9, "n={n}: {lk}");
    }
}

#[test]
fn torus_links_2_2k_have_linking_number_k() {
    for k in 1..=6u32 {
        for n in [40 * k as usize, 400] {
            let [a, b] = torus_link(k, n, 2.0, 0.7);
            assert!(min_distance(&a, &b) > 0.1, "components must be disjoint");
            let lk = linking_number(&a, &b);
            assert!((lk.abs() - k as f64).abs() < 1e-9, "k={k} n={n}: {lk}");
            // symmetric in the two curves
            assert!((linking_number(&b, &a) - lk).abs() < 1e-9);
        }
    }
}

#[test]
fn whitehead_link_has_zero_linking_number_but_links_each_lobe() {
    let n = 600;
    let [fig8, ring] = whitehead_link(n);
    assert!(min_distance(&fig8, &ring) > 0.2);
    let lk = linking_number(&fig8, &ring);
    assert!(lk.abs() < 1e-9, "{lk}");
    // The figure-eight's lobes, closed through its crossing (a vertical segment at the origin),
    // are each linked once with the ring, with opposite signs: the link is not split.
    let lobe1: Vec<P3> = fig8[..=n / 2]
        .iter()
        .copied()
        .chain(std::iter::once(fig8[0]))
        .collect();
    let lobe2: Vec<P3> = fig8[n / 2..]
        .iter()
        .copied()
        .chain(std::iter::once(fig8[n / 2]))
        .collect();
    let l1 = linking_number(&lobe1, &ring);
    let l2 = linking_number(&lobe2, &ring);
    assert!(
        (l1.abs() - 1.0).abs() < 1e-9 && (l1 + l2).abs() < 1e-9,
        "{l1} {l2}"
    );
}

#[test]
fn reversing_either_orientation_flips_the_sign() {
    let [a, b] = torus_link(3, 300, 2.0, 0.7);
    let lk = linking_number(&a, &b);
    assert!((linking_number(&reversed(&a), &b) + lk).abs() < 1e-9);
    assert!((linking_number(&a, &reversed(&b)) + lk).abs() < 1e-9);
    assert!((linking_number(&reversed(&a), &reversed(&b)) - lk).abs() < 1e-9);
    // Open curves too, exactly (the per-pair formula is antisymmetric).
    let h = helix(1.0, 0.2, 0.0, 9.0, 50);
    let axis = vec![P3::new(0.0, 0.0, -1.0), P3::new(0.0, 0.0, 3.0)];
    let v = linking_number(&h, &axis);
    assert!(v.abs() > 0.3);
    assert!((linking_number(&reversed(&h), &axis) + v).abs() < 1e-13);
}

#[test]
fn open_helix_about_an_axis_converges_to_the_analytic_integral() {
    // 1.4 turns of a helix of radius 1 around an axis segment that ends inside it.
    let (r, c, t0, t1, z0, len) = (1.0, 0.3, -1.0, 7.8, -0.5, 2.0);
    let exact = helix_axis_linking(r, c, t0, t1, z0, len);
    let axis = vec![P3::new(0.0, 0.0, z0), P3::new(0.0, 0.0, z0 + len)];
    let mut errs = Vec::new();
    for n in [10, 20, 40, 80, 160, 320] {
        let lk = linking_number(&helix(r, c, t0, t1, n), &axis);
        errs.push((lk - exact).abs());
    }
    // Second order in the segment length: halving it divides the error by ~4.
    for w in errs.windows(2) {
        let ratio = w[0] / w[1];
        assert!((3.5..4.5).contains(&ratio), "{errs:?}");
    }
    assert!(errs[5] < 1e-4, "{errs:?}");
    // And the infinite-axis limit is the number of turns.
    let far = helix_axis_linking(r, c, 0.0, 2.0 * std::f64::consts::PI, -1e7, 2e7);
    assert!((far - 1.0).abs() < 1e-9, "{far}");
}

#[test]
fn two_open_arcs_converge_under_refinement() {
    // Two interlocking open arcs (three quarters of the Hopf circles).
    let arc = |n: usize, f: &dyn Fn(f64) -> P3| -> Vec<P3> {
        (0..=n).map(|i| f(4.7 * i as f64 / n as f64)).collect()
    };
    let lk = |n: usize| {
        let a = arc(n, &|u| P3::new(u.cos(), u.sin(), 0.0));
        let b = arc(n, &|u| P3::new(1.0 + (u + 1.0).cos(), 0.0, (u + 1.0).sin()));
        linking_number(&a, &b)
    };
    let reference = lk(4096);
    let errs: Vec<f64> = [16, 32, 64, 128]
        .iter()
        .map(|&n| (lk(n) - reference).abs())
        .collect();
    for w in errs.windows(2) {
        assert!(w[0] / w[1] > 3.0, "{errs:?}");
    }
    assert!(
        reference.abs() > 0.3 && reference.abs() < 1.0,
        "{reference}"
    );
}
