//! Closed-form checks of the rod simulator (supplement "Elastic model").

use tanglekit::sim::activity::Activity;
use tanglekit::sim::contact;
use tanglekit::sim::damping;
use tanglekit::sim::integrator::Stepper;
use tanglekit::sim::params::{FrictionPairs, Params};
use tanglekit::sim::rod::RodSystem;
use tanglekit::topology::segment_segment_distance;
use tanglekit::P3;

fn straight(n: usize, l: f64, origin: P3, dir: P3) -> Vec<P3> {
    (0..n).map(|i| origin + dir * (i as f64 * l)).collect()
}

/// Quiet conservative parameters: no damping, noise, activity, contact or floor.
fn quiet() -> Params {
    let mut p = Params::tangling().conservative();
    p.contact = false;
    p.floor = false;
    p
}

/// Period from the zero crossings of a sampled signal (linear interpolation).
fn period(samples: &[(f64, f64)]) -> f64 {
    let mut zs = Vec::new();
    for w in samples.windows(2) {
        let ((t0, a0), (t1, a1)) = (w[0], w[1]);
        if a0 != 0.0 && a0.signum() != a1.signum() {
            zs.push(t0 + (t1 - t0) * a0 / (a0 - a1));
        }
    }
    assert!(zs.len() >= 3, "too few zero crossings: {}", zs.len());
    2.0 * (zs[zs.len() - 1] - zs[0]) / (zs.len() - 1) as f64
}

#[test]
fn first_bending_mode_of_a_free_free_rod_matches_beam_theory() {
    let p = quiet();
    let n = 42;
    let l = 0.6;
    let len = l * (n - 1) as f64;
    let bl: f64 = 4.730_040_745;
    let beta = bl / len;
    let sigma = (bl.cosh() - bl.cos()) / (bl.sinh() - bl.sin());
    let phi = |s: f64| {
        (beta * s).cosh() + (beta * s).cos() - sigma * ((beta * s).sinh() + (beta * s).sin())
    };
    let rest = straight(n, l, P3::zeros(), P3::x());
    let mut sys = RodSystem::with_params(&[(0, rest.clone())], &p);
    for (i, x) in sys.x.iter_mut().enumerate() {
        x.y = 0.02 * phi(i as f64 * l);
    }
    sys.update_frames();
    let mut st = Stepper::new(&sys, &p).unwrap();
    let mut act = Activity::new(&sys, 1);
    let omega = bl * bl * (p.e_b * p.inertia_i() / (p.rho * p.area() * len.powi(4))).sqrt();
    let t_end = 2.2 * std::f64::consts::TAU / omega;
    let mut samples = Vec::new();
    while sys.time < t_end {
        st.step(&mut sys, &mut act).unwrap();
        let a: f64 = (0..n)
            .map(|i| sys.mass[i] * phi(i as f64 * l) * sys.x[i].y)
            .sum();
        samples.push((sys.time, a));
    }
    let measured = std::f64::consts::TAU / period(&samples);
    let rel = (measured - omega).abs() / omega;
    assert!(
        rel < 0.02,
        "bending omega {measured} vs beam theory {omega} ({:.2} %)",
        100.0 * rel
    );
}

#[test]
fn axial_mode_of_a_free_free_rod_matches_rod_theory() {
    let p = quiet();
    let n = 42;
    let l = 0.6;
    let len = l * (n - 1) as f64;
    let rest = straight(n, l, P3::zeros(), P3::x());
    let mut sys = RodSystem::with_params(&[(0, rest)], &p);
    let k = std::f64::consts::PI / len;
    for (i, x) in sys.x.iter_mut().enumerate() {
        x.x += 1e-3 * (k * i as f64 * l).cos();
    }
    sys.update_frames();
    let mut st = Stepper::new(&sys, &p).unwrap();
    let mut act = Activity::new(&sys, 1);
    let omega = k * (p.e / p.rho).sqrt();
    let t_end = 4.2 * std::f64::consts::TAU / omega;
    let mut samples = Vec::new();
    while sys.time < t_end {
        st.step(&mut sys, &mut act).unwrap();
        // Axial strain mode amplitude: length minus rest length of the first half.
        let a = (sys.x[0].x - sys.x[n - 1].x) + len;
        samples.push((sys.time, a));
    }
    let measured = std::f64::consts::TAU / period(&samples);
    let rel = (measured - omega).abs() / omega;
    assert!(
        rel < 0.02,
        "axial omega {measured} vs {omega} ({:.2} %)",
        100.0 * rel
    );
}

#[test]
fn conservative_rod_keeps_its_energy_over_ten_thousand_steps() {
    let p = quiet();
    let n = 30;
    let rest = straight(n, 0.6, P3::zeros(), P3::x());
    let mut sys = RodSystem::with_params(&[(0, rest)], &p);
    // Bend it out of plane and twist it, with some initial velocity.
    for (i, x) in sys.x.iter_mut().enumerate() {
        let s = i as f64 / (n - 1) as f64;
        x.y = 0.8 * (3.0 * s).sin();
        x.z = 0.5 * (5.0 * s).cos();
    }
    for (e, th) in sys.theta.iter_mut().enumerate() {
        *th = 0.4 * (e as f64 * 0.7).sin();
    }
    for (i, v) in sys.v.iter_mut().enumerate() {
        *v = P3::new(0.0, 0.0, 0.5 * (i as f64 * 0.3).cos());
    }
    sys.update_frames();
    let mut st = Stepper::new(&sys, &p).unwrap();
    let mut act = Activity::new(&sys, 1);
    let e0 = st.energies(&sys).total();
    let mut worst: f64 = 0.0;
    let mut kin_max: f64 = 0.0;
    for _ in 0..10_000 {
        st.step(&mut sys, &mut act).unwrap();
        let en = st.energies(&sys);
        kin_max = kin_max.max(en.kinetic);
        worst = worst.max((en.total() - e0).abs() / e0);
    }
    // The energy really moved between forms (not a rod at rest).
    assert!(kin_max > 0.3 * e0, "kinetic {kin_max} vs total {e0}");
    assert!(worst < 0.01, "energy drift {:.3} %", 100.0 * worst);
}

#[test]
fn twisted_straight_rod_relaxes_to_uniform_twist() {
    let mut p = Params::tangling();
    p.activity = false;
    p.d_b = 0.0;
    p.d_tw = 0.0;
    p.contact = false;
    p.floor = false;
    let n = 21;
    let rest = straight(n, 0.6, P3::new(0.0, 0.0, 1.0), P3::x());
    let mut sys = RodSystem::with_params(&[(0, rest)], &p);
    let ne = n - 1;
    let total = 2.0;
    for (e, th) in sys.theta.iter_mut().enumerate() {
        *th = 1.5 * (e as f64 * 1.3).sin();
    }
    sys.theta[0] = 0.0;
    sys.theta[ne - 1] = total;
    let mut st = Stepper::new(&sys, &p).unwrap();
    st.clamp_theta = vec![0, ne - 1];
    let mut act = Activity::new(&sys, 1);
    let spread = |s: &RodSystem| {
        let tw = s.twist_density(0);
        let mean = tw.iter().sum::<f64>() / tw.len() as f64;
        (
            mean,
            tw.iter().map(|t| (t - mean).abs()).fold(0.0, f64::max),
        )
    };
    let (_, s0) = spread(&sys);
    for _ in 0..20_000 {
        st.step(&mut sys, &mut act).unwrap();
    }
    let (mean, s1) = spread(&sys);
    let expect = total / (0.6 * (ne - 1) as f64);
    assert!(s0 > 1.0);
    assert!(
        (mean - expect).abs() < 1e-3 * expect,
        "mean twist {mean} vs {expect}"
    );
    assert!(s1 < 1e-3 * expect, "twist not uniform: spread {s1}");
    // Still straight.
    assert!(sys
        .x
        .iter()
        .all(|x| x.y.abs() < 1e-9 && (x.z - 1.0).abs() < 1e-9));
}

fn pressed_pair(crossing: bool, force: f64) -> (f64, f64) {
    let mut p = Params::tangling();
    p.activity = false;
    p.d_b = 0.0;
    p.d_tw = 0.0;
    p.floor = false;
    let n = 21;
    let gap = 2.5 * p.h;
    let a = straight(n, 0.6, P3::new(0.0, 0.0, 5.0), P3::x());
    let b = if crossing {
        straight(n, 0.6, P3::new(6.0, -6.0, 5.0 + gap), P3::y())
    } else {
        straight(n, 0.6, P3::new(0.0, 0.0, 5.0 + gap), P3::x())
    };
    let start: Vec<P3> = a.iter().chain(b.iter()).cloned().collect();
    let mut sys = RodSystem::with_params(&[(0, a), (1, b)], &p);
    let mut st = Stepper::new(&sys, &p).unwrap();
    let load = |scale: f64| -> Vec<P3> {
        (0..2 * n)
            .map(|i| {
                let sign = if i < n { 1.0 } else { -1.0 };
                if crossing && (i % n).abs_diff(n / 2) > 1 {
                    P3::zeros()
                } else {
                    P3::new(0.0, 0.0, sign * force * scale)
                }
            })
            .collect()
    };
    let mut act = Activity::new(&sys, 1);
    let h = p.h;
    let mut closest = f64::INFINITY;
    // Load ramped up over 3000 steps (a sudden load of this size would fling the rods
    // through each other within one step before any contact could act), then held.
    for k in 0..4000 {
        st.applied = load((k as f64 / 3000.0).min(1.0));
        st.step(&mut sys, &mut act).unwrap();
        // Rods pressed by loads fixed in direction are unstable to sliding and
        // scissoring off each other; as between guides, vertices move only along z.
        for ((x, v), x0) in sys.x.iter_mut().zip(sys.v.iter_mut()).zip(&start) {
            x.x = x0.x;
            x.y = x0.y;
            v.x = 0.0;
            v.y = 0.0;
        }
        for i in 0..n - 1 {
            for j in n..2 * n - 1 {
                let d =
                    segment_segment_distance(&sys.x[i], &sys.x[i + 1], &sys.x[j], &sys.x[j + 1]);
                closest = closest.min(d);
            }
        }
    }
    // Net contact force on the whole system.
    let mut f = vec![P3::zeros(); sys.n_vertices()];
    let topo = contact::RodTopology::new(&sys);
    let mut list = contact::ContactList::default();
    list.build(&sys, &topo, &p);
    let rep = contact::contact_forces(&sys, &topo, &list, &p, &mut f);
    assert!(rep.active > 0);
    let net: P3 = f.iter().sum();
    let scale: f64 = f.iter().map(|v| v.norm()).sum();
    assert!(scale > 0.0);
    (closest / h, net.norm() / scale)
}

#[test]
fn rods_pressed_together_stay_apart_and_contact_forces_cancel() {
    // Each rod pushed with the untangling head force q = 2e5 spread over its 21 vertices
    // (the strongest force in the authors' runs), then with 10 q.
    for scale in [1.0, 10.0] {
        let (d, net) = pressed_pair(false, scale * 2e5 / 21.0);
        eprintln!("parallel, {scale} q: closest {d:.3} h, net {net:.1e}");
        assert!(d > 1.5, "parallel rods came to {d} h");
        assert!(net < 1e-12, "net contact force {net}");
    }
    // Crossing rods, the middle three vertices of each pushed with q in total, then 5 q.
    for scale in [1.0, 5.0] {
        let (d, net) = pressed_pair(true, scale * 2e5 / 3.0);
        eprintln!("crossing, {scale} q: closest {d:.3} h, net {net:.1e}");
        assert!(d > 1.5, "crossing rods came to {d} h");
        assert!(net < 1e-12, "net contact force {net}");
    }
}

#[test]
fn a_worm_pulled_by_its_head_reaches_the_drag_limited_speed() {
    // Constant head force (no turning, no noise): the centre of mass ends at
    // v = q / (gamma A L), internal forces and viscosity cancelling in the sum.
    let mut p = Params::tangling();
    p.d_b = 0.0;
    p.d_tw = 0.0;
    p.d_r = 0.0;
    p.d_f = 0.0;
    p.alpha = 0.0;
    p.contact = false;
    p.floor = false;
    let n = 42;
    let rest = straight(n, 0.6, P3::new(0.0, 0.0, 1.0), P3::x());
    let mut sys = RodSystem::with_params(&[(0, rest)], &p);
    let mut st = Stepper::new(&sys, &p).unwrap();
    let mut act = Activity::new(&sys, 1);
    assert!(act.heads[0].theta.abs() < 1e-12, "head points along +x");
    for _ in 0..5000 {
        st.step(&mut sys, &mut act).unwrap();
    }
    let m: f64 = sys.mass.iter().sum();
    let vcm: P3 = sys
        .v
        .iter()
        .zip(&sys.mass)
        .map(|(v, mi)| v * *mi)
        .sum::<P3>()
        / m;
    let len = 0.6 * (n - 1) as f64;
    let expect = p.q / (p.gamma_d * p.area() * len);
    assert!(
        (vcm.x - expect).abs() < 1e-3 * expect,
        "{} vs {expect}",
        vcm.x
    );
    assert!(vcm.y.abs() < 1e-6 * expect && vcm.z.abs() < 1e-6 * expect);
    // Steady drag-limited towing: the tension falls linearly from q at the head, so the
    // strain of link k (from the tail) is q / (EA) times the drag share behind it.
    let ea = p.e * p.area();
    for k in 0..n - 1 {
        let s = (sys.x[k + 1] - sys.x[k]).norm() / 0.6 - 1.0;
        let behind = 0.3 + 0.6 * k as f64; // Voronoi length of vertices 0..=k
        let want = p.q * behind / len / ea;
        assert!(
            (s - want).abs() < 0.03 * p.q / ea,
            "link {k}: strain {s} vs {want}"
        );
    }
}

/// Two parallel rods a distance `d` apart, vertices facing each other, links of length
/// `l`, the first sliding along x at speed `u`, the second at rest. Returns the
/// translational friction force on every vertex under the given discretisation.
fn sliding_friction(fp: FrictionPairs, n: usize, l: f64, d: f64, u: f64) -> (Params, Vec<P3>) {
    let mut p = Params::tangling();
    p.friction_pairs = fp;
    let a = straight(n, l, P3::new(0.0, 0.0, 5.0), P3::x());
    let b = straight(n, l, P3::new(0.0, d, 5.0), P3::x());
    let mut sys = RodSystem::with_params(&[(0, a), (1, b)], &p);
    for v in sys.v[..n].iter_mut() {
        *v = P3::new(u, 0.0, 0.0);
    }
    let topo = contact::RodTopology::new(&sys);
    let mut list = contact::ContactList::default();
    list.build(&sys, &topo, &p);
    let (mut links, mut verts, mut cand) = (Vec::new(), Vec::new(), Vec::new());
    contact::friction_pairs(&sys, &topo, &list, &p, &mut links);
    contact::vertex_friction_pairs(&sys, &topo, &p, &links, &mut cand, &mut verts);
    let (mut f, mut dg) = (Vec::new(), Vec::new());
    damping::friction_forces(&sys, &p, &links, &verts, &mut f, &mut dg);
    (p, f)
}

#[test]
fn rods_sliding_in_contact_feel_the_closed_form_friction() {
    // Touching at 2h with links of 2h (the authors' spacing): only facing links are
    // within the link reach 2.5 h (the next ones are 2 sqrt(2) h apart).
    let (n, u) = (11, 0.7);
    let h = Params::tangling().h;
    let (l, d) = (2.0 * h, 2.0 * h);
    // Vertices: an interior vertex of the moving rod is coupled to the facing vertex
    // (distance d) and its two neighbours (sqrt(l^2 + d^2)), each with weight
    // zeta A ds ds' / |r|^2, ds = l; the Laplacian force is -sum w (v_a - v_b).
    let (p, f) = sliding_friction(FrictionPairs::Vertices, n, l, d, u);
    let za = p.zeta * p.area();
    let per_length = za * l * (1.0 / (d * d) + 2.0 / (l * l + d * d)) * u;
    for k in 1..n - 1 {
        let got = f[k] / l;
        assert!(
            (got - P3::new(-per_length, 0.0, 0.0)).norm() < 1e-9 * per_length,
            "vertex {k}: {got} against {per_length}"
        );
        // The resting rod is dragged along with the opposite force.
        assert!((f[n + k] + f[k]).norm() < 1e-9 * per_length);
    }
    let net: P3 = f.iter().sum();
    assert!(net.norm() < 1e-12 * per_length, "net friction {net}");
    // With l = d = 2h the closed form is zeta A u / h: twice the link-pair
    // discretisation, whose facing link pairs give zeta A l / d^2 u = zeta A u / (2h).
    assert!((per_length - za * u / h).abs() < 1e-9 * per_length);
    let (_, fl) = sliding_friction(FrictionPairs::Links, n, l, d, u);
    let link_per_length = za * l / (d * d) * u;
    for (k, fk) in fl.iter().enumerate().take(n - 1).skip(1) {
        let got = fk / l;
        assert!(
            (got - P3::new(-link_per_length, 0.0, 0.0)).norm() < 1e-9 * link_per_length,
            "links, vertex {k}: {got} against {link_per_length}"
        );
    }
    let net: P3 = fl.iter().sum();
    assert!(net.norm() < 1e-12 * link_per_length);
    // Rods moving together feel no friction; rods out of reach feel none either.
    let (_, far) = sliding_friction(FrictionPairs::Vertices, n, l, 2.6 * h, u);
    assert!(far.iter().all(|v| v.norm() == 0.0));
}

#[test]
fn stiff_vertex_friction_is_stable_and_damps_the_relative_sliding() {
    // zeta a million times the published value: the split implicit solve must not let
    // the kinetic energy or the relative velocity of two sliding rods grow.
    let (n, u) = (11, 0.7);
    let mut p = Params::tangling();
    p.zeta *= 1e6;
    p.gamma_d = 0.0;
    p.eta = 0.0;
    let h = p.h;
    let a = straight(n, 2.0 * h, P3::new(0.0, 0.0, 5.0), P3::x());
    let b = straight(n, 2.0 * h, P3::new(0.0, 2.0 * h, 5.0), P3::x());
    let mut sys = RodSystem::with_params(&[(0, a), (1, b)], &p);
    for v in sys.v[..n].iter_mut() {
        *v = P3::new(u, 0.0, 0.0);
    }
    let topo = contact::RodTopology::new(&sys);
    let mut list = contact::ContactList::default();
    list.build(&sys, &topo, &p);
    let (mut links, mut verts, mut cand) = (Vec::new(), Vec::new(), Vec::new());
    contact::friction_pairs(&sys, &topo, &list, &p, &mut links);
    contact::vertex_friction_pairs(&sys, &topo, &p, &links, &mut cand, &mut verts);
    let mut s = damping::DampingScratch::default();
    let ke = |sys: &RodSystem| -> f64 {
        sys.v
            .iter()
            .zip(&sys.mass)
            .map(|(v, m)| 0.5 * m * v.norm_squared())
            .sum()
    };
    let mut e = ke(&sys);
    for _ in 0..20 {
        damping::apply(&mut sys, &p, &links, &verts, p.dt, &mut s);
        let e1 = ke(&sys);
        assert!(e1 <= e * (1.0 + 1e-12), "kinetic energy grew: {e} -> {e1}");
        e = e1;
        for k in 0..n {
            let rel = sys.v[k].x - sys.v[n + k].x;
            assert!(rel.abs() <= u, "vertex {k}: relative {rel}");
        }
    }
    let rel = (0..n)
        .map(|k| (sys.v[k].x - sys.v[n + k].x).abs())
        .fold(0.0, f64::max);
    eprintln!("after 20 steps: max relative speed {rel:.2e} of {u}");
    assert!(rel < 1e-3 * u);
    assert!(e < 0.5 * 0.5 * u * u * sys.mass.iter().sum::<f64>());
}
