//! The shipped configs parse, and configs/paper.toml is exactly the built-in default.

use sfa_icac::config::Config;
use std::path::Path;

fn load(name: &str) -> Config {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("configs")
        .join(name);
    Config::load(Some(&p)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

#[test]
fn paper_toml_is_the_built_in_default() {
    assert_eq!(load("paper.toml"), Config::default());
}

#[test]
fn smoke_toml_parses() {
    let c = load("smoke.toml");
    assert!(c.collect.steps < Config::default().collect.steps);
}

#[test]
fn options_that_are_off_stay_out_of_the_recorded_config() {
    // Off, `agent.cacla.actor_replay` is not written, so runs recorded before it existed still
    // match the current default; on, it is written and read back.
    let off = Config::default();
    assert!(!off.to_toml().contains("actor_replay"));
    let mut on = Config::default();
    on.agent.cacla.actor_replay = true;
    let text = on.to_toml();
    assert!(text.contains("actor_replay = true"), "{text}");
    assert_eq!(Config::from_toml(&text, "recorded").unwrap(), on);
}
