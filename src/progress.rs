//! Progress on stderr: an indicatif bar when stderr is a terminal, plain lines otherwise.

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressStyle};

#[derive(Debug)]
pub struct Progress {
    bar: Option<ProgressBar>,
    quiet: bool,
}

/// What the bar shows.
#[derive(Debug, Clone, Copy)]
pub struct Snapshot {
    pub t_env: u64,
    pub t_max: u64,
    pub test_win_rate: f64,
    pub return_mean: f64,
    pub epsilon: f64,
}

impl Snapshot {
    fn message(&self) -> String {
        let win = format!(
            "win {:>5.1}%  return {:>7.3}",
            self.test_win_rate * 100.0,
            self.return_mean
        );
        // PPO samples from its policy and has no epsilon to show.
        if self.epsilon.is_nan() {
            return win;
        }
        format!("{win}  eps {:.3}", self.epsilon)
    }
}

impl Progress {
    pub fn new(t_max: u64, start: u64, quiet: bool) -> Self {
        let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
            let bar = ProgressBar::new(t_max);
            let style = ProgressStyle::with_template(
                "{elapsed_precise} [{bar:30}] t_env {pos}/{len} {msg} ({eta} left)",
            )
            .map(|s| s.progress_chars("=> "))
            .unwrap_or_else(|_| ProgressStyle::default_bar());
            bar.set_style(style);
            bar.set_position(start);
            bar
        });
        Self { bar, quiet }
    }

    /// Called every episode: moves the bar (cheap).
    pub fn tick(&self, s: &Snapshot) {
        if let Some(bar) = &self.bar {
            bar.set_position(s.t_env);
        }
    }

    /// Called at each metrics row: updates the message, or prints a line.
    pub fn row(&self, s: &Snapshot) {
        match &self.bar {
            Some(bar) => {
                bar.set_position(s.t_env);
                bar.set_message(s.message());
            }
            None if !self.quiet => eprintln!("t_env {:>9}/{}  {}", s.t_env, s.t_max, s.message()),
            None => {}
        }
    }

    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish();
        }
    }
}
