//! Progress bars shared by training, evaluation and the demo.

use indicatif::{ProgressBar, ProgressStyle};

/// A bar of `len` steps with a fixed-width `prefix`; hidden when stderr is not a terminal.
pub fn bar(len: u64, prefix: &'static str) -> ProgressBar {
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix}[{elapsed_precise}] {bar:30} {pos}/{len} (eta {eta}) {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_prefix(prefix);
    bar
}
