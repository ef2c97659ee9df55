//! Zero-phase low-pass filter for the paper's recipe.
//!
//! The paper smooths with MATLAB's `lowpass` (an FIR design with delay compensation),
//! giving the cut-off as a period (15 ms, 1.5 s). Here the cut-off frequency is
//! f_c = 1 / period and the filter is the squared magnitude of a 4th-order Butterworth,
//! G(f) = 1 / (1 + (f / f_c)^8), applied in the frequency domain: exactly what
//! forward-backward (`filtfilt`) Butterworth filtering converges to away from the ends,
//! with zero phase, -6 dB at f_c and a 48 dB/octave roll-off. One FFT pair per signal
//! (rustfft), O(n log n), so long 1067 frames/s tracks cost nothing.
//!
//! Edges: the signal is extended at both ends by odd reflection about its end values
//! (`filtfilt`'s default, which keeps value and slope continuous), by three cut-off
//! periods or the signal length, whichever is shorter; the straight line joining the
//! two ends of the extended signal is removed before the FFT and restored after (the
//! filter passes a line unchanged), so the FFT's periodic wrap-around sees no jump.

use rustfft::num_complex::Complex;
use rustfft::FftPlanner;
use std::cell::RefCell;

thread_local! {
    static PLANNER: RefCell<FftPlanner<f64>> = RefCell::new(FftPlanner::new());
}

/// Butterworth order whose squared magnitude is applied.
pub const ORDER: i32 = 4;

/// Zero-phase low-pass of `x` sampled every `dt` seconds with cut-off period `period`
/// seconds (cut-off frequency 1 / period).
pub fn lowpass(x: &[f64], dt: f64, period: f64) -> Vec<f64> {
    let n = x.len();
    if n < 3 {
        return x.to_vec();
    }
    let pad = ((3.0 * period / dt).ceil() as usize).clamp(1, n - 1);
    let m = n + 2 * pad;
    let mut ext = Vec::with_capacity(m);
    for i in (1..=pad).rev() {
        ext.push(2.0 * x[0] - x[i]);
    }
    ext.extend_from_slice(x);
    for i in 1..=pad {
        ext.push(2.0 * x[n - 1] - x[n - 1 - i]);
    }
    let (a, b) = (ext[0], ext[m - 1]);
    let slope = (b - a) / (m - 1) as f64;
    // Detrended, the extension starts and ends at 0, so zeros can pad it to a length
    // with small prime factors only (rustfft is several times slower on large primes).
    let m_fft = smooth_len(m);
    let mut buf: Vec<Complex<f64>> = ext
        .iter()
        .enumerate()
        .map(|(i, &v)| Complex::new(v - a - slope * i as f64, 0.0))
        .chain(std::iter::repeat(Complex::new(0.0, 0.0)).take(m_fft - m))
        .collect();
    let m = m_fft;
    let fc = dt / period; // cut-off in cycles per sample
    PLANNER.with(|p| {
        let mut p = p.borrow_mut();
        let fwd = p.plan_fft_forward(m);
        let inv = p.plan_fft_inverse(m);
        fwd.process(&mut buf);
        for (k, c) in buf.iter_mut().enumerate() {
            let kk = if k <= m / 2 { k } else { m - k };
            let f = kk as f64 / m as f64;
            let g = 1.0 / (1.0 + (f / fc).powi(2 * ORDER));
            *c *= g / m as f64;
        }
        inv.process(&mut buf);
    });
    (0..n)
        .map(|i| {
            let j = i + pad;
            buf[j].re + a + slope * j as f64
        })
        .collect()
}

/// Smallest length >= n of the form 2^a 3^b 5^c.
fn smooth_len(n: usize) -> usize {
    let mut k = n.max(1);
    loop {
        let mut r = k;
        for p in [2, 3, 5] {
            while r % p == 0 {
                r /= p;
            }
        }
        if r == 1 {
            return k;
        }
        k += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passes_slow_sines_and_lines_and_kills_fast_ones() {
        let dt = 1.0 / 1067.0;
        let n = 4000;
        let period = 0.015;
        let slow = |t: f64| (std::f64::consts::TAU * t / 0.2).sin();
        let fast = |t: f64| (std::f64::consts::TAU * t / 0.002).sin();
        let x: Vec<f64> = (0..n)
            .map(|i| {
                let t = i as f64 * dt;
                3.0 + 2.0 * t + slow(t) + 0.5 * fast(t)
            })
            .collect();
        let y = lowpass(&x, dt, period);
        // Gain at period 0.2 s: 1/(1+(0.075)^8) ~ 1; at 2 ms: (7.5)^-8 ~ 1e-7.
        let mut worst = 0.0f64;
        for (i, v) in y.iter().enumerate().skip(50).take(n - 100) {
            let t = i as f64 * dt;
            worst = worst.max((v - (3.0 + 2.0 * t + slow(t))).abs());
        }
        assert!(worst < 1e-3, "interior error {worst}");
        // Ends stay close too thanks to odd reflection.
        assert!((y[0] - 3.0).abs() < 0.05, "{}", y[0]);
    }

    #[test]
    fn smooth_lengths() {
        assert_eq!(smooth_len(7), 8);
        assert_eq!(smooth_len(97), 100);
        assert_eq!(smooth_len(5097), 5120);
    }

    #[test]
    fn gain_at_the_cutoff_is_one_half() {
        let dt = 0.01;
        let period = 0.2; // 20 samples per cut-off period
        let n = 2000;
        let x: Vec<f64> = (0..n)
            .map(|i| (std::f64::consts::TAU * i as f64 * dt / period).cos())
            .collect();
        let y = lowpass(&x, dt, period);
        let num: f64 = (500..1500).map(|i| y[i] * x[i]).sum();
        let den: f64 = (500..1500).map(|i| x[i] * x[i]).sum();
        assert!((num / den - 0.5).abs() < 0.01, "{}", num / den);
    }
}
