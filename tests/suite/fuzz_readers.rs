//! Mutation fuzzing of the file readers on stable Rust: valid files (a 3DGS PLY, an OBJ, a
//! body-parameter `.npz`, a cloth sequence `.npz`, `calibration.csv`, a training config, a PNG)
//! are damaged by seeded random mutations (bit flips, byte overwrites, truncations, insertions,
//! random headers) and read back. Every read must return (`Ok` or a clean `Err` with a message
//! naming the file), never panic. `FUZZ_CASES` per reader in the default run (seconds); the
//! ignored `fuzz_readers_long` runs 10⁶ cases in all (`cargo test --release --test fuzz_readers
//! -- --ignored`).

use crate::common;

use pica::export::gaussian_ply::parse_gaussian_ply;
use pica::export::{GaussianCloud, write_gaussian_ply};
use std::path::{Path, PathBuf};

const FUZZ_CASES: usize = 300;

/// xorshift64*: seeded, reproducible.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// One to four random mutations of `bytes`.
fn mutate(bytes: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut b = bytes.to_vec();
    for _ in 0..1 + rng.below(4) {
        match rng.below(6) {
            0 if !b.is_empty() => {
                let i = rng.below(b.len());
                b[i] ^= 1 << rng.below(8);
            }
            1 if !b.is_empty() => {
                let i = rng.below(b.len());
                b[i] = rng.next() as u8;
            }
            2 => {
                let n = rng.below(b.len() + 1);
                b.truncate(n);
            }
            3 => {
                let i = rng.below(b.len() + 1);
                let extra: Vec<u8> = (0..1 + rng.below(16)).map(|_| rng.next() as u8).collect();
                b.splice(i..i, extra);
            }
            4 if b.len() > 8 => {
                // A run of bytes from elsewhere in the file (lengths and offsets that look valid).
                let (from, to) = (rng.below(b.len() - 4), rng.below(b.len() - 4));
                let chunk = b[from..from + 4].to_vec();
                b[to..to + 4].copy_from_slice(&chunk);
            }
            _ => {
                let n = rng.below(64).min(b.len());
                for x in b.iter_mut().take(n) {
                    *x = rng.next() as u8;
                }
            }
        }
    }
    b
}

type Reader = Box<dyn Fn(&Path, &[u8]) -> Result<(), String>>;

fn readers(dir: &Path) -> Vec<(&'static str, Vec<u8>, Reader)> {
    let root = common::root();
    let mut out: Vec<(&'static str, Vec<u8>, Reader)> = Vec::new();

    let cloud = GaussianCloud::new(
        vec![[0.0, 0.1, 0.2], [0.3, 0.4, 0.5]],
        vec![[-3.0; 3]; 2],
        vec![[1.0, 0.0, 0.0, 0.0]; 2],
        vec![0.5; 2],
        pica::splat::sh::ShDegree::new(1).unwrap(),
        vec![0.25; 2 * 4 * 3],
    )
    .unwrap();
    let ply = dir.join("seed.ply");
    write_gaussian_ply(&ply, &cloud).unwrap();
    out.push((
        "ply",
        std::fs::read(&ply).unwrap(),
        Box::new(|p, b| {
            parse_gaussian_ply(p, b)
                .map(|_| ())
                .map_err(|e| e.to_string())
        }),
    ));

    let cap = dir.join("capture");
    common::generate_tiny_capture(&cap);
    let obj = std::fs::read(cap.join("ground_truth/garment_rest.obj")).unwrap();
    out.push((
        "obj",
        obj,
        Box::new(|p, b| {
            pica::geometry::parse_obj(&String::from_utf8_lossy(b), p)
                .map(|_| ())
                .map_err(|e| e.to_string())
        }),
    ));

    let file_reader = |f: fn(&Path) -> Result<(), String>| -> Reader {
        Box::new(move |p, b| {
            std::fs::write(p, b).unwrap();
            f(p)
        })
    };
    out.push((
        "smpl_params.npz",
        std::fs::read(cap.join("smpl_params.npz")).unwrap(),
        file_reader(|p| {
            pica::body::smpl_params::load_smpl_params(p)
                .map(|_| ())
                .map_err(|e| e.to_string())
        }),
    ));
    out.push((
        "cloth.npz",
        std::fs::read(cap.join("ground_truth/cloth.npz")).unwrap(),
        file_reader(|p| {
            pica::cloth::eval::EvalSequence::load_npz(p)
                .map(|_| ())
                .map_err(|e| e.to_string())
        }),
    ));
    out.push((
        "png",
        std::fs::read(cap.join("rgbs/Cam001/Cam001_rgb000000.png")).unwrap(),
        file_reader(|p| {
            pica::capture::image_io::read_rgb(p, (64, 64))
                .map(|_| ())
                .map_err(|e| e.to_string())
        }),
    ));
    out.push((
        "calibration.csv",
        std::fs::read(cap.join("calibration.csv")).unwrap(),
        Box::new(|p, b| {
            pica::capture::Calibration::parse(p, &String::from_utf8_lossy(b))
                .map(|_| ())
                .map_err(|e| e.to_string())
        }),
    ));
    out.push((
        "train.toml",
        std::fs::read(root.join("configs/demo.toml")).unwrap(),
        Box::new(|p, b| {
            pica::config::parse_config::<pica::train::config::TrainConfig>(
                p,
                &String::from_utf8_lossy(b),
                &[],
            )
            .map(|_| ())
            .map_err(|e| e.to_string())
        }),
    ));
    out
}

fn fuzz(cases: usize, seed: u64) {
    let dir: PathBuf =
        std::env::temp_dir().join(format!("pica-fuzz-{}-{seed}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let readers = readers(&dir);
    let mut rng = Rng(seed | 1);
    let mut report = Vec::new();
    for (name, valid, read) in &readers {
        let path = dir.join(format!("fuzzed-{name}"));
        // The unmutated file reads.
        read(&path, valid).unwrap_or_else(|e| panic!("{name}: the valid file fails: {e}"));
        let (mut ok, mut err) = (0usize, 0usize);
        for case in 0..cases {
            let bytes = mutate(valid, &mut rng);
            let result =
                std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| read(&path, &bytes)));
            match result {
                Ok(Ok(())) => ok += 1,
                Ok(Err(e)) => {
                    assert!(
                        e.contains(&*path.to_string_lossy()) || e.contains(name),
                        "{name} case {case}: the error does not name the file: {e}"
                    );
                    err += 1;
                }
                Err(_) => {
                    let keep = dir.with_extension(format!("panic-{name}"));
                    std::fs::write(&keep, &bytes).unwrap();
                    panic!(
                        "{name} case {case} panicked; input kept at {}",
                        keep.display()
                    );
                }
            }
        }
        report.push(format!("{name}: {ok} read, {err} clean errors"));
    }
    let _ = std::fs::remove_dir_all(&dir);
    eprintln!("{}", report.join("; "));
}

#[test]
fn fuzzed_files_never_panic_a_reader() {
    fuzz(FUZZ_CASES, 0x9e37_79b9_7f4a_7c15);
}

#[test]
#[ignore = "long: 10^6 mutated files in all"]
fn fuzz_readers_long() {
    fuzz(1_000_000 / 7 + 1, 0x5eed);
}

#[test]
fn a_binary_ply_one_byte_short_is_an_error_not_a_panic() {
    // Found by fuzz_readers_long (case 5715): the header's size check allowed a byte of slack.
    let dir = std::env::temp_dir().join(format!("pica-fuzz-short-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cloud = GaussianCloud::new(
        vec![[0.0; 3]; 3],
        vec![[-3.0; 3]; 3],
        vec![[1.0, 0.0, 0.0, 0.0]; 3],
        vec![0.5; 3],
        pica::splat::sh::ShDegree::new(0).unwrap(),
        vec![0.25; 3 * 3],
    )
    .unwrap();
    let path = dir.join("short.ply");
    write_gaussian_ply(&path, &cloud).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert!(parse_gaussian_ply(&path, &bytes).is_ok());
    let err = parse_gaussian_ply(&path, &bytes[..bytes.len() - 1])
        .expect_err("one byte short")
        .to_string();
    assert!(
        err.contains("short.ply") && err.contains("element vertex"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
