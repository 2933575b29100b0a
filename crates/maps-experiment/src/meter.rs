//! Step and update rates: over the last few seconds (for a progress display) and since the
//! last metrics line (for `perf/*`).

use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// Rates of two counters, agent steps and updates.
#[derive(Debug)]
pub(crate) struct Meter {
    window: VecDeque<(Instant, u64, u64)>,
    last_report: Option<Instant>,
    log_mark: (Instant, u64, u64),
}

impl Meter {
    const WINDOW: Duration = Duration::from_secs(10);
    const REPORT_EVERY: Duration = Duration::from_millis(50);

    pub(crate) fn new(step: u64, updates: u64) -> Self {
        let now = Instant::now();
        Meter {
            window: VecDeque::from([(now, step, updates)]),
            last_report: None,
            log_mark: (now, step, updates),
        }
    }

    /// Rates over the window, when a report is due (at most every 50 ms unless `force`).
    pub(crate) fn tick(&mut self, step: u64, updates: u64, force: bool) -> Option<(f64, f64)> {
        let now = Instant::now();
        if !force
            && self
                .last_report
                .is_some_and(|t| now - t < Self::REPORT_EVERY)
        {
            return None;
        }
        self.last_report = Some(now);
        self.window.push_back((now, step, updates));
        while self.window.len() > 2 && now - self.window[1].0 > Self::WINDOW {
            self.window.pop_front();
        }
        let (t0, s0, u0) = self.window[0];
        let dt = (now - t0).as_secs_f64();
        Some(if dt > 0.0 {
            ((step - s0) as f64 / dt, (updates - u0) as f64 / dt)
        } else {
            (0.0, 0.0)
        })
    }

    /// Leaves `pause` (an evaluation) out of the rates.
    pub(crate) fn exclude(&mut self, pause: Duration) {
        for sample in self.window.iter_mut() {
            sample.0 += pause;
        }
        self.log_mark.0 += pause;
    }

    /// Rates since the previous call.
    pub(crate) fn since_log(&mut self, step: u64, updates: u64) -> (f64, f64) {
        let now = Instant::now();
        let (t0, s0, u0) = std::mem::replace(&mut self.log_mark, (now, step, updates));
        let dt = (now - t0).as_secs_f64().max(1e-9);
        ((step - s0) as f64 / dt, (updates - u0) as f64 / dt)
    }
}
