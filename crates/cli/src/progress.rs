//! Progress of what a user waits for: indicatif's bar on a terminal; where
//! stderr is a file or a pipe (CI, `nohup`, a cluster's log) the bar hides
//! itself, so a line is printed instead at each tenth of the way (each
//! image for a run), to show the job is alive and how fast it goes.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};

pub struct Progress {
    bar: ProgressBar,
    /// The command, starting each line.
    name: &'static str,
    /// What is counted ("images", "frames", "iterations").
    unit: &'static str,
    started: Instant,
    /// A line at least every this many steps (and at the last).
    every: Option<u64>,
    /// The step of the last line; `u64::MAX` before the first. Atomic, as
    /// some generators report from several threads.
    last_line: AtomicU64,
}

impl Progress {
    /// `every`: steps between lines without a terminal; `None` for a tenth of the length.
    pub fn new(name: &'static str, unit: &'static str, every: Option<u64>) -> Self {
        let bar = ProgressBar::new(0);
        if let Ok(style) = ProgressStyle::with_template(&format!("{{bar:40}} {{pos}}/{{len}} {unit} {{msg}} [{{per_sec}}, {{eta}} left]")) {
            bar.set_style(style);
        }
        Self { bar, name, unit, started: Instant::now(), every, last_line: AtomicU64::new(u64::MAX) }
    }

    /// `done` of `total` steps, with a short status.
    pub fn update(&self, done: u64, total: u64, status: &str) {
        self.bar.set_length(total);
        self.bar.set_position(done);
        self.bar.set_message(status.to_owned());
        let last = self.last_line.load(Ordering::Relaxed);
        if !self.bar.is_hidden() || last == done {
            return;
        }
        let every = self.every.unwrap_or(total.div_ceil(10)).max(1);
        if done == total || last == u64::MAX || done >= last.saturating_add(every) {
            self.last_line.store(done, Ordering::Relaxed);
            let seconds = self.started.elapsed().as_secs_f64();
            eprintln!("{}: {done}/{total} {} {status} ({seconds:.0} s)", self.name, self.unit);
        }
    }

    /// A message for the user now, above the bar.
    pub fn note(&self, text: &str) {
        // A hidden bar drops what it is asked to print.
        if self.bar.is_hidden() {
            eprintln!("{text}");
        } else {
            self.bar.println(text);
        }
    }

    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}
