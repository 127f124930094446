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
