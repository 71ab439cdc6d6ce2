//! The planner's products alone, on the shapes of SmolLM2-135M's layer and output head at
//! a 50-candidate step's rows: the integer kernels (AVX2, AVX-512 VNNI where the CPU has them)
//! against candle's f32 product of the same matrix, in this process. Seeded Q4_1 blocks
//! (the values do not change the time).
//!
//! `cargo run --release -p sayzen-planner --example kernels [ROWS] [REPS]`

use std::time::Instant;

use candle_core::{Device, Tensor};
use sayzen_planner::kernels::{self, Kernel, Part, QMatrix, Quant};

fn blocks(n: usize, k: usize, quant: Quant) -> Vec<u8> {
    let per = match quant {
        Quant::Q4_0 => 18,
        Quant::Q4_1 => 20,
        Quant::Q8_0 => 34,
    };
    let mut s = 1u64;
    (0..n * k / 32)
        .flat_map(|_| {
            let mut b = vec![0u8; per];
            // A small positive f16 scale and minimum (0x1400 ≈ 0.001), then the values.
            b[1] = 0x14;
            if quant == Quant::Q4_1 {
                b[3] = 0x94;
            }
            for v in b.iter_mut().skip(if quant == Quant::Q4_1 { 4 } else { 2 }) {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1);
                *v = (s >> 56) as u8;
                // Never −128 in Q8_0: a GGUF's 8-bit values are rounded into −127..=127.
                if quant == Quant::Q8_0 && *v == 0x80 {
                    *v = 0x81;
                }
            }
            b
        })
        .collect()
}

fn p50(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let rows: usize = args.get(1).map_or(Ok(139), |a| a.parse())?;
    let reps: usize = args.get(2).map_or(Ok(9), |a| a.parse())?;
    let kernels: Vec<Kernel> = [Kernel::Avx2, Kernel::Vnni]
        .into_iter()
        .filter(|k| k.available())
        .collect();
    let names: Vec<&str> = kernels.iter().map(|k| k.name()).collect();
    println!("{rows} rows, p50 of {reps}; integer kernels {names:?}");
    // (name, inputs, outputs, quant): a layer's four products and the output head.
    let shapes = [
        ("qkv", 576, 960, Quant::Q4_1),
        ("attention out", 576, 576, Quant::Q4_1),
        ("gate+up", 576, 3072, Quant::Q4_1),
        ("down", 1536, 576, Quant::Q4_1),
        ("output head", 576, 49152, Quant::Q8_0),
    ];
    let mut s = 7u64;
    for (name, k, n, quant) in shapes {
        let data = blocks(n, k, quant);
        let q = QMatrix::from_parts(&[Part {
            quant,
            data: &data,
            n,
            k,
            factor: 1.0,
        }])?;
        let x: Vec<f32> = (0..rows * k)
            .map(|_| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1);
                (s >> 40) as f32 / (1u64 << 24) as f32 - 0.5
            })
            .collect();
        let w = Tensor::randn(0f32, 0.02, (k, n), &Device::Cpu)?;
        let xt = Tensor::from_vec(x.clone(), (rows, k), &Device::Cpu)?;
        let mut times = vec![Vec::new(); kernels.len() + 1];
        for _ in 0..reps {
            for (i, &kern) in kernels.iter().enumerate() {
                let t = Instant::now();
                std::hint::black_box(kernels::matmul(&x, rows, &q, kern));
                times[i].push(t.elapsed().as_secs_f64());
            }
            let t = Instant::now();
            std::hint::black_box(xt.matmul(&w)?);
            times[kernels.len()].push(t.elapsed().as_secs_f64());
        }
        let gmac = (rows * k * n) as f64 / 1e9;
        let f32_s = p50(times[kernels.len()].clone());
        let mut line = format!("{name:>14} ({k}×{n}):");
        for (i, kern) in kernels.iter().enumerate() {
            let t = p50(times[i].clone());
            line += &format!(
                " {} {:6.2} ms = {:5.1} GMAC/s ({:.2}× f32);",
                kern.name(),
                t * 1e3,
                gmac / t,
                f32_s / t
            );
        }
        println!(
            "{line} f32 {:6.2} ms = {:5.1} GMAC/s",
            f32_s * 1e3,
            gmac / f32_s
        );
    }
    Ok(())
}
