//! Axes with ticks a reader expects: linear axes on 1-2-5 steps labelled without
//! "2.0" or "-0.0", integer-only axes for indices, and logarithmic axes labelled at
//! 1-2-5 multiples of powers of ten (plotters' own log axis labels only whole decades).

use plotters::coord::ranged1d::{KeyPointHint, NoDefaultFormatting, Ranged, ValueFormatter};

/// A tick label: integers without a decimal point, at most four decimals with trailing
/// zeros dropped, no "-0", scientific outside 1e-4..1e6.
pub fn tick_label(v: f64) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    let a = v.abs();
    if a < 1e-12 {
        return "0".into();
    }
    if !(1e-4..1e6).contains(&a) {
        return format!("{v:.1e}");
    }
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" || s.is_empty() {
        "0".into()
    } else {
        s.to_string()
    }
}

/// The 1-2-5 step giving at most `max` ticks over `span` (at least 1 when `integer`).
pub(crate) fn nice_step(span: f64, max: usize, integer: bool) -> f64 {
    let max = max.max(1) as f64;
    let raw = (span.abs() / max).max(f64::MIN_POSITIVE);
    let e = raw.log10().floor();
    let base = 10f64.powf(e);
    let mut step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * base)
        .find(|s| span.abs() / s <= max + 1e-9)
        .unwrap_or(10.0 * base);
    if integer {
        step = step.max(1.0).round();
    }
    step
}

/// Multiples of `step` within [lo, hi] (either order).
fn ticks_between(lo: f64, hi: f64, step: f64) -> Vec<f64> {
    let (a, b) = if lo <= hi { (lo, hi) } else { (hi, lo) };
    if !(step > 0.0 && a.is_finite() && b.is_finite()) {
        return Vec::new();
    }
    let first = (a / step - 1e-9).ceil() as i64;
    let last = (b / step + 1e-9).floor() as i64;
    (first..=last.min(first + 10_000))
        .map(|k| {
            let v = k as f64 * step;
            if v.abs() < step * 1e-9 {
                0.0
            } else {
                v
            }
        })
        .collect()
}

/// A linear axis from `lo` to `hi` (`lo > hi` runs backwards, as matrix rows do).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinAxis {
    pub lo: f64,
    pub hi: f64,
    /// Ticks on integers only (indices, counts).
    pub integer: bool,
}

impl LinAxis {
    pub(crate) fn new(lo: f64, hi: f64) -> Self {
        LinAxis {
            lo,
            hi,
            integer: false,
        }
    }
    /// An axis whose ticks fall on integers only.
    pub fn integers(lo: f64, hi: f64) -> Self {
        LinAxis {
            lo,
            hi,
            integer: true,
        }
    }
}

impl Ranged for LinAxis {
    type FormatOption = NoDefaultFormatting;
    type ValueType = f64;

    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        let s = (v - self.lo) / (self.hi - self.lo);
        let s = if s.is_finite() {
            s.clamp(-10.0, 10.0)
        } else {
            0.0
        };
        limit.0 + ((limit.1 - limit.0) as f64 * s).round() as i32
    }

    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        let max = hint.max_num_points();
        if max == 0 {
            return Vec::new();
        }
        let step = nice_step(self.hi - self.lo, max, self.integer);
        let mut t = ticks_between(self.lo, self.hi, step);
        t.truncate(max.max(2));
        t
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.lo..self.hi
    }
}

impl ValueFormatter<f64> for LinAxis {
    fn format(v: &f64) -> String {
        tick_label(*v)
    }
}

/// A logarithmic axis whose ticks fall on 1-2-5 multiples of powers of ten (1-3, or
/// decades only, when those are too many).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct LogAxis {
    pub lo: f64,
    pub hi: f64,
}

impl Ranged for LogAxis {
    type FormatOption = NoDefaultFormatting;
    type ValueType = f64;

    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        let s = (v.ln() - self.lo.ln()) / (self.hi.ln() - self.lo.ln());
        let s = if s.is_finite() {
            s.clamp(-10.0, 10.0)
        } else {
            0.0
        };
        limit.0 + ((limit.1 - limit.0) as f64 * s + 1e-3).floor() as i32
    }

    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        let max = hint.max_num_points();
        let ticks = |mult: &[f64]| -> Vec<f64> {
            let mut out = Vec::new();
            let mut e = self.lo.log10().floor() as i32 - 1;
            while 10f64.powi(e) <= self.hi * 1.0001 && out.len() < 1000 {
                for m in mult {
                    let v = m * 10f64.powi(e);
                    if v >= self.lo * 0.9999 && v <= self.hi * 1.0001 {
                        out.push(v);
                    }
                }
                e += 1;
            }
            out
        };
        for mult in [&[1.0, 2.0, 5.0][..], &[1.0, 3.0], &[1.0]] {
            let t = ticks(mult);
            if t.len() <= max && t.len() >= 4 {
                return t;
            }
        }
        // Under two decades: linear steps read better than one or two labels.
        if self.hi / self.lo < 100.0 {
            let step = nice_step(self.hi - self.lo, max.min(8), false);
            let t: Vec<f64> = ticks_between(self.lo, self.hi, step)
                .into_iter()
                .filter(|v| *v > 0.0)
                .collect();
            if t.len() >= 2 {
                return t;
            }
        }
        let t = ticks(&[1.0]);
        let every = t.len().div_ceil(max.max(1)).max(1);
        t.into_iter().step_by(every).collect()
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.lo..self.hi
    }
}

impl ValueFormatter<f64> for LogAxis {
    fn format(v: &f64) -> String {
        super::short_number(*v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_have_no_spurious_decimals_or_negative_zero() {
        assert_eq!(tick_label(2.0), "2");
        assert_eq!(tick_label(-0.0), "0");
        assert_eq!(tick_label(-1e-17), "0");
        assert_eq!(tick_label(0.30000000000000004), "0.3");
        assert_eq!(tick_label(-0.25), "-0.25");
        assert_eq!(tick_label(1500.0), "1500");
        assert_eq!(tick_label(2e-5), "2.0e-5");
    }

    #[test]
    fn linear_ticks_fall_on_one_two_five_steps() {
        let a = LinAxis::new(-0.23, 0.68);
        let t = a.key_points(10usize);
        assert_eq!(t.len(), 9, "{t:?}");
        assert_eq!(
            t.iter().map(|v| tick_label(*v)).collect::<Vec<_>>()[..3],
            ["-0.2", "-0.1", "0"]
        );
        // Integer axes never tick between integers, even over a short range.
        let i = LinAxis::integers(-0.5, 3.5);
        assert_eq!(i.key_points(20usize), vec![0.0, 1.0, 2.0, 3.0]);
        let rev = LinAxis::integers(20.5, -0.5);
        assert_eq!(rev.key_points(6usize), vec![0.0, 5.0, 10.0, 15.0, 20.0]);
    }

    #[test]
    fn log_ticks_are_one_two_five() {
        // Less than a decade: linear steps rather than two lone labels.
        let a = LogAxis { lo: 1.2, hi: 3.6 };
        assert_eq!(a.key_points(10usize), vec![1.5, 2.0, 2.5, 3.0, 3.5]);
        let b = LogAxis { lo: 0.05, hi: 5.0 };
        assert_eq!(
            b.key_points(12usize),
            vec![0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0]
        );
    }
}
