//! Progress of long work on standard error: a bar on a terminal, and a line every few seconds otherwise (a log
//! file, CI), so that a long run never looks hung.

use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// How often a line is printed when standard error is not a terminal.
const LINE_EVERY: Duration = Duration::from_secs(10);

/// A progress display for `total` units of work (runs, scans) of one task.
pub struct Progress {
    bar: Option<ProgressBar>,
    lines: Option<Mutex<Lines>>,
    total: u64,
    unit: &'static str,
    task: String,
}

struct Lines {
    start: Instant,
    last: Instant,
    done: u64,
}

impl Progress {
    /// Progress of `task` over `total` units named `unit` ("runs", "scans"); silent when `quiet`.
    pub fn new(task: impl Into<String>, total: u64, unit: &'static str, quiet: bool) -> Self {
        let task = task.into();
        let (bar, lines) = if quiet || total == 0 {
            (None, None)
        } else if std::io::stderr().is_terminal() {
            let bar = ProgressBar::new(total);
            let template =
                format!("{{msg:>12}} [{{bar:40}}] {{pos}}/{{len}} {unit}, {{elapsed_precise}} elapsed, eta {{eta}}");
            bar.set_style(
                ProgressStyle::with_template(&template)
                    .unwrap_or_else(|_| ProgressStyle::default_bar())
                    .progress_chars("=> "),
            );
            bar.set_message(task.clone());
            (Some(bar), None)
        } else {
            let now = Instant::now();
            (None, Some(Mutex::new(Lines { start: now, last: now, done: 0 })))
        };
        Self { bar, lines, total, unit, task }
    }

    /// `n` more units are done.
    pub fn inc(&self, n: u64) {
        if let Some(b) = &self.bar {
            b.inc(n);
        }
        if let Some(l) = &self.lines
            && let Ok(mut l) = l.lock()
        {
            l.done += n;
            let now = Instant::now();
            if now.duration_since(l.last) >= LINE_EVERY || l.done == self.total {
                l.last = now;
                let elapsed = now.duration_since(l.start).as_secs_f64();
                let eta = if l.done > 0 { elapsed * (self.total - l.done) as f64 / l.done as f64 } else { f64::NAN };
                eprintln!(
                    "{}: {}/{} {} done, {elapsed:.0} s elapsed, about {eta:.0} s to go",
                    self.task, l.done, self.total, self.unit
                );
            }
        }
    }

    /// Sets the number of units done (for work that reports its position rather than increments).
    pub fn set(&self, done: u64) {
        let current = match (&self.bar, &self.lines) {
            (Some(b), _) => b.position(),
            (None, Some(l)) => l.lock().map(|l| l.done).unwrap_or(done),
            (None, None) => return,
        };
        if done > current {
            self.inc(done - current);
        }
    }

    /// Removes the bar (lines stay in the log).
    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}
