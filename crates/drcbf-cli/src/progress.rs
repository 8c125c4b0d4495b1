//! The batch runner's progress on a terminal: a bar on stderr, and the plan's
//! notes.

use drcbf_lab::runner::Progress;

/// An indicatif bar (drawn only when `shown`); the plan's notes go to stderr.
pub(crate) struct Bar {
    bar: indicatif::ProgressBar,
    shown: bool,
}

impl Bar {
    /// A bar drawn when `shown` (stderr is a terminal), else hidden.
    pub(crate) fn new(shown: bool) -> Self {
        Self {
            bar: indicatif::ProgressBar::hidden(),
            shown,
        }
    }
}

impl Progress for Bar {
    fn note(&self, text: &str) {
        ewriteln!("note: {text}");
    }

    fn start(&self, episodes: usize) {
        if !self.shown {
            return;
        }
        self.bar.set_length(episodes as u64);
        self.bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} episodes · {per_sec} · ETA {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        self.bar
            .set_draw_target(indicatif::ProgressDrawTarget::stderr());
    }

    fn episode_done(&self) {
        self.bar.inc(1);
    }

    fn finish(&self) {
        self.bar.finish_and_clear();
    }
}
