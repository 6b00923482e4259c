//! A log-bucketed latency histogram in the manner of HDR histograms: exact
//! below 256, then 128 buckets per power of two (under 0.8 % relative error),
//! so recording is an index computation and histograms merge by addition.

const SUB_BITS: u32 = 7;
const SUB: u64 = 1 << SUB_BITS;
/// Values at or above 2^MAX_BITS are recorded as the largest bucket.
const MAX_BITS: u32 = 40;
const BUCKETS: usize = (2 * SUB + (MAX_BITS - SUB_BITS - 1) as u64 * SUB) as usize;

/// Counts of values (microseconds, here) in log-spaced buckets.
#[derive(Debug, Clone)]
pub struct Histogram {
    counts: Box<[u64]>,
    total: u64,
    max: u64,
}

impl Default for Histogram {
    fn default() -> Self {
        Histogram {
            counts: vec![0; BUCKETS].into_boxed_slice(),
            total: 0,
            max: 0,
        }
    }
}

fn index(value: u64) -> usize {
    let v = value.min((1 << MAX_BITS) - 1);
    if v < 2 * SUB {
        return v as usize;
    }
    let exponent = 63 - v.leading_zeros();
    let shift = exponent - SUB_BITS;
    let mantissa = v >> shift;
    (2 * SUB + u64::from(exponent - SUB_BITS - 1) * SUB + (mantissa - SUB)) as usize
}

/// The largest value that lands in bucket `i`.
fn highest(i: usize) -> u64 {
    let i = i as u64;
    if i < 2 * SUB {
        return i;
    }
    let shift = (i - 2 * SUB) / SUB + 1;
    let mantissa = SUB + (i - 2 * SUB) % SUB;
    ((mantissa + 1) << shift) - 1
}

impl Histogram {
    pub fn record(&mut self, value: u64) {
        self.counts[index(value)] += 1;
        self.total += 1;
        self.max = self.max.max(value);
    }

    pub fn count(&self) -> u64 {
        self.total
    }

    pub fn max(&self) -> u64 {
        self.max
    }

    pub fn merge(&mut self, other: &Histogram) {
        for (a, b) in self.counts.iter_mut().zip(other.counts.iter()) {
            *a += b;
        }
        self.total += other.total;
        self.max = self.max.max(other.max);
    }

    /// The value at quantile `q` (0 to 1): the top of the bucket holding it,
    /// never above the largest recorded value; 0 when empty.
    pub fn quantile(&self, q: f64) -> u64 {
        if self.total == 0 {
            return 0;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.total as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (i, c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return highest(i).min(self.max);
            }
        }
        self.max
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_are_contiguous_and_tight() {
        let mut previous = 0;
        for v in (0..1_000_000u64).chain([(1 << 39) + 12_345, (1 << 40) - 1]) {
            let i = index(v);
            assert!(i >= previous && i < BUCKETS, "{v}");
            assert!(highest(i) >= v, "{v} above its bucket");
            let low = if i == 0 { 0 } else { highest(i - 1) + 1 };
            assert!(low <= v, "{v} below its bucket");
            assert!((highest(i) - low) as f64 <= v as f64 / 128.0 + 1.0, "{v}");
            previous = i;
        }
        assert_eq!(index(u64::MAX), BUCKETS - 1);
    }

    #[test]
    fn quantiles_within_a_percent() {
        let mut h = Histogram::default();
        for v in 1..=10_000u64 {
            h.record(v * 10);
        }
        for (q, exact) in [(0.5, 50_000.0), (0.95, 95_000.0), (0.99, 99_000.0)] {
            let got = h.quantile(q) as f64;
            assert!((got - exact).abs() / exact < 0.01, "q{q}: {got}");
        }
        assert_eq!(h.quantile(1.0), 100_000);
        assert_eq!(h.max(), 100_000);
        assert_eq!(Histogram::default().quantile(0.5), 0);
    }

    #[test]
    fn merged_equals_recorded_together() {
        let (mut a, mut b, mut both) = (
            Histogram::default(),
            Histogram::default(),
            Histogram::default(),
        );
        for v in 0..5_000u64 {
            let x = v * v % 77_777;
            if v % 3 == 0 { &mut a } else { &mut b }.record(x);
            both.record(x);
        }
        a.merge(&b);
        assert_eq!(a.count(), both.count());
        for q in [0.1, 0.5, 0.9, 0.999] {
            assert_eq!(a.quantile(q), both.quantile(q));
        }
        assert_eq!(a.max(), both.max());
    }
}
