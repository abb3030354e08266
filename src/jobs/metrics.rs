//! In-process counters the worker pool and the API fill, rendered by `/metrics` next to the
//! store's job counts. Durations are kept as a Prometheus histogram per job kind.

use std::collections::BTreeMap;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

/// Upper bounds (seconds) of the run-duration histogram buckets.
pub const DURATION_BUCKETS_S: [f64; 12] = [
    0.1, 0.5, 1.0, 2.0, 5.0, 10.0, 30.0, 60.0, 300.0, 900.0, 3600.0, 14400.0,
];

#[derive(Debug, Clone, Default)]
pub struct Histogram {
    /// Cumulative count per bucket of [`DURATION_BUCKETS_S`].
    pub buckets: [u64; DURATION_BUCKETS_S.len()],
    pub count: u64,
    pub sum: f64,
}

impl Histogram {
    pub fn observe(&mut self, x: f64) {
        for (b, le) in self.buckets.iter_mut().zip(DURATION_BUCKETS_S) {
            if x <= le {
                *b += 1;
            }
        }
        self.count += 1;
        self.sum += x;
    }
}

#[derive(Debug, Default)]
pub struct Metrics {
    pub submissions: AtomicU64,
    pub rejected_submissions: AtomicU64,
    /// `(kind, outcome)` → run durations in seconds.
    durations: Mutex<BTreeMap<(String, &'static str), Histogram>>,
}

impl Metrics {
    pub fn record_run(&self, kind: &str, outcome: &'static str, seconds: f64) {
        if let Ok(mut d) = self.durations.lock() {
            d.entry((kind.to_string(), outcome))
                .or_default()
                .observe(seconds);
        }
    }

    pub fn durations(&self) -> BTreeMap<(String, &'static str), Histogram> {
        self.durations.lock().map(|d| d.clone()).unwrap_or_default()
    }

    pub fn count_submission(&self, accepted: bool) {
        let c = if accepted {
            &self.submissions
        } else {
            &self.rejected_submissions
        };
        c.fetch_add(1, Ordering::Relaxed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_is_cumulative() {
        let mut h = Histogram::default();
        for x in [0.05, 0.7, 3.0, 20_000.0] {
            h.observe(x);
        }
        assert_eq!(h.buckets[0], 1);
        assert_eq!(h.buckets[2], 2);
        assert_eq!(h.buckets[4], 3);
        assert_eq!(h.buckets[DURATION_BUCKETS_S.len() - 1], 3);
        assert_eq!(h.count, 4);
        assert!((h.sum - 20_003.75).abs() < 1e-9);
    }
}
