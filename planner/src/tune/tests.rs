use super::*;

fn seq(tokens: &[u32], first_target: usize) -> Sequence {
    Sequence {
        tokens: tokens.to_vec(),
        first_target,
    }
}

#[test]
fn plans_read_as_the_numbered_steps() {
    let plan = ["pick up the red block".to_string(), "done".to_string()];
    assert_eq!(plan_text(&plan), " pick up the red block, 2. done.");
    assert_eq!(plan_text(&["done".to_string()]), " done.");
}

#[test]
fn a_packed_batch_shares_the_head_and_keeps_sequences_apart() {
    let (a, b) = (seq(&[10, 11, 12], 1), seq(&[20, 21], 1));
    let p = pack(&[1, 2], &[&a, &b], Attention::Blocks);
    assert_eq!(p.tokens, [1, 2, 10, 11, 12, 20, 21]);
    assert_eq!(p.positions, [0, 1, 2, 3, 4, 2, 3]);
    let m = p.tokens.len();
    let allowed = |i: usize, j: usize| p.mask[i * m + j] == 0.0;
    // The head: causal.
    assert!(allowed(1, 0) && !allowed(0, 1));
    // Each sequence sees the head and itself up to here, never the other.
    assert!(allowed(4, 0) && allowed(4, 1) && allowed(4, 2) && allowed(4, 4));
    assert!(!allowed(3, 4));
    assert!(allowed(6, 0) && allowed(6, 5) && allowed(6, 6));
    for j in 2..5 {
        assert!(!allowed(5, j) && !allowed(6, j));
    }
    // Targets: each sequence's tokens from `first_target`, predicted by the row before.
    assert_eq!(p.targets, [11, 12, 21]);
    assert_eq!(p.rows, [2, 3, 5]);
    // The blocks: the head, then each sequence beside the head.
    assert_eq!(p.head, 2);
    assert_eq!(p.segments, [(2, 3), (5, 2)]);
}

#[test]
fn attending_block_by_block_is_the_dense_masked_attention() {
    use candle_core::{Device, Tensor};
    let (a, b, c) = (
        seq(&[10, 11, 12, 13], 1),
        seq(&[20, 21], 1),
        seq(&[30, 31, 32], 2),
    );
    let (rep, n_kv, hd) = (3, 2, 4);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut rand = |shape: (usize, usize, usize, usize)| {
        let n = shape.0 * shape.1 * shape.2 * shape.3;
        let v: Vec<f32> = (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect();
        Tensor::from_vec(v, shape, &Device::Cpu).unwrap()
    };
    let dense = pack(&[1, 2], &[&a, &b, &c], Attention::Dense);
    let blocks = pack(&[1, 2], &[&a, &b, &c], Attention::Blocks);
    let m = dense.tokens.len();
    let q = rand((1, n_kv * rep, m, hd));
    let (k, v) = (rand((1, n_kv, m, hd)), rand((1, n_kv, m, hd)));
    let run = |p: &Packed| {
        let bs = forward::Block::all(p, &p.mask, rep).unwrap();
        let ys: Vec<Tensor> = bs
            .iter()
            .map(|b| b.attend(&q, &k, &v, rep).unwrap())
            .collect();
        (bs.len(), Tensor::cat(&ys, 2).unwrap())
    };
    let ((nd, yd), (nb, yb)) = (run(&dense), run(&blocks));
    // One block for the whole batch, against the head and one for each sequence.
    assert_eq!((nd, nb), (1, 4));
    assert_eq!(yb.dims(), [1, n_kv * rep, m, hd]);
    let diff = (yd - yb).unwrap().abs().unwrap().max_all().unwrap();
    assert!(diff.to_scalar::<f32>().unwrap() < 1e-6);
}

#[test]
fn batches_hold_every_sequence_once_and_fit() {
    let seqs: Vec<Sequence> = (0..20).map(|i| seq(&vec![1; 5 + i % 7], 2)).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let b = batches(&seqs, 24, &mut rng);
    let mut all: Vec<usize> = b.iter().flatten().copied().collect();
    all.sort_unstable();
    assert_eq!(all, (0..20).collect::<Vec<_>>());
    for batch in &b {
        let n: usize = batch.iter().map(|&i| seqs[i].tokens.len()).sum();
        assert!(n <= 24 || batch.len() == 1, "{n}");
    }
    // The same seed, the same order.
    let again = batches(&seqs, 24, &mut ChaCha8Rng::seed_from_u64(3));
    assert_eq!(b, again);
}

#[test]
fn the_learning_rate_warms_up_then_decays_to_a_tenth() {
    let cfg = TuneConfig {
        steps: 100,
        warmup: 10,
        lr: 1.0,
        ..Default::default()
    };
    assert!((lr_at(&cfg, 0) - 0.1).abs() < 1e-12);
    assert!((lr_at(&cfg, 10) - 1.0).abs() < 1e-12);
    assert!(lr_at(&cfg, 50) < 1.0 && lr_at(&cfg, 50) > 0.1);
    assert!((lr_at(&cfg, 100) - 0.1).abs() < 1e-12);
}

#[test]
fn an_adapter_file_reads_back_and_bad_files_are_refused() {
    let dev = Device::Cpu;
    let t = |r: usize, c: usize, v: f32| Tensor::full(v, (r, c), &dev).unwrap();
    let layer = vec![
        (t(4, 2, 0.5), t(2, 6, 0.25)),
        (t(3, 2, 1.0), t(2, 4, 2.0)),
        (t(4, 2, 0.1), t(2, 8, 0.2)),
        (t(4, 2, 0.3), t(2, 4, 0.4)),
    ];
    let mut info = HashMap::new();
    info.insert("seed".to_string(), "5".to_string());
    let a = Adapter {
        rank: 2,
        scale: 2.0,
        first_layer: 3,
        base_sha256: "ab".repeat(32),
        format: "scene-1".into(),
        info,
        layers: vec![layer.clone(), layer],
    };
    let dir = std::env::temp_dir().join(format!("sayzen-adapter-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("a.safetensors");
    a.save(&f).unwrap();
    let b = Adapter::load(&f).unwrap();
    assert_eq!((b.rank, b.scale, b.first_layer), (2, 2.0, 3));
    assert_eq!(b.base_sha256, a.base_sha256);
    assert_eq!(b.format, "scene-1");
    assert_eq!(b.info.get("seed").map(String::as_str), Some("5"));
    assert_eq!(b.layers.len(), 2);
    assert_eq!(b.parameters(), a.parameters());
    assert_eq!(
        b.layers[1][1].1.to_vec2::<f32>().unwrap(),
        a.layers[1][1].1.to_vec2::<f32>().unwrap()
    );
    // Not an adapter: a clear error, no panic.
    let junk = dir.join("junk.safetensors");
    std::fs::write(&junk, b"not a safetensors file").unwrap();
    assert!(matches!(
        Adapter::load(&junk),
        Err(AdapterError::Format { .. })
    ));
    let other = dir.join("other.safetensors");
    candle_core::safetensors::save(&HashMap::from([("w".to_string(), t(2, 2, 1.0))]), &other)
        .unwrap();
    let e = Adapter::load(&other).unwrap_err().to_string();
    assert!(e.contains("not a sayzen planner adapter"), "{e}");
    assert!(matches!(
        Adapter::load(&dir.join("missing.safetensors")),
        Err(AdapterError::Io { .. })
    ));
    std::fs::remove_dir_all(&dir).ok();
}
