//! The `.pth` reader (`pica::io::pth`) on archives written by real `torch.save`
//! (`scripts/make_pth_fixtures.py` → `tests/fixtures/pth/`). Every expected value is recomputed
//! here from the closed forms the script documents (`base = arange(12).reshape(3, 4) * 0.25 - 1`),
//! not read from a second file.

use pica::Error;
use pica::io::pth::{PthTensor, StateDict, read_state_dict};
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/pth")
        .join(name)
}

/// `base[i][j] = (4 i + j) * 0.25 - 1`, shape [3, 4].
fn base(i: usize, j: usize) -> f32 {
    (4 * i + j) as f32 * 0.25 - 1.0
}

fn base_tensor() -> PthTensor {
    PthTensor {
        shape: vec![3, 4],
        data: (0..3)
            .flat_map(|i| (0..4).map(move |j| base(i, j)))
            .collect(),
    }
}

fn get<'a>(dict: &'a StateDict, key: &str) -> &'a PthTensor {
    dict.get(key)
        .unwrap_or_else(|| panic!("missing {key}; keys: {:?}", dict.keys().collect::<Vec<_>>()))
}

fn keys(dict: &StateDict) -> Vec<&str> {
    dict.keys().map(String::as_str).collect()
}

#[test]
fn contiguous_tensors_and_a_scalar() {
    let dict = read_state_dict(&fixture("contiguous.pth"), None).unwrap();
    assert_eq!(keys(&dict), ["base", "scalar", "vec"]);
    assert_eq!(get(&dict, "base"), &base_tensor());
    assert_eq!(
        get(&dict, "vec"),
        &PthTensor {
            shape: vec![5],
            data: vec![0.0, 1.0, 2.0, 3.0, 4.0]
        }
    );
    let scalar = get(&dict, "scalar");
    assert!(scalar.shape.is_empty());
    assert_eq!(scalar.numel(), 1);
    assert_eq!(scalar.data, [2.5]);
}

#[test]
fn views_are_gathered_to_c_order_with_offsets_and_strides() {
    let dict = read_state_dict(&fixture("views.pth"), None).unwrap();
    assert_eq!(get(&dict, "base"), &base_tensor());

    // base.t(): [4, 3], strides (1, 4) in the shared storage.
    let t = get(&dict, "transposed");
    assert_eq!(t.shape, [4, 3]);
    for j in 0..4 {
        for i in 0..3 {
            assert_eq!(t.data[j * 3 + i], base(i, j), "transposed[{j}][{i}]");
        }
    }
    // base[1]: offset 4 into the same storage.
    let row1 = get(&dict, "row1");
    assert_eq!(row1.shape, [4]);
    assert_eq!(row1.data, (0..4).map(|j| base(1, j)).collect::<Vec<_>>());
    // base[1:, ::2]: offset 4, strides (4, 2).
    let cols = get(&dict, "cols");
    assert_eq!(cols.shape, [2, 2]);
    assert_eq!(cols.data, [base(1, 0), base(1, 2), base(2, 0), base(2, 2)]);
    // base[2:3, 1:2].expand(2, 3): strides (0, 0), every element base[2][1].
    let expanded = get(&dict, "expanded");
    assert_eq!(expanded.shape, [2, 3]);
    assert_eq!(expanded.data, [base(2, 1); 6]);
    // arange(10)[6:]: offset 6 of a storage only this view reaches.
    let tail = get(&dict, "tail");
    assert_eq!(tail.shape, [4]);
    assert_eq!(tail.data, [6.0, 7.0, 8.0, 9.0]);
}

#[test]
fn every_real_dtype_converts_to_f32() {
    let dict = read_state_dict(&fixture("dtypes.pth"), None).unwrap();
    let first6: Vec<f32> = (0..6).map(|k| base(k / 4, k % 4)).collect();
    // The values are multiples of 0.25 in [-1, 0.25]: exact in f16 and bf16.
    for key in ["f64", "f16", "bf16"] {
        let t = get(&dict, key);
        assert_eq!(t.shape, [6], "{key}");
        assert_eq!(t.data, first6, "{key}");
    }
    assert_eq!(get(&dict, "i64").data, [-2.0, -1.0, 0.0, 1.0, 2.0, 3.0]);
    assert_eq!(get(&dict, "bool").data, [1.0, 0.0, 1.0, 1.0, 0.0, 0.0]);
    assert_eq!(
        get(&dict, "u8").data,
        [0.0, 40.0, 80.0, 120.0, 160.0, 200.0]
    );
}

#[test]
fn hood_checkpoint_layout_reads_the_training_module_only() {
    let path = fixture("checkpoint.pth");
    let dict = read_state_dict(&path, Some("training_module")).unwrap();
    assert_eq!(
        keys(&dict),
        [
            "model._acc_count",
            "model.extra.deep.w",
            "model.lin.bias",
            "model.lin.weight",
            "model.norm.bias",
            "model.norm.weight",
        ]
    );
    // Linear(2, 3).weight is [out, in] = base[:, :2].
    let w = get(&dict, "model.lin.weight");
    assert_eq!(w.shape, [3, 2]);
    assert_eq!(
        w.data,
        (0..3)
            .flat_map(|i| (0..2).map(move |j| base(i, j)))
            .collect::<Vec<_>>()
    );
    assert_eq!(get(&dict, "model.lin.bias").data, [0.5, -0.5, 1.5]);
    assert_eq!(get(&dict, "model.norm.weight").data, [1.0; 3]);
    assert_eq!(get(&dict, "model.norm.bias").data, [0.0; 3]);
    let count = get(&dict, "model._acc_count");
    assert_eq!(
        (count.shape.as_slice(), count.data.as_slice()),
        (&[1][..], &[7.0][..])
    );
    assert_eq!(
        get(&dict, "model.extra.deep.w").data,
        (0..4).map(|j| base(0, j)).collect::<Vec<_>>()
    );

    // Without the key the whole object is walked: the optimizer's moment tensors appear too,
    // under their own paths, and the non-tensor config is still skipped.
    let all = read_state_dict(&path, None).unwrap();
    assert!(all.contains_key("training_module.model.lin.weight"));
    assert!(all.keys().any(|k| k.starts_with("optimizer.state.")));
    assert!(!all.keys().any(|k| k.starts_with("config")));
}

/// The error's text, which must name the file.
fn error_text(path: &Path, key: Option<&str>) -> String {
    let err = read_state_dict(path, key).expect_err("a bad file must be an error");
    let text = err.to_string();
    assert!(
        text.contains(&path.display().to_string()),
        "error does not name the file: {text}"
    );
    text
}

#[test]
fn missing_top_level_key_lists_the_keys_present() {
    let path = fixture("checkpoint.pth");
    let text = error_text(&path, Some("state_dict"));
    assert!(text.contains("state_dict"), "{text}");
    assert!(
        text.contains("training_module") && text.contains("optimizer"),
        "{text}"
    );
}

#[test]
fn a_missing_file_is_an_io_error() {
    let path = fixture("does_not_exist.pth");
    let err = read_state_dict(&path, None).unwrap_err();
    assert!(matches!(err, Error::Io { .. }), "{err}");
}

#[test]
fn corrupted_archives_are_errors_naming_the_problem() {
    // No data.pkl in the archive.
    let text = error_text(&fixture("no_pickle.pth"), None);
    assert!(text.contains("data.pkl"), "{text}");

    // A storage cut short: the tensor that needs it is named.
    let text = error_text(&fixture("truncated_storage.pth"), None);
    assert!(text.contains("base"), "{text}");

    // complex64 has no f32 form.
    let text = error_text(&fixture("complex.pth"), None);
    assert!(text.to_lowercase().contains("complex"), "{text}");

    let dir = std::env::temp_dir().join(format!("pica-pth-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();

    // Not a zip (nor any other torch container).
    let not_zip = dir.join("not_zip.pth");
    std::fs::write(&not_zip, b"this is not a torch checkpoint\n").unwrap();
    error_text(&not_zip, None);

    // A valid archive truncated in the middle (its central directory is gone).
    let bytes = std::fs::read(fixture("contiguous.pth")).unwrap();
    let truncated = dir.join("truncated.pth");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    error_text(&truncated, None);

    // An empty file.
    let empty = dir.join("empty.pth");
    std::fs::write(&empty, b"").unwrap();
    error_text(&empty, None);

    std::fs::remove_dir_all(&dir).unwrap();
}

// ------------------------------------------------------------ HOOD's own checkpoint (latent 16)

const LATENT: usize = 16;

fn hood_fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/cloth/hood_gnn")
        .join(name)
}

/// Every key and shape of a HOOD postcvpr `Runner.state_dict()` (research note anchor-hood.md
/// §6), with the widths at latent `w`.
fn postcvpr_keys(w: usize) -> Vec<(String, Vec<usize>)> {
    let mut keys: Vec<(String, Vec<usize>)> = vec![
        ("model.nodetype_embedding.weight".into(), vec![9, 9]),
        ("model.vertexlevel_embedding.weight".into(), vec![4, 4]),
    ];
    for (name, c) in [
        ("output", 3),
        ("node", 21),
        ("mesh_edge", 9),
        ("world_edge", 9),
    ] {
        let p = format!("model._{name}_normalizer");
        keys.push((format!("{p}._acc_count"), vec![1]));
        keys.push((format!("{p}._num_accumulations"), vec![1]));
        keys.push((format!("{p}._acc_sum"), vec![1, c]));
        keys.push((format!("{p}._acc_sum_squared"), vec![1, c]));
    }
    // MLP(in → w → w → out) at `.layers.{0,2,4}`, followed by LayerNorm(out) at `ln` if any.
    let mut mlp = |prefix: String, input: usize, out: usize, ln: Option<String>| {
        for (i, (o, n)) in [(w, input), (w, w), (out, w)].into_iter().enumerate() {
            keys.push((format!("{prefix}.layers.{}.weight", 2 * i), vec![o, n]));
            keys.push((format!("{prefix}.layers.{}.bias", 2 * i), vec![o]));
        }
        if let Some(ln) = ln {
            keys.push((format!("{ln}.weight"), vec![out]));
            keys.push((format!("{ln}.bias"), vec![out]));
        }
    };
    let m = "model._learned_model";
    let seq = |p: &str| (format!("{p}.0"), Some(format!("{p}.1")));
    let (p, ln) = seq(&format!("{m}.node_encoder"));
    mlp(p, 24, w, ln);
    for (set, input) in [
        ("mesh", 12),
        ("coarse0", 12),
        ("coarse1", 12),
        ("coarse2", 12),
        ("world", 9),
    ] {
        let (p, ln) = seq(&format!("{m}.edgeset_encoders.{set}"));
        mlp(p, input, w, ln);
    }
    // levels.L.S: edge MLPs per edge key, node MLP on [h, one aggregate per edge key].
    let level_keys: [&[&str]; 5] = [
        &["coarse_edge0", "mesh_edge", "world_edge"],
        &["coarse_edge0", "coarse_edge1", "world_edge"],
        &["coarse_edge1", "world_edge"],
        &["coarse_edge0", "coarse_edge1", "world_edge"],
        &["coarse_edge0", "mesh_edge", "world_edge"],
    ];
    for (l, edge_keys) in level_keys.iter().enumerate() {
        for s in 0..3 {
            let block = format!("{m}.levels.{l}.{s}");
            for k in *edge_keys {
                let (p, ln) = seq(&format!("{block}.edge_processor_dict.{k}"));
                mlp(p, 3 * w, w, ln);
            }
            let (p, ln) = seq(&format!("{block}.node_processor_dict.node"));
            mlp(p, (1 + edge_keys.len()) * w, w, ln);
        }
    }
    mlp(format!("{m}.decoder"), w, 3, None);
    keys
}

#[test]
fn hood_checkpoint_has_every_postcvpr_key_and_shape() {
    let dict = read_state_dict(&hood_fixture("weights.pth"), Some("training_module")).unwrap();
    let expected = postcvpr_keys(LATENT);
    let mut missing = vec![];
    for (key, shape) in &expected {
        match dict.get(key) {
            Some(t) => assert_eq!(&t.shape, shape, "{key}"),
            None => missing.push(key.as_str()),
        }
    }
    assert!(missing.is_empty(), "missing keys: {missing:?}");
    assert_eq!(dict.len(), expected.len(), "unexpected extra keys");
    for (key, t) in &dict {
        assert_eq!(t.data.len(), t.numel(), "{key}");
        assert!(t.data.iter().all(|v| v.is_finite()), "{key}");
    }
    // HOOD postcvpr at width 128 has 5 146 944 parameters, 92 of them the normalisers' statistics.
    let params: usize = expected
        .iter()
        .filter(|(k, _)| !k.contains("_normalizer"))
        .map(|(_, s)| s.iter().product::<usize>())
        .sum();
    assert_eq!(params, 86_224 - 92);
    let at_128: usize = postcvpr_keys(128)
        .iter()
        .filter(|(k, _)| !k.contains("_normalizer"))
        .map(|(_, s)| s.iter().product::<usize>())
        .sum();
    assert_eq!(at_128, 5_146_944 - 92);
}

/// HOOD's normaliser (utils/normalization.py): mean = Σx / max(n, 1),
/// std = max(sqrt(max(Σx²/n − mean², 0)), 1e-8).
fn mean_std(dict: &StateDict, name: &str) -> (Vec<f32>, Vec<f32>) {
    let p = format!("model._{name}_normalizer");
    let n = get(dict, &format!("{p}._acc_count")).data[0].max(1.0);
    let sum = &get(dict, &format!("{p}._acc_sum")).data;
    let sq = &get(dict, &format!("{p}._acc_sum_squared")).data;
    let mean: Vec<f32> = sum.iter().map(|s| s / n).collect();
    let std = sq
        .iter()
        .zip(&mean)
        .map(|(q, m)| (q / n - m * m).max(0.0).sqrt().max(1e-8))
        .collect();
    (mean, std)
}

fn npz_rows(npz: &mut pica::io::npz::NpzArchive, name: &str) -> (usize, usize, Vec<f32>) {
    let a = npz.f32(name).unwrap();
    let (r, c) = (a.shape()[0], a.shape()[1]);
    (r, c, a.iter().copied().collect())
}

/// `normalised[:, :cols] == (raw[:, :cols] − mean) / std` (within f32 rounding).
fn assert_normalised(raw: &[f32], norm: &[f32], width: usize, mean: &[f32], std: &[f32]) {
    let cols = mean.len();
    let mut worst = 0f32;
    for (r, n) in raw.chunks(width).zip(norm.chunks(width)) {
        for c in 0..cols {
            let want = (r[c] - mean[c]) / std[c];
            worst = worst.max((n[c] - want).abs() / want.abs().max(1.0));
        }
        assert_eq!(
            &r[cols..],
            &n[cols..],
            "un-normalised columns must pass through"
        );
    }
    assert!(worst < 1e-4, "worst relative error {worst}");
}

#[test]
fn hood_normaliser_statistics_reproduce_the_fixture_features() {
    let dict = read_state_dict(&hood_fixture("weights.pth"), Some("training_module")).unwrap();
    // Four training-mode steps accumulated every normaliser.
    for name in ["output", "node", "mesh_edge", "world_edge"] {
        let n = get(
            &dict,
            &format!("model._{name}_normalizer._num_accumulations"),
        )
        .data[0];
        assert_eq!(n, if name == "mesh_edge" { 16.0 } else { 4.0 }, "{name}");
    }
    let mut npz = pica::io::npz::NpzArchive::open(hood_fixture("step.npz")).unwrap();

    let (mean, std) = mean_std(&dict, "node");
    let (_, w, raw) = npz_rows(&mut npz, "node_features_raw");
    let (_, _, norm) = npz_rows(&mut npz, "node_features");
    assert_normalised(&raw, &norm, w, &mean, &std);

    let (mean, std) = mean_std(&dict, "mesh_edge");
    for (r, n) in [
        ("mesh_edge_features_raw", "mesh_edge_features"),
        ("coarse_edge_features_raw_0", "coarse_edge_features_0"),
        ("coarse_edge_features_raw_1", "coarse_edge_features_1"),
        ("coarse_edge_features_raw_2", "coarse_edge_features_2"),
    ] {
        let (_, w, raw) = npz_rows(&mut npz, r);
        let (_, _, norm) = npz_rows(&mut npz, n);
        assert_normalised(&raw, &norm, w, &mean, &std);
    }

    let (mean, std) = mean_std(&dict, "world_edge");
    let (_, w, raw) = npz_rows(&mut npz, "world_edge_features_raw");
    let (_, _, norm) = npz_rows(&mut npz, "world_edge_features");
    assert_normalised(&raw, &norm, w, &mean, &std);

    // The output normaliser de-normalises the decoder: a = out · std + mean.
    let (mean, std) = mean_std(&dict, "output");
    let (_, _, out) = npz_rows(&mut npz, "decoder_output");
    let (_, _, acc) = npz_rows(&mut npz, "acceleration");
    for (o, a) in out.chunks(3).zip(acc.chunks(3)) {
        for c in 0..3 {
            let want = o[c] * std[c] + mean[c];
            assert!(
                (a[c] - want).abs() <= 1e-6 + 1e-5 * want.abs(),
                "{a:?} vs {want}"
            );
        }
    }
}
