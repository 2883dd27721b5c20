//! A progress bar on stderr for long runs: it appears only when stderr is a terminal and the run
//! has taken more than a second.

use std::io::IsTerminal;
use std::time::{Duration, Instant};

use atsim::simulation::{Recorder, Sample, ShiftEvent};
use indicatif::{ProgressBar, ProgressStyle};

/// Wraps a recorder and shows progress by samples received.
pub struct Progress<R: Recorder> {
    inner: R,
    total: usize,
    count: usize,
    start: Instant,
    enabled: bool,
    bar: Option<ProgressBar>,
}

impl<R: Recorder> Progress<R> {
    /// Wraps `inner`.
    pub fn new(inner: R) -> Self {
        Progress {
            inner,
            total: 0,
            count: 0,
            start: Instant::now(),
            enabled: std::io::stderr().is_terminal(),
            bar: None,
        }
    }

    /// Removes the bar and returns the wrapped recorder.
    pub fn finish(self) -> R {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
        self.inner
    }
}

impl<R: Recorder> Recorder for Progress<R> {
    fn begin(&mut self, samples: usize) {
        self.total = samples;
        self.start = Instant::now();
        self.inner.begin(samples);
    }

    fn sample(&mut self, s: &Sample) {
        self.inner.sample(s);
        self.count += 1;
        if self.enabled && self.count.is_multiple_of(1024) {
            match &self.bar {
                Some(bar) => bar.set_position(self.count as u64),
                None if self.start.elapsed() > Duration::from_secs(1) => {
                    let bar = ProgressBar::new(self.total as u64);
                    if let Ok(style) = ProgressStyle::with_template(
                        "{elapsed_precise} [{bar:40}] {percent:>3}% simulated, {eta} left",
                    ) {
                        bar.set_style(style.progress_chars("=> "));
                    }
                    bar.set_position(self.count as u64);
                    self.bar = Some(bar);
                }
                None => {}
            }
        }
    }

    fn shift(&mut self, e: &ShiftEvent) {
        self.inner.shift(e);
    }
}
