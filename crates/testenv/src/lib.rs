//! How a test that cannot run here says so.
//!
//! Every early return of a test goes through [`skip`] (or its shorthands),
//! which prints the reason straight to the process's stderr (past the test
//! harness's output capture, so a skip shows even when the test passes) and
//! decides whether skipping is acceptable:
//!
//! - [`Cause::Setup`]: something `scripts/ensure-deps.sh` installs or CI's
//!   environment provides is missing (a tool such as `Xvfb` or `xwd`, a
//!   font, the shared test models beside the checkout, a driver feature
//!   that lavapipe on Mesa 25 has). Under CI this panics: a skip there
//!   means the setup is incomplete, and a silent one would hide it.
//! - [`Cause::Environment`]: legitimately absent on a developer's machine
//!   (no display, a GPU without an optional feature). It only prints, CI or not.
//!
//! CI is recognised by the `CI` environment variable (`.ci/run` runs with
//! `CI=true`); empty, `0` and `false` mean not CI.
//!
//! This crate has no dependencies, so any test crate of the workspace can use
//! it without cycles.

use std::io::Write;

/// Why a test cannot do (part of) its work here.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cause {
    /// The setup script or CI's environment should have provided it: fails under CI.
    Setup,
    /// Legitimately missing on some developer machines: only printed.
    Environment,
}

/// What [`skip`] does with a skip.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Print the reason and let the test return.
    Skip,
    /// Print the reason and fail the test.
    Fail,
}

/// Whether a value of the `CI` variable means "running under CI".
pub fn is_ci_value(value: Option<&str>) -> bool {
    value.is_some_and(|v| !matches!(v.trim().to_ascii_lowercase().as_str(), "" | "0" | "false"))
}

/// Whether the tests run under CI (see the crate docs).
pub fn in_ci() -> bool {
    is_ci_value(std::env::var("CI").ok().as_deref())
}

/// The verdict for a skip of `cause`, under CI or not.
pub fn verdict(cause: Cause, ci: bool) -> Verdict {
    match (cause, ci) {
        (Cause::Setup, true) => Verdict::Fail,
        _ => Verdict::Skip,
    }
}

/// Reports that the calling test skips (part of) its work because of
/// `reason`, and panics when `cause` is [`Cause::Setup`] under CI. When it
/// returns, the caller leaves the work out (usually by returning).
#[track_caller]
pub fn skip(cause: Cause, reason: &str) {
    let thread = std::thread::current();
    let test = thread.name().unwrap_or("a test");
    let verdict = verdict(cause, in_ci());
    let line = match verdict {
        Verdict::Skip => format!("SKIPPED `{test}`: {reason}"),
        Verdict::Fail => format!(
            "FAILED `{test}`: {reason} (scripts/ensure-deps.sh or CI's environment should provide this; CI is set, so a skip is an error)"
        ),
    };
    if verdict == Verdict::Fail {
        panic!("{line}");
    }
    // Straight to the stderr stream: `eprintln!` would be captured with the
    // passing test's output and never shown.
    let _ = writeln!(std::io::stderr(), "{line}");
}

/// [`skip`] with [`Cause::Setup`]: a missing tool, file or driver feature
/// that setup should have provided.
#[track_caller]
pub fn skip_or_fail(reason: &str) {
    skip(Cause::Setup, reason);
}

/// [`skip`] with [`Cause::Environment`]: legitimately missing on a
/// developer's machine; never fails.
#[track_caller]
pub fn skip_environment(reason: &str) {
    skip(Cause::Environment, reason);
}

/// The first directory of `PATH` holding an executable file `name`.
pub fn find_program(name: &str) -> Option<std::path::PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|dir| dir.join(name))
        .find(|p| p.is_file())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ci_values() {
        assert!(is_ci_value(Some("true")));
        assert!(is_ci_value(Some("1")));
        assert!(is_ci_value(Some("yes")));
        assert!(!is_ci_value(None));
        assert!(!is_ci_value(Some("")));
        assert!(!is_ci_value(Some("0")));
        assert!(!is_ci_value(Some("False")));
    }

    #[test]
    fn only_setup_skips_fail_and_only_under_ci() {
        assert_eq!(verdict(Cause::Setup, true), Verdict::Fail);
        assert_eq!(verdict(Cause::Setup, false), Verdict::Skip);
        assert_eq!(verdict(Cause::Environment, true), Verdict::Skip);
        assert_eq!(verdict(Cause::Environment, false), Verdict::Skip);
    }

    #[test]
    fn an_environmental_skip_returns() {
        // Whatever `CI` is, an environmental skip only prints.
        skip_environment("testing the helper");
    }

    #[test]
    fn finds_a_program_on_the_path_and_not_a_missing_one() {
        assert!(find_program("sh").is_some());
        assert!(find_program("penumbra-no-such-program").is_none());
    }
}
