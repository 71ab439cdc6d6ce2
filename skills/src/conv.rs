//! A 2-D convolution that, over the image itself, is patch extraction and one matrix
//! product, so that its backward pass is a matrix product too.
//!
//! candle's CPU `conv2d` computes a kernel's gradient as another convolution whose
//! kernel is the whole output map (32×32 for our first layer): about 180 ms per batch
//! of 64 (`cargo run --release -p sayzen-skills --example convbench`). The image takes
//! no gradient, so its patches are unfolded once in plain Rust and the layer becomes a
//! GEMM forward and backward (≈ 57 ms). The same numbers as `conv2d` (tested).

use candle_core::{Module, Result, Tensor};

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
            candle_core::bail!("conv: kernel {k}×{k2}, stride {stride}");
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

    /// (B, in, H, W) → (B, in·k·k, Ho·Wo): every output pixel's receptive field, in the
    /// kernel's own order (channel, row, column), unfolded in plain Rust. Only for an
    /// input that takes no gradient (the image).
    fn patches_of_data(&self, x: &Tensor) -> Result<Tensor> {
        let (b, c, h, w) = x.dims4()?;
        let (k, s, p) = (self.kernel, self.stride, self.kernel / 2);
        let (ho, wo) = (self.out_side(h), self.out_side(w));
        let src = x.flatten_all()?.to_vec1::<f32>()?;
        let rows = c * k * k;
        let mut out = vec![0f32; b * rows * ho * wo];
        for n in 0..b {
            for ch in 0..c {
                let plane = &src[(n * c + ch) * h * w..][..h * w];
                for di in 0..k {
                    for dj in 0..k {
                        let row = (n * rows + (ch * k + di) * k + dj) * ho * wo;
                        let dst = &mut out[row..row + ho * wo];
                        for oy in 0..ho {
                            let y = (oy * s + di) as isize - p as isize;
                            if y < 0 || y >= h as isize {
                                continue;
                            }
                            let line = &plane[y as usize * w..][..w];
                            for ox in 0..wo {
                                let xx = (ox * s + dj) as isize - p as isize;
                                if xx >= 0 && xx < w as isize {
                                    dst[oy * wo + ox] = line[xx as usize];
                                }
                            }
                        }
                    }
                }
            }
        }
        Tensor::from_vec(out, (b, rows, ho * wo), x.device())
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
        if x.track_op() {
            // Elsewhere inside a network: candle's kernel (slow backward; we avoid it).
            return x
                .conv2d(&self.weight, k / 2, self.stride, 1, 1)?
                .broadcast_add(&self.bias.reshape((1, out, 1, 1))?);
        }
        let y = kernel.broadcast_matmul(&self.patches_of_data(x)?)?; // (B, out, Ho·Wo)
        y.broadcast_add(&self.bias.reshape((1, out, 1))?)?.reshape((
            b,
            out,
            self.out_side(h),
            self.out_side(w),
        ))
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
            // A tracked input goes through candle's kernel: the same numbers.
            let var = candle_core::Var::from_tensor(&x).unwrap();
            let tracked = conv.forward(var.as_tensor()).unwrap();
            let d = (&ours - tracked).unwrap().abs().unwrap().max_all().unwrap();
            assert!(d.to_scalar::<f32>().unwrap() < 1e-4);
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
