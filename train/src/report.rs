//! What a run tells the person watching it: on a terminal a progress bar with the main loss
//! terms, validation results printed above it; off a terminal (nohup, Slurm, `| tee`) a plain
//! line every K iterations (iteration, it/s, ETA, every loss term) and one per validation.

use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::time::{Duration, Instant};

/// How progress is shown.
enum Mode {
    /// Nothing (library use, tests).
    Hidden,
    /// An `indicatif` bar on stderr.
    Bar(indicatif::ProgressBar),
    /// Plain lines on stderr every `every` iterations.
    Plain { every: usize },
}

/// The progress of a run from `start` to `end` iterations.
pub struct Reporter {
    mode: Mode,
    start: usize,
    end: usize,
    started: Instant,
}

/// `1h02m03s`, `4m05s`, `6s`.
fn duration(d: Duration) -> String {
    let s = d.as_secs();
    match (s / 3600, s % 3600 / 60, s % 60) {
        (0, 0, s) => format!("{s}s"),
        (0, m, s) => format!("{m}m{s:02}s"),
        (h, m, s) => format!("{h}h{m:02}m{s:02}s"),
    }
}

/// The loss terms as `name value`, `total` first.
fn terms_text(terms: &BTreeMap<String, f32>) -> String {
    let total = terms.get("total").map(|v| format!("total {v:.4}"));
    total
        .into_iter()
        .chain(
            terms
                .iter()
                .filter(|(k, _)| *k != "total")
                .map(|(k, v)| format!("{k} {v:.4}")),
        )
        .collect::<Vec<_>>()
        .join(" ")
}

/// A validation line of `validation.jsonl` as text: `validation at iteration K: l1 0.0712 psnr ...`.
pub fn validation_text(line: &serde_json::Value, best: bool) -> String {
    let mut s = format!(
        "validation at iteration {}:",
        line.get("iteration").and_then(|v| v.as_u64()).unwrap_or(0)
    );
    if let Some(map) = line.as_object() {
        for (k, v) in map {
            if k != "iteration"
                && let Some(x) = v.as_f64()
            {
                s.push_str(&format!(" {k} {x:.4}"));
            }
        }
    }
    if best {
        s.push_str(" (best so far)");
    }
    s
}

impl Reporter {
    /// A bar on a terminal, plain lines every `every` iterations elsewhere; nothing unless
    /// `show`.
    pub fn new(show: bool, every: usize, start: usize, end: usize) -> Self {
        let mode = if !show {
            Mode::Hidden
        } else if std::io::stderr().is_terminal() {
            let bar = indicatif::ProgressBar::new(end as u64);
            bar.set_position(start as u64);
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "{bar:30} {pos}/{len} it {per_sec} ETA {eta} {wide_msg}",
                )
                .expect("a valid template"),
            );
            Mode::Bar(bar)
        } else {
            Mode::Plain {
                every: every.max(1),
            }
        };
        Self {
            mode,
            start,
            end,
            started: Instant::now(),
        }
    }

    /// Iteration `iteration` is done with these loss terms.
    pub fn step(&mut self, iteration: usize, terms: &BTreeMap<String, f32>) {
        match &self.mode {
            Mode::Hidden => {}
            Mode::Bar(bar) => {
                // The main terms: the total and the image terms (the full set is in log.jsonl).
                let main: BTreeMap<String, f32> = terms
                    .iter()
                    .filter(|(k, _)| {
                        ["total", "l1", "perceptual", "epe", "gan", "discriminator"]
                            .contains(&k.as_str())
                    })
                    .map(|(k, v)| (k.clone(), *v))
                    .collect();
                bar.set_message(terms_text(&main));
                bar.set_position(iteration as u64);
            }
            Mode::Plain { every } => {
                if iteration.is_multiple_of(*every) || iteration == self.end {
                    let done = iteration.saturating_sub(self.start);
                    let elapsed = self.started.elapsed().as_secs_f64();
                    let rate = if elapsed > 0.0 {
                        done as f64 / elapsed
                    } else {
                        0.0
                    };
                    let eta = if rate > 0.0 {
                        duration(Duration::from_secs_f64(
                            self.end.saturating_sub(iteration) as f64 / rate,
                        ))
                    } else {
                        "?".into()
                    };
                    eprintln!(
                        "iteration {iteration}/{} {rate:.2} it/s ETA {eta} {}",
                        self.end,
                        terms_text(terms)
                    );
                }
            }
        }
    }

    /// A line for the watcher (a validation result, a note), above the bar on a terminal.
    pub fn line(&self, text: &str) {
        match &self.mode {
            Mode::Hidden => {}
            Mode::Bar(bar) => bar.println(text),
            Mode::Plain { .. } => eprintln!("{text}"),
        }
    }

    /// Removes the bar.
    pub fn finish(&self) {
        if let Mode::Bar(bar) = &self.mode {
            bar.finish_and_clear();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_and_lines_read_plainly() {
        assert_eq!(duration(Duration::from_secs(6)), "6s");
        assert_eq!(duration(Duration::from_secs(245)), "4m05s");
        assert_eq!(duration(Duration::from_secs(3723)), "1h02m03s");
        let terms: BTreeMap<String, f32> = [("l1".to_string(), 0.5), ("total".to_string(), 1.25)]
            .into_iter()
            .collect();
        assert_eq!(terms_text(&terms), "total 1.2500 l1 0.5000");
        let line = serde_json::json!({"iteration": 20, "l1": 0.0625, "psnr": 21.5});
        assert_eq!(
            validation_text(&line, true),
            "validation at iteration 20: l1 0.0625 psnr 21.5000 (best so far)"
        );
    }
}
