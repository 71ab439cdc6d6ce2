use super::*;

/// Seeded values in [-0.5, 0.5), a few four times that (outliers a block's scale must
/// absorb).
fn values(len: usize, seed: u64) -> Vec<f32> {
    let mut s = seed;
    (0..len)
        .map(|i| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let v = ((s >> 33) as f32 / (1u64 << 31) as f32) - 0.5;
            if i % 97 == 0 {
                v * 4.0
            } else {
                v
            }
        })
        .collect()
}

fn bytes(len: usize, seed: u64) -> Vec<u8> {
    values(len, seed)
        .iter()
        .map(|v| ((v + 2.0) * 1000.0) as u32 as u8)
        .collect()
}

fn reference(x: &[f32], w: &[f32], m: usize, k: usize, n: usize) -> Vec<f32> {
    let mut out = vec![0f32; m * n];
    for r in 0..m {
        for c in 0..n {
            out[r * n + c] = (0..k)
                .map(|i| x[r * k + i] as f64 * w[i * n + c] as f64)
                .sum::<f64>() as f32;
        }
    }
    out
}

fn f16_bytes(v: f32) -> [u8; 2] {
    half::f16::from_f32(v).to_bits().to_le_bytes()
}

/// A GGUF `(n, k)` tensor of `quant` blocks, seeded, and its values as f32 `(k, n)`.
fn gguf(quant: Quant, n: usize, k: usize, seed: u64) -> (Vec<u8>, Vec<f32>) {
    let kb = k / BLOCK;
    let (mut data, mut w) = (Vec::new(), vec![0f32; k * n]);
    let raw = bytes(n * k, seed);
    for c in 0..n {
        for b in 0..kb {
            let d = 0.001 + 0.0003 * ((c * 7 + b * 3) % 11) as f32;
            let mn = -0.002 * ((c + b) % 5) as f32;
            let (d16, m16) = (f16_bytes(d), f16_bytes(mn));
            let (d, mn) = (
                half::f16::from_le_bytes(d16).to_f32(),
                half::f16::from_le_bytes(m16).to_f32(),
            );
            let q: Vec<u8> = (0..BLOCK).map(|j| raw[c * k + b * BLOCK + j]).collect();
            let at = |j: usize| b * BLOCK + j;
            match quant {
                Quant::Q8_0 => {
                    data.extend(d16);
                    for (j, &v) in q.iter().enumerate() {
                        data.push(v);
                        w[at(j) * n + c] = d * v as i8 as f32;
                    }
                }
                Quant::Q4_0 | Quant::Q4_1 => {
                    data.extend(d16);
                    if quant == Quant::Q4_1 {
                        data.extend(m16);
                    }
                    for j in 0..BLOCK / 2 {
                        let (lo, hi) = (q[j] & 15, q[j + BLOCK / 2] & 15);
                        data.push(lo | (hi << 4));
                        for (t, v) in [(j, lo), (j + BLOCK / 2, hi)] {
                            w[at(t) * n + c] = match quant {
                                Quant::Q4_0 => (v as f32 - 8.0) * d,
                                _ => v as f32 * d + mn,
                            };
                        }
                    }
                }
            }
        }
    }
    (data, w)
}

/// The largest difference between `a` and `b`, as a share of `a`'s largest value.
/// The vector integer kernels this CPU runs (each checked against the portable integers).
fn vector_kernels() -> Vec<Kernel> {
    [Kernel::Vnni, Kernel::Avx2, Kernel::Neon]
        .into_iter()
        .filter(|k| k.available())
        .collect()
}

fn rel(a: &[f32], b: &[f32]) -> f32 {
    let scale = a.iter().fold(0f32, |s, v| s.max(v.abs())).max(1e-12);
    a.iter().zip(b).fold(0f32, |e, (x, y)| e.max((x - y).abs())) / scale
}

#[test]
fn gguf_blocks_multiply_as_their_dequantised_values_do() {
    // Every row tile (1–4 rows left over) and panel group (1–3 panels) is reached; two
    // parts side by side, one scaled by 1/8 (as the query weights are).
    for quant in [Quant::Q4_0, Quant::Q4_1, Quant::Q8_0] {
        for (m, k, n) in [(1, 32, 16), (7, 64, 48), (13, 96, 80), (5, 576, 112)] {
            let x = values(m * k, 1);
            let (d1, w1) = gguf(quant, n / 2, k, 2);
            let (d2, w2) = gguf(quant, n - n / 2, k, 3);
            let q = QMatrix::from_parts(&[
                Part {
                    quant,
                    data: &d1,
                    n: n / 2,
                    k,
                    factor: 0.125,
                },
                Part {
                    quant,
                    data: &d2,
                    n: n - n / 2,
                    k,
                    factor: 1.0,
                },
            ])
            .unwrap();
            // The same columns as f32, the first part's scaled.
            let mut w = vec![0f32; k * n];
            for i in 0..k {
                for c in 0..n {
                    w[i * n + c] = match c < n / 2 {
                        true => w1[i * (n / 2) + c] * 0.125,
                        false => w2[i * (n - n / 2) + c - n / 2],
                    };
                }
            }
            let exact = reference(&x, &w, m, k, n);
            let port = matmul(&x, m, &q, Kernel::Int8Portable);
            // Only the activations' second byte rounds: about 1/65,000 of a block's
            // largest value per product.
            assert!(
                rel(&exact, &port) < 2e-4,
                "{quant:?} ({m},{k},{n}): {}",
                rel(&exact, &port)
            );
            // Random 8-bit blocks may hold a −128 (the portable code then runs).
            assert!(match quant {
                Quant::Q8_0 => q.range() != Range::Nibbles,
                _ => q.range() == Range::Nibbles,
            });
            for v in vector_kernels() {
                // The same integers summed, the same fused scaling: bit for bit.
                assert_eq!(port, matmul(&x, m, &q, v), "{v:?} {quant:?} ({m},{k},{n})");
            }
        }
    }
}

#[test]
fn f32_weights_quantise_to_eight_bits_near_their_values() {
    let (m, k, n) = (6, 64, 48);
    let (x, w) = (values(m * k, 4), values(k * n, 5));
    let q = QMatrix::new(&w, k, n).unwrap();
    let exact = reference(&x, &w, m, k, n);
    let port = matmul(&x, m, &q, Kernel::Int8Portable);
    assert!(rel(&exact, &port) < 0.02, "{}", rel(&exact, &port));
    for v in vector_kernels() {
        assert_eq!(port, matmul(&x, m, &q, v), "{v:?}");
    }
}

#[test]
fn the_vector_products_hold_at_the_integers_extremes() {
    // Activations at ±their block's largest (first bytes ±127, second bytes near −128)
    // against weights at the ends of their ranges: where `vpmaddubsw` would saturate if a
    // bound were wrong. A −128 among 8-bit weights runs the portable code on AVX2 (NEON
    // multiplies it exactly).
    let (m, k, n) = (5, 96, 32);
    let x: Vec<f32> = (0..m * k)
        .map(|i| match i % 5 {
            0 => 1.0,
            1 => -1.0,
            2 => -0.998,
            3 => 0.5,
            _ => -(1.0 - 1.0 / 509.0),
        })
        .collect();
    for (quant, q) in [(Quant::Q4_1, [15u8, 0]), (Quant::Q8_0, [127, 129])] {
        // Rows of blocks whose integers alternate between the two ends (for Q8_0: 127 and
        // −127), every scale 1.
        let mut data = Vec::new();
        for _ in 0..n * k / BLOCK {
            data.extend(f16_bytes(1.0));
            match quant {
                Quant::Q4_1 => {
                    data.extend(f16_bytes(0.0));
                    data.extend((0..BLOCK / 2).map(|j| q[j % 2] | q[(j + 1) % 2] << 4));
                }
                _ => data.extend((0..BLOCK).map(|j| q[j % 2])),
            }
        }
        let part = Part {
            quant,
            data: &data,
            n,
            k,
            factor: 1.0,
        };
        let w = QMatrix::from_parts(&[part]).unwrap();
        let port = matmul(&x, m, &w, Kernel::Int8Portable);
        for v in vector_kernels() {
            assert_eq!(port, matmul(&x, m, &w, v), "{v:?} {quant:?}");
        }
    }
    let mut data = Vec::new();
    for _ in 0..n * k / BLOCK {
        data.extend(f16_bytes(1.0));
        data.extend((0..BLOCK).map(|j| if j % 3 == 0 { 128u8 } else { 7 }));
    }
    let part = Part {
        quant: Quant::Q8_0,
        data: &data,
        n,
        k,
        factor: 1.0,
    };
    let w = QMatrix::from_parts(&[part]).unwrap();
    assert_eq!(w.range(), Range::Full);
    let port = matmul(&x, m, &w, Kernel::Int8Portable);
    for v in [Kernel::Avx2, Kernel::Neon] {
        assert_eq!(port, matmul(&x, m, &w, v), "{v:?}");
    }
}

#[test]
fn kernels_are_named_and_every_integer_one_scores_again_on_a_vector_path() {
    for k in [
        Kernel::F32,
        Kernel::Int8Portable,
        Kernel::Vnni,
        Kernel::Avx2,
        Kernel::Neon,
    ] {
        assert_eq!(Kernel::from_name(k.name()), Some(k));
    }
    assert!(Kernel::detect().available());
    let again = Kernel::Int8Portable.same_integers();
    assert!(again.is_int8() && again.available());
    assert_eq!(Kernel::Avx2.same_integers(), again);
    assert_eq!(Kernel::F32.same_integers(), Kernel::F32);
    if !vector_kernels().is_empty() {
        assert_ne!(again, Kernel::Int8Portable);
    }
    // Every aarch64 CPU has NEON; `SAYZEN_EXPECT_DOTPROD` (set by scripts/test_arm64.sh for
    // the emulated CPU) says which of its two paths these tests ran.
    assert_eq!(Kernel::Neon.available(), cfg!(target_arch = "aarch64"));
    if let Ok(want) = std::env::var("SAYZEN_EXPECT_DOTPROD") {
        assert_eq!(Kernel::neon_dotprod(), want == "1");
    }
    if Kernel::Avx2.available() {
        assert_eq!(Kernel::Avx2.lanes(), Lanes::Avx2);
    }
}

#[test]
fn activations_split_in_two_bytes_to_a_65000th_and_the_vector_split_matches_bit_for_bit() {
    // Random blocks, a zero block, and one whose values fall on halves (ties).
    let mut x = values(9 * 32, 3);
    x.extend(std::iter::repeat_n(0.0, 32));
    x.extend((0..32).map(|i| (i as f32 - 16.5) * (127.0 / 15.5) / 2.0));
    let plain = QActs::new(&x, 11, 32, false);
    for (r, xs) in x.chunks_exact(32).enumerate() {
        let amax = xs.iter().fold(0f32, |a, v| a.max(v.abs()));
        for (i, v) in xs.iter().enumerate() {
            let at = r * 32 + i;
            let back = plain.scale[r]
                * (256.0 * (plain.u1[at] as f32 - 128.0) + (plain.u2[at] as f32 - 128.0));
            assert!((back - v).abs() <= amax / 60_000.0, "{v} came back {back}");
        }
        assert_eq!(plain.sum[r], xs.iter().sum::<f32>());
    }
    if avx512::available() {
        let fast = QActs::new(&x, 11, 32, true);
        assert_eq!((plain.u1, plain.u2), (fast.u1, fast.u2));
        assert_eq!(plain.scale, fast.scale);
    }
}

#[test]
fn unfit_shapes_and_short_data_are_refused() {
    assert!(QMatrix::new(&[0.0; 33 * 16], 33, 16).is_err());
    assert!(QMatrix::new(&[0.0; 32 * 15], 32, 15).is_err());
    assert!(QMatrix::new(&[0.0; 10], 32, 16).is_err());
    let short = [0u8; 20 * 15];
    let part = Part {
        quant: Quant::Q4_1,
        data: &short,
        n: 16,
        k: 32,
        factor: 1.0,
    };
    assert!(QMatrix::from_parts(&[part]).is_err());
    let zero = QMatrix::new(&[0.0; 32 * 16], 32, 16).unwrap();
    assert_eq!(
        matmul(&[1.0; 32], 1, &zero, Kernel::Int8Portable),
        vec![0.0; 16]
    );
}

/// The attention in f64 with every key (masked ones given nothing): what
/// [`attention::attend`] must come near.
fn attention_reference(h: &attention::Heads) -> Vec<f32> {
    let (m, t, hd) = (h.m, h.t0 + h.m, h.hd);
    let key = |s: &[f32], n: &[f32], g: usize, j: usize| -> Vec<f32> {
        match j < h.t0 {
            true => s[(g * h.t0 + j) * hd..][..hd].to_vec(),
            false => n[(g * m + j - h.t0) * hd..][..hd].to_vec(),
        }
    };
    let width = h.n_kv * h.rep * hd;
    let mut out = vec![0f32; m * width];
    for g in 0..h.n_kv {
        for row in 0..h.rep * m {
            let (j, r) = (row / m, row % m);
            let q = &h.q[(g * h.rep * m + row) * hd..][..hd];
            let s: Vec<f64> = (0..t)
                .map(|c| {
                    let k = key(h.k_cache, h.k_new, g, c);
                    let dot: f64 = q.iter().zip(&k).map(|(a, b)| *a as f64 * *b as f64).sum();
                    dot + h.mask[r * t + c] as f64
                })
                .collect();
            let max = s.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let e: Vec<f64> = s.iter().map(|v| (v - max).exp()).collect();
            let sum: f64 = e.iter().sum();
            for d in 0..hd {
                let y: f64 = (0..t)
                    .map(|c| e[c] / sum * key(h.v_cache, h.v_new, g, c)[d] as f64)
                    .sum();
                out[r * width + (g * h.rep + j) * hd + d] = y as f32;
            }
        }
    }
    out
}

#[test]
fn the_attention_skips_masked_chunks_and_the_vector_code_matches_the_plain_bit_for_bit() {
    let (n_kv, rep, hd) = (3, 3, 64);
    // A causal prefill (no cache), a causal extension of a cache, and a tree after a
    // cache (each node sees the cache, its parent's line and itself).
    for (t0, m, tree) in [(0, 43, false), (37, 21, false), (40, 50, true)] {
        let t = t0 + m;
        let mut mask = vec![0f32; m * t];
        for i in 0..m {
            for j in 0..m {
                let parent_line = match tree {
                    true => j <= i && (i - j) % 7 == 0,
                    false => j <= i,
                };
                if !parent_line {
                    mask[i * t + t0 + j] = f32::NEG_INFINITY;
                }
            }
        }
        let q = values(n_kv * rep * m * hd, 1);
        let (kc, vc) = (values(n_kv * t0 * hd, 2), values(n_kv * t0 * hd, 3));
        let (kn, vn) = (values(n_kv * m * hd, 4), values(n_kv * m * hd, 5));
        let live = attention::live_chunks(&mask, t);
        let h = attention::Heads {
            q: &q,
            k_cache: &kc,
            v_cache: &vc,
            k_new: &kn,
            v_new: &vn,
            mask: &mask,
            live: &live,
            m,
            t0,
            n_kv,
            rep,
            hd,
        };
        let plain = attention::attend(&h, Lanes::Plain);
        let want = attention_reference(&h);
        assert!(
            rel(&plain, &want) < 1e-5,
            "{t0} {m}: {}",
            rel(&plain, &want)
        );
        if Kernel::Avx2.available() {
            assert_eq!(plain, attention::attend(&h, Lanes::Avx2), "{t0} {m}");
        }
        if avx512::available() {
            assert_eq!(plain, attention::attend(&h, Lanes::Avx512), "{t0} {m}");
        }
    }
}
