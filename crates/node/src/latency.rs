//! Update latency, from the arrival of the last scan a map includes to the moment the
//! map has been handed to DDS: the last 10 000 values, for percentiles.

use std::collections::VecDeque;
use std::time::Duration;

const KEPT: usize = 10_000;

#[derive(Debug, Clone, Default)]
pub struct Latency {
    recent_ms: VecDeque<f64>,
    count: u64,
    max_ms: f64,
}

/// Percentiles of the kept values, milliseconds.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LatencySummary {
    pub count: u64,
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
}

impl Latency {
    pub fn record(&mut self, d: Duration) {
        let ms = d.as_secs_f64() * 1e3;
        if self.recent_ms.len() == KEPT {
            self.recent_ms.pop_front();
        }
        self.recent_ms.push_back(ms);
        self.count += 1;
        self.max_ms = self.max_ms.max(ms);
    }

    /// `None` before the first value.
    pub fn summary(&self) -> Option<LatencySummary> {
        if self.recent_ms.is_empty() {
            return None;
        }
        let mut v: Vec<f64> = self.recent_ms.iter().copied().collect();
        v.sort_by(f64::total_cmp);
        // Nearest rank: the smallest value with at least p % of the values at or below.
        let rank = |p: f64| v[((p / 100.0 * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
        Some(LatencySummary {
            count: self.count,
            p50_ms: rank(50.0),
            p99_ms: rank(99.0),
            max_ms: self.max_ms,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_percentiles() {
        let mut l = Latency::default();
        assert!(l.summary().is_none());
        for ms in 1..=100 {
            l.record(Duration::from_millis(ms));
        }
        let s = l.summary().unwrap();
        assert_eq!(s.count, 100);
        assert!((s.p50_ms - 50.0).abs() < 1e-9);
        assert!((s.p99_ms - 99.0).abs() < 1e-9);
        assert!((s.max_ms - 100.0).abs() < 1e-9);
    }
}
