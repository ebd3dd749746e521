//! The helper's behaviour under CI, in a binary of its own so that setting
//! `CI` cannot race with other tests.

use penumbra_testenv::{skip_environment, skip_or_fail};

#[test]
fn a_setup_skip_fails_under_ci_and_an_environmental_one_does_not() {
    std::env::set_var("CI", "true");
    let failed = std::panic::catch_unwind(|| skip_or_fail("a tool setup installs is missing"));
    assert!(failed.is_err(), "a setup skip under CI must fail the test");
    skip_environment("no display here");
    std::env::set_var("CI", "false");
    skip_or_fail("a tool setup installs is missing, outside CI");
}
