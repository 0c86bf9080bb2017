//! A progress bar on stderr when it is a terminal; nothing otherwise.

use indicatif::{ProgressBar, ProgressStyle};
use penumbra::io::{Progress, ProgressFn};
use std::io::IsTerminal;
use std::sync::{Arc, Mutex};

static BAR: Mutex<Option<ProgressBar>> = Mutex::new(None);

/// A callback that draws loader progress, or `None` when stderr is not a terminal.
pub fn bar() -> Option<ProgressFn> {
    if !std::io::stderr().is_terminal() {
        return None;
    }
    Some(Arc::new(|p: Progress| {
        let mut guard = BAR.lock().unwrap_or_else(|e| e.into_inner());
        let bar = guard.get_or_insert_with(|| {
            let bar = ProgressBar::new(p.total);
            bar.set_style(style());
            bar
        });
        if bar.message() != p.stage {
            bar.set_message(p.stage);
            bar.set_length(p.total);
        }
        bar.set_position(p.done);
    }))
}

/// Removes the bar once loading ends.
pub fn finish() {
    if let Some(bar) = BAR.lock().unwrap_or_else(|e| e.into_inner()).take() {
        bar.finish_and_clear();
    }
}

/// A counter of `total` `what` on stderr when it is a terminal (hidden otherwise).
pub fn counter(total: u64, what: &str) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(total);
    bar.set_style(style());
    bar.set_message(what.to_string());
    bar
}

/// One look for every bar: the stage, the bar, the count, the time.
fn style() -> ProgressStyle {
    ProgressStyle::with_template("{msg:>18} [{bar:40}] {pos}/{len} {elapsed}")
        .expect("valid template")
        .progress_chars("=> ")
}
