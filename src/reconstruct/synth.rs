//! Test tangles with known centrelines for the reconstruction round trip.
//!
//! [`hard_cases`] holds the geometries that break a naive diffusion map: a hairpin
//! whose two passes run side by side 2.2 h apart, a coil whose turns touch (pitch
//! 2.2 h), and two worms wound round each other at 2.1 h. [`random_tangle`] grows
//! self-avoiding persistent random walks (minimum distance between non-neighbouring
//! parts 2.2 h, like the authors' simulated tangles, whose closest self-contacts are
//! 2.16 h) from a seed.

use crate::error::Result;
use crate::tangle::{Tangle, Worm, P3};
use crate::util::rng_for;
use rand::Rng;
use rand_distr::StandardNormal;
use std::f64::consts::PI;

/// Hairpin, touching coil and a wound pair (plus a gently curved worm), radius h.
pub fn hard_cases(h: f64) -> Result<Tangle> {
    let mut worms = Vec::new();
    // Hairpin: out along +x, a U-turn of radius 1.1 h, back along -x 2.2 h away.
    let mut p = Vec::new();
    let ds = 0.25 * h;
    let n1 = (25.0 * h / ds) as usize;
    for i in 0..=n1 {
        p.push(P3::new(i as f64 * ds, 0.0, 0.0));
    }
    let r = 1.1 * h;
    let nu = 24;
    for i in 1..nu {
        let a = PI * i as f64 / nu as f64;
        p.push(P3::new(
            25.0 * h + r * a.sin(),
            r - r * a.cos(),
            0.3 * h * (a).sin(),
        ));
    }
    for i in 0..=((20.0 * h / ds) as usize) {
        p.push(P3::new(25.0 * h - i as f64 * ds, 2.0 * r, 0.0));
    }
    worms.push(Worm::new(0, p));
    // Coil: tail along +x, three helical turns about the x axis (radius 1.6 h, pitch
    // 2.2 h: neighbouring turns touch), tail.
    let mut p = Vec::new();
    let off = P3::new(0.0, 12.0 * h, 0.0);
    let rc = 1.6 * h;
    let pitch = 2.2 * h;
    for i in 0..=40 {
        p.push(off + P3::new(-10.0 * h + 10.0 * h * i as f64 / 40.0, 0.0, -rc));
    }
    let nt = 3.0;
    let m = 240;
    for i in 1..=m {
        let a = 2.0 * PI * nt * i as f64 / m as f64;
        p.push(off + P3::new(pitch * a / (2.0 * PI), rc * a.sin(), -rc * a.cos()));
    }
    let end = *p.last().expect("nonempty");
    for i in 1..=40 {
        p.push(end + P3::new(10.0 * h * i as f64 / 40.0, 0.0, 0.0));
    }
    worms.push(Worm::new(1, p));
    // Two worms wound round each other about the y axis, 2.1 h apart.
    let rw = 1.05 * h;
    let pw = 14.0 * h;
    for (k, phase) in [0.0, PI].into_iter().enumerate() {
        let p: Vec<P3> = (0..=200)
            .map(|i| {
                let y = 40.0 * h * i as f64 / 200.0;
                let a = 2.0 * PI * y / pw + phase;
                P3::new(-12.0 * h + rw * a.cos(), y - 5.0 * h, rw * a.sin())
            })
            .collect();
        worms.push(Worm::new(2 + k, p));
    }
    let mut t = Tangle::new(worms, Some(h), "mm")?;
    t.provenance
        .insert("generator".into(), "tanglekit synth::hard_cases".into());
    Ok(t)
}

fn gauss3(rng: &mut impl Rng) -> P3 {
    P3::new(
        rng.sample(StandardNormal),
        rng.sample(StandardNormal),
        rng.sample(StandardNormal),
    )
}

/// `n` self-avoiding persistent random walks of length `length` in a cube, radius h.
///
/// Curvature an Ornstein-Uhlenbeck process (correlation 3 h, RMS 1/(4 h)); steps of h / 2; every point keeps 2.2 h from every other
/// point except its own worm's last 6 h. Deterministic in `seed`.
pub fn random_tangle(seed: u64, n: usize, length: f64, h: f64) -> Result<Tangle> {
    random_tangle_in(seed, n, length, h, None)
}

/// [`random_tangle`] in a box of the given side (default: about 60 h^2 of box
/// cross-section per unit of worm length, a loose tangle).
pub fn random_tangle_in(
    seed: u64,
    n: usize,
    length: f64,
    h: f64,
    side: Option<f64>,
) -> Result<Tangle> {
    let step = 0.5 * h;
    let side = side.unwrap_or_else(|| (n as f64 * length * 60.0 * h * h).cbrt().max(length / 3.0));
    let dmin = 2.2 * h;
    let mut rng = rng_for(seed, 0);
    let mut all: Vec<(usize, usize, P3)> = Vec::new();
    let mut worms: Vec<Worm> = Vec::new();
    let steps = (length / step).round() as usize;
    let skip_recent = (6.0 * h / step) as usize;
    'worm: while worms.len() < n {
        for _restart in 0..200 {
            let wi = worms.len();
            let start = P3::new(
                rng.gen_range(0.0..side),
                rng.gen_range(0.0..side),
                rng.gen_range(0.0..side),
            );
            if all.iter().any(|(_, _, q)| (q - start).norm() < 2.0 * dmin) {
                continue;
            }
            let mut t = gauss3(&mut rng).normalize();
            // Curvature vector: an Ornstein-Uhlenbeck process along the worm with
            // correlation length 3 h and RMS curvature 1 / (4 h), kept normal to t,
            // so the worm bends smoothly as a real one does.
            let (lc, krms) = (3.0 * h, 0.25 / h);
            let mut kv = P3::zeros();
            let mut pts = vec![start];
            let mut ok = true;
            let mut failures = 0;
            while pts.len() <= steps {
                let cur = *pts.last().expect("nonempty");
                let mut placed = false;
                for _try in 0..30 {
                    let g = gauss3(&mut rng);
                    let mut nk = kv * (1.0 - step / lc) + g * (krms * (2.0 * step / lc).sqrt());
                    // Stay in the box: bend inward near the walls.
                    let centre = P3::repeat(side / 2.0);
                    let out = cur - centre;
                    if out.abs().max() > side / 2.0 {
                        nk -= out.normalize() * (2.0 * krms);
                    }
                    nk -= t * nk.dot(&t);
                    let nt = (t + nk * step).normalize();
                    let np = cur + nt * step;
                    let n_own = pts.len();
                    let clash = all.iter().any(|(_, _, q)| (q - np).norm() < dmin)
                        || pts[..n_own.saturating_sub(skip_recent)]
                            .iter()
                            .any(|q| (q - np).norm() < dmin);
                    if !clash {
                        t = nt;
                        kv = nk;
                        pts.push(np);
                        placed = true;
                        break;
                    }
                }
                if !placed {
                    // Back up 4 h and try another way.
                    failures += 1;
                    if failures > 100 {
                        ok = false;
                        break;
                    }
                    let keep = pts.len().saturating_sub(8).max(1);
                    pts.truncate(keep);
                    kv = P3::zeros();
                    if pts.len() >= 2 {
                        t = (pts[pts.len() - 1] - pts[pts.len() - 2]).normalize();
                    } else {
                        t = gauss3(&mut rng).normalize();
                    }
                }
            }
            if ok {
                for (pi, p) in pts.iter().enumerate() {
                    all.push((wi, pi, *p));
                }
                worms.push(Worm::new(wi, pts));
                continue 'worm;
            }
        }
        break;
    }
    let mut tangle = Tangle::new(worms, Some(h), "mm")?;
    tangle.provenance.insert(
        "generator".into(),
        format!("tanglekit synth::random_tangle seed {seed}").into(),
    );
    Ok(tangle)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::distance::point_segment_distance;

    fn min_separation(t: &Tangle, skip_arc: f64) -> f64 {
        let mut best = f64::INFINITY;
        for (a, wa) in t.worms().iter().enumerate() {
            for (b, wb) in t.worms().iter().enumerate().skip(a) {
                for (i, p) in wa.points.iter().enumerate() {
                    for (j, s) in wb.points.windows(2).enumerate() {
                        if a == b {
                            let arc: f64 = wa.points[i.min(j)..=i.max(j + 1)]
                                .windows(2)
                                .map(|w| (w[1] - w[0]).norm())
                                .sum();
                            if arc < skip_arc {
                                continue;
                            }
                        }
                        best = best.min(point_segment_distance(p, &s[0], &s[1]));
                    }
                }
            }
        }
        best
    }

    #[test]
    fn generated_tangles_have_the_promised_contacts() {
        let h = 0.3;
        let hc = hard_cases(h).unwrap();
        let s = min_separation(&hc, 8.0 * h) / h;
        assert!(
            (2.0..2.25).contains(&s),
            "hard cases closest approach {s} h"
        );
        let rt = random_tangle(5, 4, 40.0 * h, h).unwrap();
        assert_eq!(rt.n_worms(), 4);
        assert!(min_separation(&rt, 8.0 * h) / h > 2.0);
        assert_eq!(rt, random_tangle(5, 4, 40.0 * h, h).unwrap());
    }
}
