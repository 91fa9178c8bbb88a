//! The progress bar: an indicatif spinner on stderr, shown only on a terminal and only once a
//! job has run for a second.

use std::io::IsTerminal;

/// A progress reporter on stderr: an indicatif spinner when stderr is a terminal.
pub type Progress = Box<dyn FnMut(&str, f64)>;

pub fn progress_reporter(quiet: bool) -> Progress {
    if quiet || !std::io::stderr().is_terminal() {
        return Box::new(|_, _| {});
    }
    // hidden until the job has run for a second, so quick jobs print nothing
    let bar = indicatif::ProgressBar::with_draw_target(
        Some(1000),
        indicatif::ProgressDrawTarget::hidden(),
    );
    bar.set_style(
        indicatif::ProgressStyle::with_template("{spinner} {elapsed_precise} [{bar:30}] {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    let start = std::time::Instant::now();
    let mut shown = false;
    Box::new(move |stage: &str, frac: f64| {
        if stage == "done" {
            bar.finish_and_clear();
            return;
        }
        if !shown && start.elapsed() > std::time::Duration::from_secs(1) {
            bar.set_draw_target(indicatif::ProgressDrawTarget::stderr());
            bar.enable_steady_tick(std::time::Duration::from_millis(120));
            shown = true;
        }
        bar.set_message(stage.to_string());
        bar.set_position((frac.clamp(0.0, 1.0) * 1000.0) as u64);
    })
}
