//! Config loading: unknown keys, type errors and range errors name the file and the key;
//! `--set` overrides apply before typing; the resolved config round-trips.

use pica::config::{
    BackendKind, Checker, ConfigError, RuntimeConfig, Validate, apply_override, parse_config,
    save_resolved,
};
use serde::{Deserialize, Serialize};
use std::path::Path;

#[derive(Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
struct StageConfig {
    #[serde(default)]
    runtime: RuntimeConfig,
    rate: f64,
    steps: usize,
}

impl Validate for StageConfig {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError> {
        check.nested("runtime", &self.runtime)?;
        check.positive("rate", self.rate)?;
        check.range("steps", self.steps, 1, 1000)
    }
}

fn parse(text: &str, overrides: &[&str]) -> Result<StageConfig, ConfigError> {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    parse_config(Path::new("configs/stage.toml"), text, &o)
}

#[test]
fn valid_config_parses_with_defaults() {
    let c = parse("rate = 0.5\nsteps = 10\n", &[]).unwrap();
    assert_eq!(c.runtime.backend, BackendKind::Ndarray);
    assert_eq!(c.rate, 0.5);
    assert_eq!(c.steps, 10);
}

#[test]
fn unknown_key_is_rejected_and_named() {
    let e = parse("rate = 0.5\nsteps = 10\n[runtime]\nthread = 2\n", &[]).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("configs/stage.toml"), "{msg}");
    assert!(msg.contains("thread"), "{msg}");
    let e = parse("rate = 0.5\nsteps = 10\nspeed = 3\n", &[]).unwrap_err();
    assert!(e.to_string().contains("speed"), "{e}");
}

#[test]
fn wrong_type_and_bad_enum_are_named() {
    let e = parse("rate = \"fast\"\nsteps = 10\n", &[]).unwrap_err();
    assert!(e.to_string().contains("rate"), "{e}");
    let e = parse(
        "rate = 1.0\nsteps = 10\n[runtime]\nbackend = \"cuda\"\n",
        &[],
    )
    .unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("cuda") && msg.contains("ndarray") && msg.contains("wgpu"),
        "{msg}"
    );
}

#[test]
fn range_errors_name_the_full_key() {
    let e = parse("rate = -1.0\nsteps = 10\n", &[]).unwrap_err();
    assert!(
        matches!(&e, ConfigError::Invalid { key, .. } if key == "rate"),
        "{e}"
    );
    let e = parse("rate = 1.0\nsteps = 0\n", &[]).unwrap_err();
    assert!(e.to_string().contains("`steps`"), "{e}");
    let e = parse("rate = 1.0\nsteps = 5\n[runtime]\nthreads = 5000\n", &[]).unwrap_err();
    assert!(
        matches!(&e, ConfigError::Invalid { key, .. } if key == "runtime.threads"),
        "{e}"
    );
    let e = parse("rate = nan\nsteps = 5\n", &[]).unwrap_err();
    assert!(e.to_string().contains("rate"), "{e}");
}

#[test]
fn overrides_apply_before_typing() {
    let c = parse(
        "rate = 0.5\nsteps = 10\n",
        &["runtime.seed=7", "steps = 20", "runtime.backend=wgpu"],
    )
    .unwrap();
    assert_eq!(c.runtime.seed, 7);
    assert_eq!(c.steps, 20);
    assert_eq!(c.runtime.backend, BackendKind::Wgpu);
    // An override can still be rejected by validation, naming the key.
    let e = parse("rate = 0.5\nsteps = 10\n", &["steps=0"]).unwrap_err();
    assert!(e.to_string().contains("steps"), "{e}");
    // An override of an unknown key is an unknown key.
    let e = parse("rate = 0.5\nsteps = 10\n", &["runtime.sede=1"]).unwrap_err();
    assert!(e.to_string().contains("sede"), "{e}");
}

#[test]
fn malformed_overrides_are_errors() {
    let mut t = toml::Table::new();
    for bad in ["noequals", "=3", "a..b=1"] {
        let e = apply_override(&mut t, bad).unwrap_err();
        assert!(matches!(e, ConfigError::Override { .. }), "{bad}: {e}");
    }
    // Descending into a non-table is an error, not a silent replacement.
    apply_override(&mut t, "rate=1").unwrap();
    assert!(apply_override(&mut t, "rate.x=1").is_err());
    // A bare word is taken as a string.
    apply_override(&mut t, "runtime.backend=ndarray").unwrap();
    assert_eq!(t["runtime"]["backend"].as_str(), Some("ndarray"));
}

#[test]
fn missing_file_names_the_path() {
    let e = pica::config::load_config::<StageConfig>(Path::new("/no/such/stage.toml"), &[])
        .unwrap_err();
    assert!(e.to_string().contains("/no/such/stage.toml"), "{e}");
}

#[test]
fn resolved_config_round_trips() {
    let dir = std::env::temp_dir().join(format!("pica-config-{}", std::process::id()));
    let c = parse("rate = 0.25\nsteps = 3\n", &["runtime.seed=11"]).unwrap();
    let path = save_resolved(&c, &dir).unwrap();
    let back: StageConfig = pica::config::load_config(&path, &[]).unwrap();
    assert_eq!(back, c);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn wgpu_backend_without_feature_is_a_clear_error() {
    if cfg!(feature = "wgpu") {
        return;
    }
    let e = pica::backend::device(BackendKind::Wgpu).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("wgpu") && msg.contains("ndarray"), "{msg}");
}
