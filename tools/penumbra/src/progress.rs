//! What the program says while it builds pipelines.
//!
//! A first run compiles every shader variant with glslang and builds every
//! pipeline (seconds to tens of seconds on lavapipe); later runs read both
//! from the cache folder. The libraries only report build steps
//! ([`BuildEvent`]); this module decides what a person sees:
//! - on a terminal, an `indicatif` spinner with the count and the variant,
//!   shown once a shader must be compiled or the wait has taken a moment,
//!   kept through the first frame (lavapipe compiles each shader with LLVM
//!   at its first draw), and one summary line when it ends;
//! - elsewhere (a log, a test), one line as the first compile starts;
//! - with `--quiet`, nothing.
//!
//! A warm cache compiles nothing, so it prints nothing.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use penumbra_passes::pipelines::{BuildEvent, ProgressHook};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How long building may run silently on a terminal before the spinner shows.
const A_MOMENT: Duration = Duration::from_secs(1);

/// Where progress goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Nothing (`--quiet`).
    Quiet,
    /// One line, for logs and pipes.
    Line,
    /// A live spinner on the terminal.
    Terminal,
}

impl Mode {
    /// `Quiet` when asked, else `Terminal` when stderr is one, else `Line`.
    pub fn detect(quiet: bool) -> Self {
        if quiet {
            Mode::Quiet
        } else if std::io::stderr().is_terminal() {
            Mode::Terminal
        } else {
            Mode::Line
        }
    }
}

/// The one-line notice of a cold start, naming where the results are kept.
pub fn notice(cache_dir: Option<&std::path::Path>) -> String {
    match cache_dir {
        Some(dir) => format!(
            "penumbra: compiling shaders and building pipelines (first run; cached in {}, so later runs skip this)",
            dir.display()
        ),
        None => "penumbra: compiling shaders and building pipelines (caches off: every run does this)"
            .to_string(),
    }
}

#[derive(Default)]
struct State {
    /// Counts stretches, so a delayed show knows whether its stretch ended.
    generation: u64,
    /// The one-line notice is printed once per run.
    announced: bool,
    stretch: Option<Stretch>,
}

/// One stretch of waiting: building pipelines and, on a terminal, the
/// first frame (where the driver compiles its own code for each shader).
struct Stretch {
    started: Instant,
    compiling: bool,
    built: usize,
    /// The spinner (or host bar); drawn once shown.
    bar: ProgressBar,
    shown: bool,
}

/// Turns build steps into what [`Mode`] shows; one per program run, shared
/// by every renderer it creates (clones share the state).
#[derive(Clone)]
pub struct Progress {
    mode: Mode,
    cache_dir: Option<PathBuf>,
    /// A bar already on screen (the benchmark's) that takes the messages
    /// instead of a spinner of its own.
    host: Option<ProgressBar>,
    state: Arc<Mutex<State>>,
}

impl Progress {
    /// Progress in `mode`, naming the cache folder the libraries use.
    pub fn new(mode: Mode) -> Self {
        Self {
            mode,
            cache_dir: penumbra_device::shader::default_cache_dir(),
            host: None,
            state: Arc::default(),
        }
    }

    /// The mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Shows build steps as messages of `bar` on a terminal.
    pub fn with_host(mut self, bar: ProgressBar) -> Self {
        self.host = Some(bar);
        self
    }

    /// A hook for [`penumbra_passes::Renderer::new_with_progress`] and
    /// [`penumbra_passes::Renderer::set_progress`]; `None` when quiet.
    pub fn hook(&self) -> Option<ProgressHook> {
        if self.mode == Mode::Quiet {
            return None;
        }
        let this = self.clone();
        Some(Box::new(move |event: &BuildEvent<'_>| this.on(event)))
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn on(&self, event: &BuildEvent<'_>) {
        match *event {
            BuildEvent::Building { label, cached } => {
                if self.mode == Mode::Line && !cached {
                    let mut s = self.lock();
                    // Only a compile is known to be slow; a warm cache stays silent.
                    if !s.announced {
                        s.announced = true;
                        eprintln!("{}", notice(self.cache_dir.as_deref()));
                    }
                }
                self.update(!cached, |built, compiling| {
                    let what = if compiling {
                        "compiling shaders and building pipelines"
                    } else {
                        "building pipelines"
                    };
                    format!("{what}: {built} done, now {label}")
                });
            }
            BuildEvent::Built { .. } => {
                if let Some(stretch) = self.lock().stretch.as_mut() {
                    stretch.built += 1;
                }
            }
        }
    }

    /// Says on a terminal that the wait goes on in the first frame, where
    /// the driver compiles every shader it meets (the longest part of a
    /// first run on lavapipe when Mesa's own cache is cold too).
    pub fn first_frame(&self) {
        if self.mode == Mode::Terminal {
            self.update(false, |built, _| {
                format!("first frame: the driver compiles the shaders of {built} pipelines at first use")
            });
        }
    }

    /// On a terminal: starts a stretch if none runs, shows it now when
    /// `urgent` (a compile) and otherwise after [`A_MOMENT`], and sets its message.
    fn update(&self, urgent: bool, message: impl FnOnce(usize, bool) -> String) {
        if self.mode != Mode::Terminal {
            return;
        }
        let mut s = self.lock();
        if s.stretch.is_none() {
            s.generation += 1;
            let bar = match &self.host {
                Some(host) => host.clone(),
                None => {
                    let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::hidden());
                    bar.set_style(
                        ProgressStyle::with_template("{spinner} {msg} ({elapsed})")
                            .unwrap_or_else(|_| ProgressStyle::default_spinner()),
                    );
                    bar
                }
            };
            s.stretch = Some(Stretch {
                started: Instant::now(),
                compiling: false,
                built: 0,
                bar,
                // A host bar is on screen already.
                shown: self.host.is_some(),
            });
            let (state, generation) = (self.state.clone(), s.generation);
            // Quick work stays silent: the spinner appears only if the
            // stretch is still running after a moment.
            std::thread::spawn(move || {
                std::thread::sleep(A_MOMENT);
                let mut s = state.lock().unwrap_or_else(|e| e.into_inner());
                if s.generation == generation {
                    if let Some(stretch) = s.stretch.as_mut() {
                        show(stretch);
                    }
                }
            });
        }
        let Some(stretch) = s.stretch.as_mut() else {
            return;
        };
        stretch.compiling |= urgent;
        if urgent {
            show(stretch);
        }
        stretch
            .bar
            .set_message(message(stretch.built, stretch.compiling));
    }

    /// Ends the current stretch: clears the spinner and, when the wait was
    /// long enough to be shown, says in one line what took the time. Work
    /// that comes later (another scene, a debug view) starts a new stretch.
    pub fn finish(&self) {
        let Some(stretch) = self.lock().stretch.take() else {
            return;
        };
        if self.host.is_some() || !stretch.shown {
            return;
        }
        stretch.bar.finish_and_clear();
        let cached = match (&self.cache_dir, stretch.compiling) {
            (Some(dir), true) => format!("; cached in {} for later runs", dir.display()),
            (None, true) => "; caches off".to_string(),
            (_, false) => String::new(),
        };
        eprintln!(
            "penumbra: built {} pipelines and the first frame in {:.1} s{cached}",
            stretch.built,
            stretch.started.elapsed().as_secs_f64()
        );
    }
}

/// Draws a stretch's own spinner from now on.
fn show(stretch: &mut Stretch) {
    if !stretch.shown {
        stretch.shown = true;
        stretch.bar.set_draw_target(ProgressDrawTarget::stderr());
        stretch.bar.enable_steady_tick(Duration::from_millis(120));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn events(p: &Progress, cached: bool) {
        let hook = &mut p.hook().expect("not quiet");
        hook(&BuildEvent::Building { label: "a", cached });
        hook(&BuildEvent::Built {
            label: "a",
            pipelines: 1,
            ms: 1.0,
        });
    }

    #[test]
    fn a_line_is_announced_once_and_only_for_a_compile() {
        let p = Progress::new(Mode::Line);
        events(&p, true);
        assert!(!p.state.lock().unwrap().announced, "a cache hit is silent");
        events(&p, false);
        events(&p, false);
        let s = p.state.lock().unwrap();
        assert!(s.announced);
        assert!(s.stretch.is_none(), "a log draws no spinner");
    }

    #[test]
    fn quiet_has_no_hook_and_the_notice_names_the_folder() {
        assert!(Progress::new(Mode::Quiet).hook().is_none());
        let line = notice(Some(std::path::Path::new("/x/cache")));
        assert!(
            line.contains("first run") && line.contains("/x/cache"),
            "{line}"
        );
        assert!(notice(None).contains("caches off"));
    }
}
