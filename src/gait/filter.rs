//! Zero-phase low-pass filters for the paper's recipe.
//!
//! The paper smooths with MATLAB's `lowpass`, giving the cut-off as a period (15 ms,
//! 1.5 s); here the cut-off frequency is f_c = 1 / period. Two filters:
//!
//! - [`Filter::Fir`] (the default, [`fir_lowpass`]): the authors' filter, MATLAB's
//!   `lowpass(x, f_c, fs)` with its defaults, a minimum-order FIR designed with a Kaiser
//!   window, steepness 0.85, 60 dB stopband attenuation, 0.1 dB passband ripple, applied
//!   with the group delay compensated (zero phase). See [`FirDesign`] for the edges.
//! - [`Filter::Butterworth`] ([`lowpass`]): the squared magnitude of a 4th-order
//!   Butterworth, kept for comparison and for outputs made before the FIR existed.
//!
//! Butterworth: G(f) = 1 / (1 + (f / f_c)^8), applied in the frequency domain: exactly what
//! forward-backward (`filtfilt`) Butterworth filtering converges to away from the ends,
//! with zero phase, -6 dB at f_c and a 48 dB/octave roll-off. One FFT pair per signal
//! (rustfft), O(n log n), so long 1067 frames/s tracks cost nothing.
//!
//! Edges (both filters): the signal is extended at both ends by odd reflection about its
//! end values (`filtfilt`'s default, which keeps value and slope continuous). For the
//! Butterworth the extension is three cut-off periods or the signal length, whichever is
//! shorter; the straight line joining the
//! two ends of the extended signal is removed before the FFT and restored after (the
//! filter passes a line unchanged), so the FFT's periodic wrap-around sees no jump.
//! For the FIR it is half the filter length, which is all the kernel reaches.

use rustfft::num_complex::Complex;
use rustfft::FftPlanner;
use std::cell::RefCell;

thread_local! {
    static PLANNER: RefCell<FftPlanner<f64>> = RefCell::new(FftPlanner::new());
}

/// Which low-pass the paper's recipe uses (`--filter`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Filter {
    /// MATLAB `lowpass`'s Kaiser-window FIR, zero phase ([`fir_lowpass`]).
    #[default]
    Fir,
    /// Squared 4th-order Butterworth response ([`lowpass`]).
    Butterworth,
}

impl Filter {
    /// Parse `fir` or `butterworth`.
    pub fn parse(s: &str) -> Option<Filter> {
        match s.trim().to_ascii_lowercase().as_str() {
            "fir" | "kaiser" => Some(Filter::Fir),
            "butterworth" | "butter" => Some(Filter::Butterworth),
            _ => None,
        }
    }

    pub(crate) fn name(self) -> &'static str {
        match self {
            Filter::Fir => "fir",
            Filter::Butterworth => "butterworth",
        }
    }

    /// Low-pass `x` (sampled every `dt` s) with cut-off period `period` s.
    pub(crate) fn apply(self, x: &[f64], dt: f64, period: f64) -> Vec<f64> {
        match self {
            Filter::Fir => fir_lowpass(x, dt, period),
            Filter::Butterworth => lowpass(x, dt, period),
        }
    }
}

/// True when the cut-off frequency 1 / `period` is at or above the Nyquist frequency
/// 1 / (2 dt): no low-pass is possible at that frame rate, and both filters then pass the
/// signal through (the FIR) or nearly so (the Butterworth).
pub(crate) fn cutoff_above_nyquist(dt: f64, period: f64) -> bool {
    1.0 / period >= 0.5 / dt
}

/// MATLAB `lowpass` defaults: steepness, stopband attenuation (dB), passband ripple (dB).
pub(crate) const STEEPNESS: f64 = 0.85;
pub(crate) const STOPBAND_DB: f64 = 60.0;
pub(crate) const PASSBAND_RIPPLE_DB: f64 = 0.1;
/// Longest kernel designed (taps - 1); reached only when the pass edge is within a
/// fraction of a per cent of Nyquist, where the transition band vanishes.
pub(crate) const MAX_ORDER: usize = 1 << 14;

/// The Kaiser-window FIR of MATLAB's `lowpass(x, f_c, fs)` (defaults: steepness 0.85,
/// 60 dB stopband attenuation), as `kaiserord` + `fir1` design it.
///
/// Edges, in Hz with fs = 1 / dt and Nyquist f_N = fs / 2:
/// - pass edge f_p = f_c = 1 / period (the paper's cut-off 1/omega, i.e. `--cutoff`);
/// - transition width W = (1 - steepness) (f_N - f_p), stop edge f_s = f_p + W;
/// - `fir1`'s cut-off (-6 dB point of the ideal response the window truncates) is the
///   middle of the transition band, (f_p + f_s) / 2.
///
/// Kaiser's formulas with the smaller of the two deviations, delta = min(10^(-60/20),
/// (10^(0.1/20) - 1) / (10^(0.1/20) + 1)) = 1e-3, i.e. A = 60 dB: beta = 0.1102 (A - 8.7)
/// = 5.653 and order N = ceil((A - 7.95) / (2.285 * 2 pi W / fs)), rounded up to even so
/// the group delay N / 2 is a whole number of samples and compensating it leaves zero
/// phase. Kaiser's order formula is an estimate; the design is checked on a dense
/// frequency grid and lengthened by two taps at a time until the gain beyond f_s is at
/// or below -60 dB (MATLAB's `kaiserord` does not check; the difference is a few taps
/// at most). Taps are scaled to sum to 1 (unit gain at DC, as `fir1` scales).
#[derive(Debug, Clone, PartialEq)]
pub struct FirDesign {
    pub pass_edge: f64,
    pub stop_edge: f64,
    pub beta: f64,
    /// Filter order N (taps - 1), even.
    pub order: usize,
    pub taps: Vec<f64>,
}

/// Zeroth-order modified Bessel function of the first kind, by its power series (which
/// converges for every argument; beta here is < 10).
fn bessel_i0(x: f64) -> f64 {
    let (mut sum, mut term, q) = (1.0, 1.0, x * x / 4.0);
    for k in 1..200 {
        term *= q / (k * k) as f64;
        sum += term;
        if term < 1e-17 * sum {
            break;
        }
    }
    sum
}

/// Gain |H(f)| of symmetric taps at frequency `f` (cycles per sample).
pub(crate) fn fir_gain(taps: &[f64], f: f64) -> f64 {
    let c = (taps.len() - 1) as f64 / 2.0;
    taps.iter()
        .enumerate()
        .map(|(k, h)| h * (std::f64::consts::TAU * f * (k as f64 - c)).cos())
        .sum::<f64>()
        .abs()
}

fn kaiser_taps(order: usize, cut: f64, beta: f64) -> Vec<f64> {
    let c = order as f64 / 2.0;
    let i0b = bessel_i0(beta);
    let mut h: Vec<f64> = (0..=order)
        .map(|k| {
            let m = k as f64 - c;
            let ideal = if m == 0.0 {
                2.0 * cut
            } else {
                (std::f64::consts::TAU * cut * m).sin() / (std::f64::consts::PI * m)
            };
            let r = if c > 0.0 { m / c } else { 0.0 };
            ideal * bessel_i0(beta * (1.0 - r * r).max(0.0).sqrt()) / i0b
        })
        .collect();
    let s: f64 = h.iter().sum();
    h.iter_mut().for_each(|v| *v /= s);
    h
}

impl FirDesign {
    /// The design for frame interval `dt` and cut-off period `period`; `None` when the
    /// cut-off is at or above Nyquist ([`cutoff_above_nyquist`]).
    pub(crate) fn new(dt: f64, period: f64) -> Option<FirDesign> {
        if !(dt > 0.0 && period > 0.0) || cutoff_above_nyquist(dt, period) {
            return None;
        }
        let fs = 1.0 / dt;
        let nyq = fs / 2.0;
        let pass_edge = 1.0 / period;
        let stop_edge = pass_edge + (1.0 - STEEPNESS) * (nyq - pass_edge);
        let rp = 10f64.powf(PASSBAND_RIPPLE_DB / 20.0);
        let dev = (10f64.powf(-STOPBAND_DB / 20.0)).min((rp - 1.0) / (rp + 1.0));
        let a = -20.0 * dev.log10();
        let beta = if a > 50.0 {
            0.1102 * (a - 8.7)
        } else if a >= 21.0 {
            0.5842 * (a - 21.0).powf(0.4) + 0.07886 * (a - 21.0)
        } else {
            0.0
        };
        let width = (stop_edge - pass_edge) / fs; // cycles per sample
        let est = ((a - 7.95) / (2.285 * std::f64::consts::TAU * width)).ceil() as usize;
        let mut order = est.max(2).div_ceil(2) * 2;
        order = order.min(MAX_ORDER);
        let cut = (pass_edge + stop_edge) / 2.0 / fs;
        let f_stop = stop_edge / fs;
        let floor = 10f64.powf(-STOPBAND_DB / 20.0);
        loop {
            let taps = kaiser_taps(order, cut, beta);
            // Grid: 16 points per sidelobe (a sidelobe is ~1 / order wide).
            let n_grid = ((0.5 - f_stop) * order as f64 * 16.0).ceil().max(64.0) as usize;
            let worst = (0..=n_grid)
                .map(|i| fir_gain(&taps, f_stop + (0.5 - f_stop) * i as f64 / n_grid as f64))
                .fold(0.0f64, f64::max);
            if worst <= floor || order >= MAX_ORDER {
                return Some(FirDesign {
                    pass_edge,
                    stop_edge,
                    beta,
                    order,
                    taps,
                });
            }
            order += 2;
        }
    }
}

/// Sample `i` of the odd-reflection extension of `x` (2 x_0 - x_{-i} before the
/// start, 2 x_{n-1} - x_{2(n-1)-i} after the end, folded again as often as a kernel
/// longer than the signal needs). Iterative, so a long kernel on a short segment cannot
/// exhaust the stack. Needs `x.len() >= 2`.
fn reflected(x: &[f64], mut i: isize) -> f64 {
    let n = x.len() as isize;
    // Value = sign * x[i] + offset after the folds.
    let (mut sign, mut offset) = (1.0, 0.0);
    loop {
        if i < 0 {
            offset += sign * 2.0 * x[0];
            sign = -sign;
            i = -i;
        } else if i > n - 1 {
            offset += sign * 2.0 * x[(n - 1) as usize];
            sign = -sign;
            i = 2 * (n - 1) - i;
        } else {
            return sign * x[i as usize] + offset;
        }
    }
}

/// MATLAB `lowpass`'s FIR ([`FirDesign`]) applied with its delay of N / 2 samples
/// removed, so output sample i is the kernel centred on input sample i (zero phase;
/// the taps are symmetric). Edges: MATLAB's `lowpass` feeds the filter zeros beyond
/// the record (it appends N / 2 zeros and drops the first N / 2 outputs), which on
/// positions in lab coordinates puts a step of the track's distance from the origin at
/// each end; here the record is extended by odd reflection instead (value and slope
/// continuous, a straight line passes unchanged), so only the interior agrees with
/// MATLAB exactly: the first and last N / 2 samples differ. Returns `x` unchanged when
/// the cut-off lies at or above Nyquist (callers warn).
pub fn fir_lowpass(x: &[f64], dt: f64, period: f64) -> Vec<f64> {
    let n = x.len();
    let Some(d) = FirDesign::new(dt, period) else {
        return x.to_vec();
    };
    if n < 2 {
        return x.to_vec();
    }
    let half = (d.order / 2) as isize;
    let ext: Vec<f64> = (-half..n as isize + half)
        .map(|i| reflected(x, i))
        .collect();
    (0..n)
        .map(|i| {
            ext[i..i + d.taps.len()]
                .iter()
                .zip(&d.taps)
                .map(|(a, b)| a * b)
                .sum()
        })
        .collect()
}

/// Butterworth order whose squared magnitude is applied.
pub(crate) const ORDER: i32 = 4;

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

    /// Untangling regime, 1067 frames/s and a 15 ms cut-off: f_p = 66.67 Hz, W = 0.15
    /// (533.5 - 66.67) = 70.03 Hz, f_s = 136.69 Hz; Kaiser's estimate
    /// ceil(52.05 / (2.285 * 2 pi * 70.03 / 1067)) = 56.
    #[test]
    fn fir_edges_and_order_follow_matlabs_formulas() {
        let d = FirDesign::new(1.0 / 1067.0, 0.015).unwrap();
        assert!((d.pass_edge - 66.6667).abs() < 1e-3);
        assert!((d.stop_edge - 136.692).abs() < 1e-2, "{}", d.stop_edge);
        assert!((d.beta - 5.6533).abs() < 1e-3);
        assert_eq!(d.order, 56);
        assert_eq!(d.taps.len(), d.order + 1);
        // Symmetric taps (linear phase, zero after the delay is removed).
        for k in 0..d.taps.len() {
            assert!((d.taps[k] - d.taps[d.order - k]).abs() < 1e-15);
        }
        assert!((fir_gain(&d.taps, 0.0) - 1.0).abs() < 1e-9);
        // Passband ripple within 0.1 dB up to the pass edge.
        for i in 0..=100 {
            let f = d.pass_edge / 1067.0 * i as f64 / 100.0;
            let g = 20.0 * fir_gain(&d.taps, f).log10();
            assert!(g.abs() < 0.1, "{g} dB at {} Hz", f * 1067.0);
        }
        assert!(
            FirDesign::new(0.1, 0.1).is_none(),
            "10 Hz cut-off at 5 Hz Nyquist"
        );
        assert!(cutoff_above_nyquist(0.1, 0.2) && !cutoff_above_nyquist(0.1, 0.21));
    }

    fn sine(n: usize, dt: f64, f: f64, phase: f64) -> Vec<f64> {
        (0..n)
            .map(|i| (std::f64::consts::TAU * f * i as f64 * dt + phase).sin())
            .collect()
    }

    /// Gain and phase of the filtered interior against the input: least squares of y on
    /// (sin, cos) of the input's frequency.
    fn gain_phase(y: &[f64], n: usize, dt: f64, f: f64, skip: usize) -> (f64, f64) {
        let (mut ss, mut sc, mut cc, mut ys, mut yc) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for (i, yi) in y.iter().enumerate().take(n - skip).skip(skip) {
            let w = std::f64::consts::TAU * f * i as f64 * dt;
            let (s, c) = (w.sin(), w.cos());
            ss += s * s;
            sc += s * c;
            cc += c * c;
            ys += yi * s;
            yc += yi * c;
        }
        let det = ss * cc - sc * sc;
        let a = (ys * cc - yc * sc) / det;
        let b = (yc * ss - ys * sc) / det;
        (a.hypot(b), b.atan2(a))
    }

    #[test]
    fn fir_is_unit_at_dc_60_db_down_beyond_the_stop_edge_and_zero_phase() {
        for (fps, period) in [(1067.0, 0.015), (30.0, 1.5), (30.0, 0.2)] {
            let dt = 1.0 / fps;
            let d = FirDesign::new(dt, period).unwrap();
            let n = 40 * d.order + 2000;
            let skip = d.order;
            // DC and a line pass exactly (unit DC gain, symmetric taps).
            let line: Vec<f64> = (0..n).map(|i| 3.0 - 0.01 * i as f64).collect();
            let y = fir_lowpass(&line, dt, period);
            let worst = y
                .iter()
                .zip(&line)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(worst < 1e-9, "line moved by {worst}");
            // Beyond the stop edge: >= 60 dB down, measured on sinusoids.
            for k in 0..=12 {
                let f = d.stop_edge + (0.5 * fps - d.stop_edge) * k as f64 / 12.5;
                let y = fir_lowpass(&sine(n, dt, f, 0.3), dt, period);
                let (g, _) = gain_phase(&y, n, dt, f, skip);
                assert!(
                    20.0 * g.log10() <= -60.0,
                    "{fps} fps {period} s: {:.1} dB at {f:.3} Hz",
                    20.0 * g.log10()
                );
            }
            // Passband: gain within 0.1 dB and no delay (phase 0 to 1e-9 rad).
            for frac in [0.1, 0.5, 0.9] {
                let f = frac * d.pass_edge;
                let y = fir_lowpass(&sine(n, dt, f, 0.7), dt, period);
                let (g, ph) = gain_phase(&y, n, dt, f, skip);
                assert!((20.0 * g.log10()).abs() < 0.1, "{g} at {f} Hz");
                assert!((gain_phase(&sine(n, dt, f, 0.7), n, dt, f, skip).1 - ph).abs() < 1e-9);
            }
            // A symmetric pulse stays symmetric about the same sample.
            let c = n / 2;
            let pulse: Vec<f64> = (0..n)
                .map(|i| (-((i as f64 - c as f64) / (0.3 * period / dt)).powi(2)).exp())
                .collect();
            let y = fir_lowpass(&pulse, dt, period);
            for k in 1..d.order {
                assert!((y[c - k] - y[c + k]).abs() < 1e-12, "asymmetric at {k}");
            }
        }
    }

    #[test]
    fn fir_handles_short_segments_and_passes_above_nyquist() {
        // A kernel much longer than the segment: the folded reflection still passes a
        // line exactly.
        let x = [1.0, 2.0, 3.0, 4.0];
        let y = fir_lowpass(&x, 1.0 / 30.0, 1.5);
        for (a, b) in y.iter().zip(&x) {
            assert!((a - b).abs() < 1e-9, "{y:?}");
        }
        assert_eq!(fir_lowpass(&x, 0.1, 0.1), x.to_vec());
        assert_eq!(Filter::parse("FIR"), Some(Filter::Fir));
        assert_eq!(Filter::parse("butterworth"), Some(Filter::Butterworth));
        assert_eq!(Filter::parse("bessel"), None);
    }
}
