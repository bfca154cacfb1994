//! A progress bar on a terminal, plain lines otherwise.

use std::io::IsTerminal;

pub struct Progress {
    bar: Option<indicatif::ProgressBar>,
    total: u64,
}

impl Progress {
    pub fn new(total: u64, done: u64) -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = indicatif::ProgressBar::new(total);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{elapsed_precise} [{bar:30}] it {pos}/{len} {msg} (eta {eta})",
                )
                .expect("valid template")
                .progress_chars("=> "),
            );
            b.set_position(done);
            b
        });
        Progress { bar, total }
    }

    /// `actors` is the number of live actors, or `None` in-process.
    pub fn update(&self, it: u64, step: u64, sps: f64, ret: f64, actors: Option<usize>) {
        let live = actors.map_or(String::new(), |n| format!(" | {n} actors"));
        let msg = format!("step {step} | {sps:.0} steps/s | return {ret:.2}{live}");
        match &self.bar {
            Some(b) => {
                b.set_position(it);
                b.set_message(msg);
            }
            None => {
                let every = (self.total / 20).max(1);
                if it.is_multiple_of(every) || it == self.total {
                    eprintln!("iteration {it}/{} {msg}", self.total);
                }
            }
        }
    }

    pub fn println(&self, line: &str) {
        match &self.bar {
            Some(b) => b.println(line),
            None => eprintln!("{line}"),
        }
    }

    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish();
        }
    }
}
