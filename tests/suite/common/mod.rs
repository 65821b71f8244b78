//! Helpers shared by the test crates that include this module (each uses some of them).
#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// The source tree (where the configs and assets live).
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Generates the tiny synthetic capture (`configs/synth-tiny.toml`, about 2 s) into `dir`.
pub fn generate_tiny_capture(dir: &Path) {
    std::env::set_current_dir(root()).unwrap();
    let cfg =
        pica::synth::capture::SynthConfig::load(Some(&root().join("configs/synth-tiny.toml")), &[])
            .unwrap();
    pica::synth::capture::generate(&cfg, dir, false).unwrap();
}

/// The wgpu device (one per test binary), or `None` with the reason printed where a plain
/// `cargo test` shows it (`what` names the test for that message). Panics under `CI=true` when there is no adapter or it lacks f32
/// atomic add, so a broken driver install (e.g. wgpu's silent OpenGL fallback, whose f32 atomics
/// do nothing) cannot hide.
#[cfg(feature = "wgpu")]
pub fn wgpu_device(what: &str) -> Option<burn::tensor::Device> {
    use std::sync::OnceLock;
    static DEVICE: OnceLock<Result<burn::tensor::Device, String>> = OnceLock::new();
    let result = DEVICE.get_or_init(|| {
        let device =
            pica::backend::device(pica::config::BackendKind::Wgpu).map_err(|e| e.to_string())?;
        if !pica::splat::cube::f32_atomic_add_supported() {
            return Err(
                "the wgpu adapter has no f32 atomic add (wgpu's OpenGL fallback?); \
                        install mesa-vulkan-drivers libvulkan1"
                    .to_string(),
            );
        }
        Ok(device)
    });
    match result {
        Ok(device) => Some(device.clone()),
        Err(why) => {
            if std::env::var("CI").is_ok_and(|v| v == "true") {
                panic!("{what} cannot run under CI=true: {why}");
            }
            // Straight to the process's stderr, not `eprintln!`: the test harness captures the
            // macros' output of passing tests, which would hide that this test did not run.
            use std::io::Write;
            let _ = writeln!(
                std::io::stderr().lock(),
                "SKIPPED (not run, counted as passed): {what}: {why}"
            );
            None
        }
    }
}

/// A Gaussian's rotation matrix `R(q̂)` (Hamilton `(w, x, y, z)`, `q̂ = q/|q|`) and the upper
/// triangle `(xx, xy, xz, yy, yz, zz)` of `Σ = R·diag(s)²·Rᵀ`, computed here independently of
/// the library.
pub fn quat_scale_covariance(q: [f64; 4], s: [f64; 3]) -> ([[f64; 3]; 3], [f64; 6]) {
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    let (w, x, y, z) = (q[0] / n, q[1] / n, q[2] / n, q[3] / n);
    let r = [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ];
    let sigma = |a: usize, b: usize| (0..3).map(|k| r[a][k] * s[k] * s[k] * r[b][k]).sum::<f64>();
    let upper = [
        sigma(0, 0),
        sigma(0, 1),
        sigma(0, 2),
        sigma(1, 1),
        sigma(1, 2),
        sigma(2, 2),
    ];
    (r, upper)
}

/// Copies the directory tree `from` into `to` (for tests that damage a copy of a capture).
pub fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), &target).unwrap();
        }
    }
}

/// Every file under `root`, relative path → bytes (to compare two generated trees).
pub fn all_files(root: &Path) -> std::collections::BTreeMap<PathBuf, Vec<u8>> {
    let mut out = std::collections::BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.insert(
                    p.strip_prefix(root).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                );
            }
        }
    }
    out
}

/// Starts `command` (a training run writing into `run`), waits for its first complete
/// checkpoint, lets it run on briefly and SIGKILLs it. Returns its exit status and the
/// iteration of the newest checkpoint that survived (`checkpoints/it-NNNNNNN`).
pub fn sigkill_after_first_checkpoint(
    mut command: std::process::Command,
    run: &Path,
) -> (std::process::ExitStatus, usize) {
    let mut child = command.spawn().unwrap();
    let latest = run.join("checkpoints/latest");
    let start = std::time::Instant::now();
    while !latest.exists() {
        assert!(
            start.elapsed().as_secs() < 300,
            "no checkpoint within 5 min"
        );
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    std::thread::sleep(std::time::Duration::from_millis(120));
    child.kill().unwrap(); // SIGKILL
    let status = child.wait().unwrap();
    let kept = pica::train::checkpoint::latest(run)
        .unwrap()
        .expect("a complete checkpoint survives the kill");
    let iteration = kept.file_name().unwrap().to_str().unwrap()[3..]
        .parse()
        .unwrap();
    (status, iteration)
}

/// Trains `run` on `capture` for two iterations with configs/test.toml plus `extra`
/// overrides (one checkpoint at the end): a real run folder in seconds.
pub fn train_tiny_run(capture: &Path, run: &Path, extra: &[&str]) {
    let mut o: Vec<String> = [
        "train.iterations=2",
        "train.eval_every=0",
        "train.snapshot_every=0",
        "train.checkpoint_every=2",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    o.extend(extra.iter().map(|s| s.to_string()));
    let config = pica::config::load_config(&root().join("configs/test.toml"), &o).unwrap();
    let mut t = pica::train::Trainer::new(config, capture, run, false).unwrap();
    t.run(false).unwrap();
}
