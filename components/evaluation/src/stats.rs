//! The statistics every benchmark reports, one rank rule for all: the median (the mean of the two
//! middle values of an even count) and nearest-rank percentiles; NaN values are left out.

/// The values without NaN, sorted.
fn sorted(v: &[f64]) -> Vec<f64> {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| !x.is_nan()).collect();
    s.sort_by(f64::total_cmp);
    s
}

fn median_of_sorted(s: &[f64]) -> f64 {
    let n = s.len();
    match n {
        0 => f64::NAN,
        _ if n % 2 == 1 => s[n / 2],
        _ => 0.5 * (s[n / 2 - 1] + s[n / 2]),
    }
}

fn percentile_of_sorted(s: &[f64], p: f64) -> f64 {
    if s.is_empty() {
        return f64::NAN;
    }
    let rank = ((p / 100.0) * s.len() as f64).ceil().max(1.0) as usize;
    s[rank.min(s.len()) - 1]
}

/// Median (NaN when empty).
pub fn median(v: &[f64]) -> f64 {
    median_of_sorted(&sorted(v))
}

/// Nearest-rank percentile `p` in (0, 100]: the smallest value with at least p % of the values
/// at or below it (NaN when empty).
pub fn percentile(v: &[f64], p: f64) -> f64 {
    percentile_of_sorted(&sorted(v), p)
}

/// The median, 99th percentile and largest value: the spread of a latency or jitter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spread {
    /// The median.
    pub median: f64,
    /// The 99th percentile (nearest rank).
    pub p99: f64,
    /// The largest value.
    pub max: f64,
}

impl Spread {
    /// The spread of `v` (NaN everywhere when empty).
    pub fn of(v: &[f64]) -> Self {
        let s = sorted(v);
        Self { median: median_of_sorted(&s), p99: percentile_of_sorted(&s, 99.0), max: percentile_of_sorted(&s, 100.0) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_and_percentile() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        let v: Vec<f64> = (1..=20).map(|i| i as f64).collect();
        assert_eq!(percentile(&v, 90.0), 18.0);
        assert!(median(&[]).is_nan());
        let s = Spread::of(&(1..=200).rev().map(|i| i as f64).collect::<Vec<_>>());
        assert_eq!((s.median, s.p99, s.max), (100.5, 198.0, 200.0));
        assert!(Spread::of(&[]).max.is_nan());
    }
}
