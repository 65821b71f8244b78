//! Unit tests of the training loop's small parts (checkpoints, metrics log, losses, schedule,
//! sampler, spike guard, plots, ablation specs), moved out of `src/` so that `cargo test` does not
//! compile the library a second time as a unit-test harness.

mod ablate {
    use pica::train::ablate::*;

    #[test]
    fn slugs_and_spec_errors() {
        assert_eq!(slug("Full Model (12 views)"), "full-model-12-views");
        assert_eq!(slug("w/o L_seg"), "w-o-l-seg");
        let p = std::env::temp_dir().join(format!("pica-abl-{}.toml", std::process::id()));
        std::fs::write(&p, "base = \"demo.toml\"\nvariant = []\n").unwrap();
        let e = AblationSpec::load(&p).unwrap_err().to_string();
        assert!(
            e.contains("variant") && e.contains(&p.display().to_string()),
            "{e}"
        );
        std::fs::write(
            &p,
            "base = \"demo.toml\"\n[[variant]]\nname = \"a\"\nsett = []\n",
        )
        .unwrap();
        let e = AblationSpec::load(&p).unwrap_err().to_string();
        assert!(e.contains("sett"), "{e}");
        std::fs::write(
            &p,
            "base = \"d.toml\"\n[[variant]]\nname = \"a\"\nset = [\"x=1\"]\n",
        )
        .unwrap();
        let s = AblationSpec::load(&p).unwrap();
        assert_eq!(s.base_path(&p), p.parent().unwrap().join("d.toml"));
        let _ = std::fs::remove_file(&p);
    }
}

mod checkpoint {
    use pica::train::checkpoint::*;
    use pica::train::spike::SpikeGuard;

    fn ckpt(it: usize) -> Checkpoint {
        Checkpoint {
            state: TrainState {
                iteration: it,
                elapsed_s: it as f64 * 0.5,
                version: "test".into(),
                spike: SpikeGuard::default(),
            },
            avatar: vec![it as u8; 10],
            optimizer: vec![1, 2, 3],
        }
    }

    #[test]
    fn save_load_latest_and_prune() {
        let run = std::env::temp_dir().join(format!("pica-ckpt-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&run);
        assert!(latest(&run).unwrap().is_none());
        for it in [10, 20, 30] {
            save(&run, &ckpt(it), 2).unwrap();
        }
        let dir = latest(&run).unwrap().unwrap();
        assert!(dir.ends_with("it-0000030"));
        let c = load(&dir).unwrap();
        assert_eq!(c.state, ckpt(30).state);
        assert_eq!(c.avatar, vec![30u8; 10]);
        let root = checkpoints_dir(&run);
        assert!(!root.join("it-0000010").exists());
        assert!(root.join("it-0000020").exists());
        // A leftover partial folder from a crash neither counts nor breaks the next save.
        std::fs::create_dir_all(root.join(".it-0000040.partial")).unwrap();
        save(&run, &ckpt(40), 2).unwrap();
        assert!(latest(&run).unwrap().unwrap().ends_with("it-0000040"));
        // A `latest` pointing at a missing folder is an error naming the file.
        std::fs::write(root.join("latest"), "it-0000099").unwrap();
        let e = latest(&run).unwrap_err().to_string();
        assert!(e.contains("latest"), "{e}");
        let _ = std::fs::remove_dir_all(&run);
    }
}

mod log {
    use pica::train::log::*;
    use serde_json::json;

    #[test]
    fn resume_drops_records_past_the_checkpoint() {
        let path = std::env::temp_dir().join(format!("pica-log-{}.jsonl", std::process::id()));
        let _ = std::fs::remove_file(&path);
        let rec = |it: u64, l: f64| {
            json!({"iteration": it, "loss": l})
                .as_object()
                .unwrap()
                .clone()
        };
        {
            let mut log = MetricsLog::open(&path, 0).unwrap();
            for it in 0..10 {
                log.write(&rec(it, it as f64)).unwrap();
            }
        }
        {
            let mut log = MetricsLog::open(&path, 5).unwrap();
            log.write(&rec(5, 50.0)).unwrap();
        }
        let s = series(&read_records(&path).unwrap(), "loss");
        assert_eq!(s.len(), 6);
        assert_eq!(s[5], (5.0, 50.0));
        assert_eq!(s[4], (4.0, 4.0));
        let _ = std::fs::remove_file(&path);
    }
}

mod losses {
    #![allow(deprecated)]
    use burn::tensor::Tensor;
    use burn::tensor::{Device, TensorData};
    use pica::train::losses::*;

    fn t2(v: &[f32], h: usize, w: usize) -> Tensor<2> {
        Tensor::from_data(TensorData::new(v.to_vec(), [h, w]), &Device::ndarray())
    }

    #[test]
    fn bce_matches_the_closed_form() {
        let p = [0.2f32, 0.9, 0.5, 0.7];
        let t = [0.0f32, 1.0, 1.0, 0.25];
        let expect: f64 = p
            .iter()
            .zip(&t)
            .map(|(&p, &t)| {
                -((t as f64) * (p as f64).ln() + (1.0 - t as f64) * (1.0 - p as f64).ln())
            })
            .sum::<f64>()
            / 4.0;
        let got = seg_bce(t2(&p, 2, 2), t2(&t, 2, 2)).into_scalar::<f32>() as f64;
        assert!((got - expect).abs() < 1e-6, "{got} vs {expect}");
    }

    #[test]
    fn opacity_sparsity_is_lowest_at_the_bounds() {
        let d = Device::ndarray();
        let at = |o: f32| {
            opacity_sparsity(Tensor::from_data(TensorData::new(vec![o; 3], [3]), &d))
                .into_scalar::<f32>()
        };
        assert!((at(0.5) - 2.0 * 0.5f32.ln()).abs() < 1e-6);
        assert!(at(0.99) < at(0.9) && at(0.9) < at(0.5));
        assert!(at(0.01) < at(0.1) && at(0.1) < at(0.5));
        assert!(at(0.0).is_finite() && at(1.0).is_finite());
    }

    #[test]
    fn mse_and_psnr() {
        let a = t2(&[0.0, 0.5, 1.0, 0.25], 2, 2);
        let b = t2(&[0.1, 0.4, 0.9, 0.35], 2, 2);
        let m = mse(a, b).into_scalar::<f32>() as f64;
        assert!((m - 0.01).abs() < 1e-7);
        assert!((psnr_from_mse(m) - 20.0).abs() < 1e-4);
    }
}

mod plot {
    use pica::train::plot::*;

    #[test]
    fn a_rising_line_goes_from_bottom_left_to_top_right() {
        let pts = [(0.0, 0.0), (1.0, 1.0)];
        let img = line_plot(
            &[Series {
                points: &pts,
                color: [255, 0, 0],
            }],
            100,
            60,
            false,
        );
        assert_eq!(img.get_pixel(8, 52).0, [255, 0, 0]);
        assert_eq!(img.get_pixel(92, 8).0, [255, 0, 0]);
        assert_eq!(img.get_pixel(92, 52).0, [0, 0, 0]); // x axis, not the series
        let empty = line_plot(&[], 10, 10, true);
        assert!(empty.pixels().all(|p| p.0 == [255, 255, 255]));
    }
}

mod sampler {
    use pica::train::sampler::*;

    #[test]
    fn samples_are_deterministic_and_cover_every_view() {
        let s = ViewSampler::new(7, 5, vec![1, 4, 9]).unwrap();
        let mut seen = std::collections::HashSet::new();
        for it in 0..2000 {
            let a = s.sample(it);
            assert_eq!(a, s.sample(it));
            assert!(a.frame < 5 && [1, 4, 9].contains(&a.camera));
            seen.insert((a.frame, a.camera));
        }
        assert_eq!(seen.len(), 15);
        let other = ViewSampler::new(8, 5, vec![1, 4, 9]).unwrap();
        assert!((0..50).any(|it| s.sample(it) != other.sample(it)));
    }

    #[test]
    fn empty_inputs_are_rejected() {
        assert!(ViewSampler::new(0, 0, vec![1]).is_err());
        assert!(ViewSampler::new(0, 3, vec![]).is_err());
    }
}

mod schedule {
    use pica::train::schedule::*;

    #[test]
    fn decays_from_one_to_the_final_fraction() {
        let s = LrSchedule {
            final_fraction: 0.01,
            warmup: 0,
        };
        assert!((s.factor(0, 100) - 1.0).abs() < 1e-12);
        assert!((s.factor(50, 100) - 0.1).abs() < 1e-12);
        assert!((s.factor(100, 100) - 0.01).abs() < 1e-12);
        let w = LrSchedule {
            final_fraction: 1.0,
            warmup: 10,
        };
        assert!((w.factor(0, 100) - 0.01).abs() < 1e-12);
        assert!((w.factor(5, 100) - 0.505).abs() < 1e-12);
        assert!((w.factor(10, 100) - 1.0).abs() < 1e-12);
    }
}

mod spike {
    use burn::optim::GradientsParams;
    use burn::tensor::Tensor;
    use burn::tensor::{Device, TensorData};
    use pica::avatar::Dense;
    use pica::train::spike::*;
    use rand::SeedableRng;

    #[test]
    #[allow(deprecated)] // Device::ndarray
    fn norm_and_scaling_agree_with_the_gradients_themselves() {
        let device = Device::ndarray().autodiff();
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let dense = Dense::new(3, 2, true, false, &mut rng, &device);
        let x = Tensor::<2>::from_data(
            TensorData::new(vec![0.5f32, -1.0, 2.0, 1.5, 0.25, -0.75], [2, 3]),
            &device,
        );
        let mut grads = dense.forward(x).powi_scalar(2).sum().backward();
        let params = GradientsParams::from_module(&mut grads, &dense);
        let host = |t: Tensor<2>| t.into_data().try_into_vec::<f32>().unwrap();
        let w = host(params.get::<2>(dense.weight.id).unwrap());
        let b: Vec<f32> = params
            .get::<1>(dense.bias.as_ref().unwrap().id)
            .unwrap()
            .into_data()
            .try_into_vec()
            .unwrap();
        let expected: f64 = w.iter().chain(&b).map(|g| (*g as f64).powi(2)).sum();
        assert!(expected > 0.0);
        let got = grad_norm_squared(&dense, &params);
        assert!(
            (got - expected).abs() <= 1e-5 * expected,
            "{got} vs {expected}"
        );
        let scaled = scale_grads(&dense, params, 0.25);
        let w2 = host(scaled.get::<2>(dense.weight.id).unwrap());
        for (a, b) in w2.iter().zip(&w) {
            assert!((a - 0.25 * b).abs() <= 1e-6 * b.abs().max(1.0));
        }
        let got2 = grad_norm_squared(&dense, &scaled);
        assert!((got2 - expected / 16.0).abs() <= 1e-5 * expected);
    }

    #[test]
    fn warmup_averages_then_clips_spikes_to_the_factor() {
        let mut g = SpikeGuard::default();
        for _ in 0..SPIKE_WARMUP {
            assert_eq!(g.observe(2.0, 5.0), 1.0);
        }
        assert!((g.mean_norm.unwrap() - 2.0).abs() < 1e-12);
        // A 100× spike is scaled to 5 × 2 = 10.
        let s = g.observe(200.0, 5.0);
        assert!((s * 200.0 - 10.0).abs() < 1e-9, "scaled norm {}", s * 200.0);
        // The average moved towards the clipped norm, not the spike.
        let m = g.mean_norm.unwrap();
        assert!((m - (0.98 * 2.0 + 0.02 * 10.0)).abs() < 1e-12, "{m}");
        // Off: never clips, but still tracks.
        assert_eq!(g.observe(1e6, 0.0), 1.0);
        assert!(g.mean_norm.unwrap() > 1e3);
        // Non-finite: no change.
        let before = g.clone();
        assert_eq!(g.observe(f64::NAN, 5.0), 1.0);
        assert_eq!(g, before);
    }
}
