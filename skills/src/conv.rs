//! A 2-D convolution as patch extraction ("unfold", im2col) and one matrix product, so
//! that its backward pass is a matrix product and a fold (col2im) too.
//!
//! candle's CPU `conv2d` computes a kernel's gradient as another convolution whose
//! kernel is the whole output map (32×32 for our first layer): about 180 ms per batch
//! of 64 (`cargo run --release -p sayzen-skills --example convbench`). Unfolded in
//! plain Rust, the layer is a GEMM forward and backward (≈ 57 ms). [`Unfold`] is a
//! candle custom op whose gradient is its adjoint, [`Fold`], so the same path serves
//! layers inside the network, whose input takes gradient. The same numbers and
//! gradients as `conv2d` (tested).

use candle_core::{CpuStorage, CustomOp1, Layout, Module, Result, Shape, Tensor};

/// A convolution with zero padding `kernel / 2`.
pub struct Conv {
    /// (out, in, k, k), as candle and PyTorch lay it out.
    weight: Tensor,
    /// (out,).
    bias: Tensor,
    kernel: usize,
    stride: usize,
}

impl Conv {
    /// A convolution of `weight` (out, in, k, k) and `bias` (out,).
    pub fn new(weight: Tensor, bias: Tensor, stride: usize) -> Result<Conv> {
        let (_, _, k, k2) = weight.dims4()?;
        if k != k2 || stride == 0 {
            return Err(crate::error::SkillsError::ConvShape { k, k2, stride }.into());
        }
        Ok(Conv {
            weight,
            bias,
            kernel: k,
            stride,
        })
    }

    /// The output side for an input side `n`.
    pub fn out_side(&self, n: usize) -> usize {
        (n + 2 * (self.kernel / 2) - self.kernel) / self.stride + 1
    }
}

/// The shape of an unfolding: input (B, C, H, W), kernel side, stride, padding `k / 2`.
#[derive(Clone, Copy, Debug)]
struct Unfold {
    b: usize,
    c: usize,
    h: usize,
    w: usize,
    k: usize,
    s: usize,
}

impl Unfold {
    fn out(&self) -> (usize, usize) {
        let p = self.k / 2;
        (
            (self.h + 2 * p - self.k) / self.s + 1,
            (self.w + 2 * p - self.k) / self.s + 1,
        )
    }

    /// Visits the unfolding as runs: `f(input start, column start, length)` for a run of
    /// `length` columns whose inputs start at `input start` and step by the stride.
    fn runs(&self, mut f: impl FnMut(usize, usize, usize)) {
        let Unfold { b, c, h, w, k, s } = *self;
        let p = k / 2;
        let (ho, wo) = self.out();
        let rows = c * k * k;
        for n in 0..b {
            for ch in 0..c {
                let plane = (n * c + ch) * h * w;
                for di in 0..k {
                    for dj in 0..k {
                        let row = (n * rows + (ch * k + di) * k + dj) * ho * wo;
                        // Output columns whose input column lies inside the image.
                        let first = (p.saturating_sub(dj)).div_ceil(s);
                        let last = ((w + p - dj - 1) / s + 1).min(wo); // exclusive
                        if first >= last {
                            continue;
                        }
                        for oy in 0..ho {
                            let y = (oy * s + di) as isize - p as isize;
                            if y < 0 || y >= h as isize {
                                continue;
                            }
                            let x0 = first * s + dj - p;
                            f(
                                plane + y as usize * w + x0,
                                row + oy * wo + first,
                                last - first,
                            );
                        }
                    }
                }
            }
        }
    }
}

fn contiguous<'a>(storage: &'a CpuStorage, layout: &Layout) -> Result<&'a [f32]> {
    let data = storage.as_slice::<f32>()?;
    match layout.contiguous_offsets() {
        Some((start, end)) => Ok(&data[start..end]),
        None => Err(crate::error::SkillsError::NotContiguous.into()),
    }
}

/// (B, C, H, W) → (B, C·k·k, Ho·Wo): every output pixel's receptive field, in the
/// kernel's own order (channel, row, column). Its gradient is [`Fold`].
impl CustomOp1 for Unfold {
    fn name(&self) -> &'static str {
        "unfold"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let src = contiguous(storage, layout)?;
        let (ho, wo) = self.out();
        let rows = self.c * self.k * self.k;
        let mut out = vec![0f32; self.b * rows * ho * wo];
        let st = self.s;
        self.runs(|i, o, n| {
            for (j, v) in out[o..o + n].iter_mut().enumerate() {
                *v = src[i + j * st];
            }
        });
        Ok((CpuStorage::F32(out), Shape::from((self.b, rows, ho * wo))))
    }

    fn bwd(&self, _arg: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some(grad.contiguous()?.apply_op1_no_bwd(&Fold(*self))?))
    }
}

/// The adjoint of [`Unfold`]: columns summed back onto the pixels they came from.
struct Fold(Unfold);

impl CustomOp1 for Fold {
    fn name(&self) -> &'static str {
        "fold"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let cols = contiguous(storage, layout)?;
        let u = self.0;
        let mut out = vec![0f32; u.b * u.c * u.h * u.w];
        let st = u.s;
        u.runs(|i, o, n| {
            for (j, v) in cols[o..o + n].iter().enumerate() {
                out[i + j * st] += v;
            }
        });
        Ok((CpuStorage::F32(out), Shape::from((u.b, u.c, u.h, u.w))))
    }
}

impl Module for Conv {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let (b, _, h, w) = x.dims4()?;
        let (out, inp, k, _) = self.weight.dims4()?;
        let kernel = self.weight.reshape((out, inp * k * k))?;
        if self.kernel == 1 && self.stride == 1 {
            // A 1×1 convolution is a matrix product over channels, forward and backward.
            let y = kernel.broadcast_matmul(&x.reshape((b, inp, h * w))?)?;
            return y
                .broadcast_add(&self.bias.reshape((1, out, 1))?)?
                .reshape((b, out, h, w));
        }
        let unfold = Unfold {
            b,
            c: inp,
            h,
            w,
            k: self.kernel,
            s: self.stride,
        };
        let patches = x.contiguous()?.apply_op1(unfold)?; // (B, in·k·k, Ho·Wo)
        let (ho, wo) = unfold.out();
        kernel
            .broadcast_matmul(&patches)?
            .broadcast_add(&self.bias.reshape((1, out, 1))?)?
            .reshape((b, out, ho, wo))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn matches_candle_conv2d() {
        let dev = Device::Cpu;
        for &(cin, cout, side, k, s) in &[
            (6, 16, 64, 5, 2),
            (16, 32, 32, 3, 2),
            (32, 8, 16, 3, 1),
            (3, 4, 9, 3, 2),
        ] {
            let x = Tensor::randn(0f32, 1.0, (2, cin, side, side), &dev).unwrap();
            let w = Tensor::randn(0f32, 0.2, (cout, cin, k, k), &dev).unwrap();
            let bias = Tensor::randn(0f32, 0.2, cout, &dev).unwrap();
            let conv = Conv::new(w.clone(), bias.clone(), s).unwrap();
            let ours = conv.forward(&x).unwrap();
            // Gradients, to the input and to the kernel, against candle's conv2d.
            let xv = candle_core::Var::from_tensor(&x).unwrap();
            let wv = candle_core::Var::from_tensor(&w).unwrap();
            let r = Tensor::randn(0f32, 1.0, ours.dims(), &dev).unwrap();
            let tracked = Conv::new(wv.as_tensor().clone(), bias.clone(), s)
                .unwrap()
                .forward(xv.as_tensor())
                .unwrap();
            let g1 = (&tracked * &r)
                .unwrap()
                .sum_all()
                .unwrap()
                .backward()
                .unwrap();
            let reference = xv
                .as_tensor()
                .conv2d(wv.as_tensor(), k / 2, s, 1, 1)
                .unwrap();
            let g2 = (&reference * &r)
                .unwrap()
                .sum_all()
                .unwrap()
                .backward()
                .unwrap();
            for v in [&xv, &wv] {
                let a = g1.get(v.as_tensor()).unwrap();
                let b = g2.get(v.as_tensor()).unwrap();
                let d = (a - b).unwrap().abs().unwrap().max_all().unwrap();
                assert!(
                    d.to_scalar::<f32>().unwrap() < 1e-3,
                    "{cin} {cout} {side} {k} {s}"
                );
            }
            let theirs = x
                .conv2d(&w, k / 2, s, 1, 1)
                .unwrap()
                .broadcast_add(&bias.reshape((1, cout, 1, 1)).unwrap())
                .unwrap();
            assert_eq!(ours.dims(), theirs.dims(), "{cin} {cout} {side} {k} {s}");
            let diff = (ours - theirs)
                .unwrap()
                .abs()
                .unwrap()
                .max_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap();
            assert!(diff < 1e-4, "{diff}");
        }
    }
}
