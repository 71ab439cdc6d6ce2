//! Training progress on stderr, for `sayzen train` and `sayzen train --planner`.

/// Training progress on stderr: bars on a terminal, plain lines (each stage, every
/// tenth) when logged to a file.
pub(super) struct Progress {
    name: String,
    tty: bool,
    bars: indicatif::MultiProgress,
    style: indicatif::ProgressStyle,
    current: Option<(String, indicatif::ProgressBar)>,
    last_tenth: (String, u64),
}

impl Progress {
    pub(super) fn new(name: String) -> Progress {
        let style = indicatif::ProgressStyle::with_template(
            "{prefix:>12} {msg:<32} [{bar:30}] {pos}/{len} {elapsed_precise} eta {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> ");
        Progress {
            name,
            tty: std::io::IsTerminal::is_terminal(&std::io::stderr()),
            bars: indicatif::MultiProgress::new(),
            style,
            current: None,
            last_tenth: (String::new(), u64::MAX),
        }
    }

    pub(super) fn update(&mut self, stage: &str, done: u64, total: u64) {
        if !self.tty {
            let tenth = (done * 10).checked_div(total).unwrap_or(10);
            if self.last_tenth.0 != stage || self.last_tenth.1 != tenth {
                eprintln!("{}: {stage} {done}/{total}", self.name);
                self.last_tenth = (stage.to_string(), tenth);
            }
            return;
        }
        if self.current.as_ref().map(|c| c.0.as_str()) != Some(stage) {
            self.finish();
            let bar = self.bars.add(indicatif::ProgressBar::new(total));
            bar.set_style(self.style.clone());
            bar.set_prefix(self.name.clone());
            bar.set_message(stage.to_string());
            self.current = Some((stage.to_string(), bar));
        }
        if let Some((_, bar)) = &self.current {
            bar.set_length(total);
            bar.set_position(done);
        }
    }

    pub(super) fn finish(&mut self) {
        if let Some((_, bar)) = self.current.take() {
            bar.finish();
        }
    }
}
