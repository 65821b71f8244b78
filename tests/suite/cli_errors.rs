//! Bad inputs through the command line, as a user meets them: one table of damaged files and
//! wrong arguments across `render`, `capture info`, `synth`, `train`, `eval`, `cloth simulate`,
//! `cloth eval`, `cloth fit`, `cloth gnn eval|train`, `animate` and `tryon`. For each: exit status 1 (2 for an argument clap
//! rejects), no panic, one `error:` line naming the file (or argument) and the field, and no
//! output left behind where the command had one to write.

use crate::common;

use pica::io::npz::NpzOut;
use std::path::{Path, PathBuf};
use std::process::Command;

struct Case {
    name: &'static str,
    args: Vec<String>,
    /// Every one of these must appear in the error line.
    expect: Vec<String>,
    /// An output the failed command must not have left.
    absent: Option<PathBuf>,
    /// clap's own argument errors exit with 2 and print usage after the error line.
    usage_error: bool,
}

fn case(name: &'static str, args: &[&str], expect: &[&str], absent: Option<&Path>) -> Case {
    Case {
        name,
        args: args.iter().map(|s| s.to_string()).collect(),
        expect: expect.iter().map(|s| s.to_string()).collect(),
        absent: absent.map(Path::to_path_buf),
        usage_error: false,
    }
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn truncate(path: &Path, keep: Option<usize>) {
    let bytes = std::fs::read(path).unwrap();
    let n = keep.unwrap_or(bytes.len() / 2);
    std::fs::write(path, &bytes[..n]).unwrap();
}

/// A binary little-endian 3DGS PLY of `n` Gaussians (SH degree 0); vertex 1's x is NaN when
/// `nan`.
fn write_ply(path: &Path, n: usize, nan: bool) {
    let props = [
        "x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2", "opacity", "scale_0",
        "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3",
    ];
    let mut out = format!("ply\nformat binary_little_endian 1.0\nelement vertex {n}\n");
    for p in props {
        out.push_str(&format!("property float {p}\n"));
    }
    out.push_str("end_header\n");
    let mut bytes = out.into_bytes();
    for i in 0..n {
        let mut v = [
            0.1 * i as f32,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.5,
            0.5,
            0.5,
            1.0,
            -3.0,
            -3.0,
            -3.0,
            1.0,
            0.0,
            0.0,
            0.0,
        ];
        if nan && i == 1 {
            v[0] = f32::NAN;
        }
        for x in v {
            bytes.extend_from_slice(&x.to_le_bytes());
        }
    }
    std::fs::write(path, bytes).unwrap();
}

fn npz_f32(
    path: &Path,
    arrays: &[(&str, Vec<usize>, Vec<f32>)],
    ints: &[(&str, Vec<usize>, Vec<i64>)],
) {
    let mut out = NpzOut::create(path).unwrap();
    for (name, shape, values) in arrays {
        let a = ndarray::ArrayD::from_shape_vec(shape.clone(), values.clone()).unwrap();
        out.add(name, &a).unwrap();
    }
    for (name, shape, values) in ints {
        let a = ndarray::ArrayD::from_shape_vec(shape.clone(), values.clone()).unwrap();
        out.add(name, &a).unwrap();
    }
    out.finish().unwrap();
}

#[test]
fn bad_inputs_fail_with_one_line_naming_the_file_and_field() {
    let root = common::root();
    let work = std::env::temp_dir().join(format!("pica-cli-errors-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&work);
    std::fs::create_dir_all(&work).unwrap();
    let cap = work.join("capture");
    common::generate_tiny_capture(&cap);
    let damaged = |name: &str| -> PathBuf {
        let d = work.join(name);
        common::copy_dir(&cap, &d);
        d
    };
    let tiny_synth = root.join("configs/synth-tiny.toml");
    let test_toml = root.join("configs/test.toml");
    let garment = cap.join("ground_truth/garment_rest.obj");
    let sequence = cap.join("ground_truth/cloth.npz");
    let out = |name: &str| work.join(name);
    let mut cases = Vec::new();

    // render: PLY and calibration readers, argument parsing.
    let ply = work.join("ok.ply");
    write_ply(&ply, 2, false);
    let look = [
        "--eye", "0,0,3", "--target", "0,0,0", "--width", "16", "--height", "16",
    ];
    let render = |ply: &Path, png: &Path| -> Vec<String> {
        let mut v: Vec<String> = ["render", "--ply", s(ply), "--out", s(png)]
            .iter()
            .map(|x| x.to_string())
            .collect();
        v.extend(look.iter().map(|x| x.to_string()));
        v
    };
    let trunc_ply = work.join("trunc.ply");
    write_ply(&trunc_ply, 4, false);
    truncate(&trunc_ply, Some(500));
    let ascii_ply = work.join("ascii.ply");
    std::fs::write(
        &ascii_ply,
        "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n0\n",
    )
    .unwrap();
    let nan_ply = work.join("nan.ply");
    write_ply(&nan_ply, 3, true);
    let png_ply = work.join("notply.ply");
    std::fs::write(&png_ply, b"\x89PNG\r\n\x1a\n garbage").unwrap();
    for (name, file, field) in [
        ("ply truncated", &trunc_ply, "trunc.ply"),
        ("ply without the 3DGS properties", &ascii_ply, "property"),
        (
            "ply with a NaN position",
            &nan_ply,
            "vertex 1 property x/y/z",
        ),
        ("ply that is a PNG", &png_ply, "notply.ply"),
    ] {
        let png = out(&format!("{}.png", name.replace(' ', "_")));
        let mut c = case(name, &[], &[s(file), field], Some(&png));
        c.args = render(file, &png);
        cases.push(c);
    }
    let png = out("eye.png");
    let mut c = case(
        "look-at eye with two coordinates",
        &[
            "render",
            "--ply",
            s(&ply),
            "--out",
            s(&png),
            "--eye",
            "0,3",
            "--target",
            "0,0,0",
        ],
        &["--eye"],
        Some(&png),
    );
    c.usage_error = true;
    cases.push(c);
    let short = work.join("short.csv");
    std::fs::write(
        &short,
        "name,w,h,rx,ry,rz,tx,ty,tz,fx,fy,px,py\nCam001,64,64,0,0\n",
    )
    .unwrap();
    let nan_csv = work.join("nan.csv");
    let calib = std::fs::read_to_string(cap.join("calibration.csv")).unwrap();
    let first_row = calib.lines().nth(1).unwrap();
    let mut cols: Vec<&str> = first_row.split(',').collect();
    cols[9] = "nan";
    std::fs::write(&nan_csv, calib.replacen(first_row, &cols.join(","), 1)).unwrap();
    for (name, csv, camera, expect) in [
        (
            "calibration row too short",
            &short,
            "Cam001",
            vec!["short.csv", "line 2"],
        ),
        (
            "calibration focal NaN",
            &nan_csv,
            "Cam001",
            vec!["nan.csv", "fx"],
        ),
        (
            "camera not in the calibration",
            &cap.join("calibration.csv"),
            "Cam999",
            vec!["Cam999", "calibration.csv"],
        ),
    ] {
        let png = out(&format!("{}.png", name.replace(' ', "_")));
        cases.push(case(
            name,
            &[
                "render",
                "--ply",
                s(&ply),
                "--out",
                s(&png),
                "--calibration",
                s(csv),
                "--camera",
                camera,
            ],
            &expect,
            Some(&png),
        ));
    }

    // capture info: folders, images, calibration, body parameters.
    let d = damaged("no-camera-folder");
    std::fs::remove_dir_all(d.join("rgbs/Cam003")).unwrap();
    cases.push(case(
        "a camera folder missing",
        &["capture", "info", s(&d)],
        &["rgbs/Cam003"],
        None,
    ));
    let d = damaged("truncated-png");
    let bad_png = d.join("rgbs/Cam002/Cam002_rgb000003.png");
    truncate(&bad_png, None);
    cases.push(case(
        "PNG truncated after its header (--check-all decodes)",
        &["capture", "info", s(&d), "--check-all"],
        &["Cam002_rgb000003.png", "image data"],
        None,
    ));
    let d = damaged("text-png");
    std::fs::write(d.join("masks/Cam001/Cam001_mask000002.png"), "not an image").unwrap();
    cases.push(case(
        "a text file named .png",
        &["capture", "info", s(&d), "--check-all"],
        &["Cam001_mask000002.png"],
        None,
    ));
    let d = damaged("calibration-row-missing");
    let c = std::fs::read_to_string(d.join("calibration.csv")).unwrap();
    let kept: Vec<&str> = c.lines().collect();
    std::fs::write(
        d.join("calibration.csv"),
        kept[..kept.len() - 1].join("\n") + "\n",
    )
    .unwrap();
    cases.push(case(
        "a camera folder without a calibration row",
        &["capture", "info", s(&d)],
        &["calibration.csv", "Cam006"],
        None,
    ));
    let d = damaged("wrong-size");
    let small = image::RgbImage::new(10, 10);
    small
        .save(d.join("rgbs/Cam004/Cam004_rgb000000.png"))
        .unwrap();
    cases.push(case(
        "an image of the wrong size",
        &["capture", "info", s(&d)],
        &["Cam004_rgb000000.png", "64x64", "10x10"],
        None,
    ));
    let frames = 8;
    let params = |orient: Vec<f32>| {
        vec![
            ("global_orient", vec![frames, 3], orient),
            ("transl", vec![frames, 3], vec![0.0; frames * 3]),
            ("body_pose", vec![frames, 63], vec![0.0; frames * 63]),
            ("betas", vec![1, 10], vec![0.0; 10]),
        ]
    };
    let d = damaged("nan-params");
    let mut orient = vec![0.0; frames * 3];
    orient[4] = f32::NAN;
    npz_f32(&d.join("smpl_params.npz"), &params(orient), &[]);
    cases.push(case(
        "NaN in the body parameters",
        &["capture", "info", s(&d)],
        &["smpl_params.npz", "global_orient", "NaN"],
        None,
    ));
    let d = damaged("inf-params");
    let mut orient = vec![0.0; frames * 3];
    orient[0] = f32::INFINITY;
    npz_f32(&d.join("smpl_params.npz"), &params(orient), &[]);
    cases.push(case(
        "Inf in the body parameters",
        &["capture", "info", s(&d)],
        &["smpl_params.npz", "global_orient"],
        None,
    ));
    let d = damaged("truncated-params");
    truncate(&d.join("smpl_params.npz"), None);
    cases.push(case(
        "smpl_params.npz truncated",
        &["capture", "info", s(&d)],
        &["smpl_params.npz", "archive"],
        None,
    ));
    let d = damaged("int-params");
    let mut p = params(vec![0.0; frames * 3]);
    p.remove(0);
    npz_f32(
        &d.join("smpl_params.npz"),
        &p,
        &[("global_orient", vec![frames, 3], vec![0; frames * 3])],
    );
    cases.push(case(
        "smpl_params.npz with an integer global_orient",
        &["capture", "info", s(&d)],
        &["smpl_params.npz", "global_orient"],
        None,
    ));

    // synth: configs and an existing capture.
    let o = out("synth-unknown");
    cases.push(case(
        "synth: unknown config key",
        &[
            "synth",
            "--config",
            s(&tiny_synth),
            "--out",
            s(&o),
            "--set",
            "garment.flarex=0.1",
        ],
        &["synth-tiny.toml", "garment.flarex"],
        Some(&o),
    ));
    let o = out("synth-range");
    cases.push(case(
        "synth: value out of range",
        &[
            "synth",
            "--config",
            s(&tiny_synth),
            "--out",
            s(&o),
            "--set",
            "garment.flare=-5",
        ],
        &["garment.flare", "[0, 1]"],
        Some(&o),
    ));
    let bad_toml = work.join("bad.toml");
    std::fs::write(&bad_toml, "[garment\nflare = 0.1\n").unwrap();
    let o = out("synth-toml");
    cases.push(case(
        "synth: malformed TOML",
        &["synth", "--config", s(&bad_toml), "--out", s(&o)],
        &["bad.toml", "line 1"],
        Some(&o),
    ));
    cases.push(case(
        "synth: --out already holds a capture",
        &["synth", "--config", s(&tiny_synth), "--out", s(&cap)],
        &["calibration.csv", "--force"],
        None,
    ));

    // train: configs, the capture's files, an existing run.
    let train = |capture: &Path, run: &Path, extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = [
            "train",
            "--config",
            s(&test_toml),
            "--capture",
            s(capture),
            "--out",
            s(run),
        ]
        .iter()
        .map(|x| x.to_string())
        .collect();
        v.extend(extra.iter().map(|x| x.to_string()));
        v
    };
    let mut push_train = |name: &'static str, capture: &Path, extra: &[&str], expect: &[&str]| {
        let run = out(&format!("run-{}", name.replace([' ', ':'], "_")));
        let mut c = case(name, &[], expect, Some(&run));
        c.args = train(capture, &run, extra);
        cases.push(c);
    };
    push_train(
        "train: unknown key",
        &cap,
        &["--set", "train.bogus=1"],
        &["test.toml", "train.bogus"],
    );
    push_train(
        "train: negative iteration count",
        &cap,
        &["--set", "train.iterations=-1"],
        &["test.toml", "train.iterations"],
    );
    push_train(
        "train: unknown backend",
        &cap,
        &["--set", "runtime.backend=\"cuda\""],
        &["runtime.backend"],
    );
    let d = damaged("train-truncated-png");
    truncate(&d.join("rgbs/Cam001/Cam001_rgb000005.png"), None);
    push_train(
        "train: a training image truncated (decoded before training)",
        &d,
        &[],
        &["Cam001_rgb000005.png", "image data"],
    );
    let d = damaged("train-no-params");
    std::fs::remove_file(d.join("smpl_params.npz")).unwrap();
    push_train("train: no smpl_params.npz", &d, &[], &["smpl_params.npz"]);
    let d = damaged("train-truncated-body");
    truncate(&d.join("body_model.npz"), None);
    push_train(
        "train: body model truncated",
        &d,
        &[],
        &["body_model.npz", "archive"],
    );
    let d = damaged("train-bad-obj");
    std::fs::write(
        d.join("garment_template.obj"),
        "v 0 0 0\nv 1 0 0\nf 1 2 9\n",
    )
    .unwrap();
    push_train(
        "train: clothing template with a bad face",
        &d,
        &[],
        &["garment_template.obj", "line 3"],
    );
    let held = work.join("held-run");
    std::fs::create_dir_all(held.join("checkpoints/it-0000001")).unwrap();
    std::fs::write(held.join("checkpoints/it-0000001/state.json"), "{}").unwrap();
    std::fs::write(held.join("checkpoints/latest"), "it-0000001").unwrap();
    let mut c = case(
        "train: --out already holds a run",
        &[],
        &["held-run", "--resume"],
        None,
    );
    c.args = train(&cap, &held, &[]);
    cases.push(c);

    // eval
    let not_run = work.join("not-a-run");
    std::fs::create_dir_all(&not_run).unwrap();
    cases.push(case(
        "eval: a folder that is not a run",
        &["eval", s(&not_run), "--no-lpips"],
        &["not-a-run", "config.resolved.toml"],
        None,
    ));

    // cloth simulate / eval / gnn
    let bad_obj = work.join("bad.obj");
    std::fs::write(&bad_obj, "v 0 0 0\nv 1 0\nf 1 2 3\n").unwrap();
    let o = out("sim-obj");
    cases.push(case(
        "cloth simulate: OBJ vertex with two coordinates",
        &[
            "cloth",
            "simulate",
            "--garment",
            s(&bad_obj),
            "--frames",
            "2",
            "--out",
            s(&o),
        ],
        &["bad.obj", "line 2"],
        Some(&o),
    ));
    let no_faces = work.join("nofaces.npz");
    npz_f32(
        &no_faces,
        &[("positions", vec![2, 3, 3], vec![0.0; 18])],
        &[],
    );
    let o = out("sim-nofaces");
    cases.push(case(
        "cloth simulate: body motion without faces",
        &[
            "cloth",
            "simulate",
            "--garment",
            s(&garment),
            "--body-motion",
            s(&no_faces),
            "--frames",
            "2",
            "--out",
            s(&o),
        ],
        &["nofaces.npz", "faces"],
        Some(&o),
    ));
    let nan_body = work.join("nanbody.npz");
    let mut pos = vec![0.0; 18];
    pos[0] = f32::NAN;
    npz_f32(
        &nan_body,
        &[("positions", vec![2, 3, 3], pos)],
        &[("faces", vec![1, 3], vec![0, 1, 2])],
    );
    let o = out("sim-nan");
    cases.push(case(
        "cloth simulate: NaN in the body motion",
        &[
            "cloth",
            "simulate",
            "--garment",
            s(&garment),
            "--body-motion",
            s(&nan_body),
            "--frames",
            "2",
            "--out",
            s(&o),
        ],
        &["nanbody.npz", "positions"],
        Some(&o),
    ));
    let o = out("sim-pin");
    cases.push(case(
        "cloth simulate: pinned vertex out of range",
        &[
            "cloth",
            "simulate",
            "--garment",
            s(&garment),
            "--pin",
            "99999",
            "--frames",
            "2",
            "--out",
            s(&o),
        ],
        &["--pin", "99999"],
        Some(&o),
    ));
    let trunc_seq = work.join("seq.npz");
    std::fs::copy(&sequence, &trunc_seq).unwrap();
    truncate(&trunc_seq, None);
    cases.push(case(
        "cloth eval: sequence truncated",
        &["cloth", "eval", s(&trunc_seq)],
        &["seq.npz", "archive"],
        None,
    ));
    let flat_seq = work.join("seq2d.npz");
    npz_f32(
        &flat_seq,
        &[("positions", vec![4, 3], vec![0.0; 12])],
        &[("faces", vec![1, 3], vec![0, 1, 2])],
    );
    cases.push(case(
        "cloth eval: 2-D positions",
        &["cloth", "eval", s(&flat_seq)],
        &["seq2d.npz", "positions"],
        None,
    ));
    let garbage = work.join("garbage.bpk");
    std::fs::write(&garbage, b"PICAGNN1\x05\x00\x00\x00abc").unwrap();
    cases.push(case(
        "cloth gnn eval: a truncated model file",
        &[
            "cloth",
            "gnn",
            "eval",
            "--gnn",
            s(&garbage),
            "--sequence",
            s(&sequence),
        ],
        &["garbage.bpk", "config"],
        None,
    ));
    cases.push(case(
        "cloth gnn eval: material with two numbers",
        &[
            "cloth",
            "gnn",
            "eval",
            "--sequence",
            s(&sequence),
            "--material",
            "1,2",
        ],
        &["--material", "four numbers"],
        None,
    ));
    let o = out("gnn-range");
    cases.push(case(
        "cloth gnn train: probability out of range",
        &[
            "cloth",
            "gnn",
            "train",
            "--out",
            s(&o),
            "--set",
            "train.solver_start_probability=2",
        ],
        &["train.solver_start_probability", "[0, 1]"],
        Some(&o),
    ));
    let o = out("gnn-motion");
    cases.push(case(
        "cloth gnn train: unknown motion kind",
        &[
            "cloth",
            "gnn",
            "train",
            "--out",
            s(&o),
            "--set",
            "data.motions=[\"fly\"]",
        ],
        &["data.motions", "fly"],
        Some(&o),
    ));

    // cloth fit
    let bad_npz = work.join("bad.npz");
    std::fs::write(&bad_npz, b"not a zip archive").unwrap();
    let o = out("fit-npz");
    cases.push(case(
        "cloth fit: a sequence that is not an npz",
        &["cloth", "fit", "--sequence", s(&bad_npz), "--out", s(&o)],
        &["bad.npz", "archive"],
        Some(&o),
    ));
    let o = out("fit-run");
    cases.push(case(
        "cloth fit: --run that is not a run",
        &["cloth", "fit", "--run", s(&not_run), "--out", s(&o)],
        &["--run", "not-a-run", "config.resolved.toml"],
        Some(&o),
    ));
    let o = out("fit-param");
    cases.push(case(
        "cloth fit: an unknown parameter to fit",
        &[
            "cloth",
            "fit",
            "--sequence",
            s(&sequence),
            "--fit",
            "density,bogus",
            "--out",
            s(&o),
        ],
        &["--fit", "bogus", "lame_mu"],
        Some(&o),
    ));

    // animate and tryon, on real (two-iteration) runs
    let run = work.join("tiny-run");
    common::train_tiny_run(&cap, &run, &[]);
    let bare = work.join("bare-run");
    common::train_tiny_run(&cap, &bare, &["data.clothing=\"none\""]);
    let animate = |extra: &[&str], o: &Path| -> Vec<String> {
        let mut v: Vec<String> = ["animate", s(&run), "--out", s(o)]
            .iter()
            .map(|x| x.to_string())
            .collect();
        v.extend(extra.iter().map(|x| x.to_string()));
        v
    };
    let o = out("anim-notrun");
    cases.push(case(
        "animate: a folder that is not a run",
        &["animate", s(&not_run), "--motion", "walk", "--out", s(&o)],
        &["not-a-run", "config.resolved.toml"],
        Some(&o),
    ));
    for (name, extra, expect, tag) in [
        (
            "animate: a motion file that is not an npz",
            vec!["--motion", s(&bad_npz)],
            vec!["bad.npz", "archive"],
            "anim-npz",
        ),
        (
            "animate: a GNN model that does not exist",
            vec!["--motion", "walk", "--cloth", "gnn", "--gnn", "missing.bpk"],
            vec!["missing.bpk"],
            "anim-gnn",
        ),
        (
            "animate: an unknown camera",
            vec!["--motion", "walk", "--camera", "Cam999"],
            vec!["--camera", "Cam999"],
            "anim-cam",
        ),
        (
            "animate: zero frames",
            vec!["--motion", "walk", "--frames", "0"],
            vec!["--frames 0"],
            "anim-frames",
        ),
        (
            "animate: a zero image size",
            vec!["--motion", "walk", "--size", "0x10"],
            vec!["--size", "1..=8192"],
            "anim-size",
        ),
        (
            "animate: an amplitude past the joint limits",
            vec!["--motion", "squat", "--amplitude", "1.5"],
            vec!["--amplitude 1.5", "(0, 1.25]"],
            "anim-amp",
        ),
        (
            "animate: a speed for a motion file",
            vec!["--motion", s(&sequence), "--speed", "2"],
            vec!["--speed", "procedural motion", "cloth.npz"],
            "anim-speed",
        ),
        (
            "animate: a physics driver on an avatar without clothing",
            vec!["--motion", "walk", "--cloth", "solver"],
            vec!["--cloth solver", "clothing"],
            "anim-bare",
        ),
    ] {
        let o = out(tag);
        let mut c = case(name, &[], &expect, Some(&o));
        c.args = animate(&extra, &o);
        if tag == "anim-bare" {
            c.args[1] = s(&bare).to_string();
        }
        cases.push(c);
    }
    for (name, wearer, garment, extra, expect, tag) in [
        (
            "tryon: a wearer that is not a run",
            &not_run,
            &run,
            vec![],
            vec!["--avatar", "not-a-run", "config.resolved.toml"],
            "tryon-notrun",
        ),
        (
            "tryon: a garment run without a clothing layer",
            &run,
            &bare,
            vec![],
            vec!["--garment", "clothing"],
            "tryon-bare",
        ),
        (
            "tryon: a negative margin",
            &run,
            &run,
            vec!["--margin=-1"],
            vec!["margin", "[0, 0.1)"],
            "tryon-margin",
        ),
        (
            "tryon: the solver without a motion",
            &run,
            &run,
            vec!["--cloth", "solver"],
            vec!["--cloth solver", "--motion"],
            "tryon-solver",
        ),
        (
            "tryon: a garment file that is not an avatar file",
            &run,
            &bad_npz,
            vec![],
            vec!["--garment", "bad.npz", "archive"],
            "tryon-file",
        ),
    ] {
        let o = out(tag);
        let mut args = vec!["tryon", "--avatar", s(wearer), "--garment", s(garment)];
        args.extend(extra);
        args.extend(["--out", s(&o)]);
        cases.push(case(name, &args, &expect, Some(&o)));
    }

    let o = out("export-notrun");
    let file = o.join("a.avatar.npz");
    cases.push(case(
        "avatar export: a folder that is not a run",
        &["avatar", "export", "--run", s(&not_run), "--out", s(&file)],
        &["not-a-run", "config.resolved.toml"],
        Some(&file),
    ));
    let o = out("anim-missing");
    let missing = work.join("no-such-avatar");
    cases.push(case(
        "animate: an avatar path that does not exist",
        &["animate", s(&missing), "--motion", "walk", "--out", s(&o)],
        &["no-such-avatar", "run folder", "avatar file"],
        Some(&o),
    ));

    let o = out("anim-pin-rule");
    let mut c = case(
        "animate: an unknown pin rule",
        &[
            "animate",
            s(&missing),
            "--motion",
            "walk",
            "--pin-rule",
            "nearest",
            "--out",
            s(&o),
        ],
        &["--pin-rule", "height-band", "top-loop", "nearest"],
        Some(&o),
    );
    c.usage_error = true;
    cases.push(c);

    assert!(cases.len() >= 30, "{} cases", cases.len());
    eprintln!("{} bad inputs", cases.len());
    let mut failures = Vec::new();
    for c in &cases {
        let run = Command::new(env!("CARGO_BIN_EXE_pica"))
            .args(&c.args)
            .current_dir(&root)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&run.stderr);
        let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
        let error_lines: Vec<&&str> = lines.iter().filter(|l| l.starts_with("error")).collect();
        let line = error_lines.first().map_or("", |l| **l);
        let mut problems = Vec::new();
        let code = run.status.code();
        let want = if c.usage_error { 2 } else { 1 };
        if code != Some(want) {
            problems.push(format!("exit status {code:?}, expected {want}"));
        }
        if stderr.contains("panicked") {
            problems.push("panicked".to_string());
        }
        if error_lines.len() != 1 {
            problems.push(format!("{} error lines", error_lines.len()));
        }
        if !c.usage_error && lines.last() != Some(&line) {
            problems.push("the error is not the last line".to_string());
        }
        for e in &c.expect {
            if !line.contains(e.as_str()) {
                problems.push(format!("the error line lacks {e:?}"));
            }
        }
        if let Some(a) = &c.absent
            && a.exists()
        {
            problems.push(format!("left {}", a.display()));
        }
        if !problems.is_empty() {
            failures.push(format!("{}: {} | {line}", c.name, problems.join(", ")));
        }
    }
    let _ = std::fs::remove_dir_all(&work);
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}
