use candle_core::{Device, Tensor, Var};
use std::time::Instant;
fn main() -> candle_core::Result<()> {
    let dev = Device::Cpu;
    for &(b, cin, cout, hw, k, s) in &[
        (64usize, 6usize, 16usize, 64usize, 5usize, 2usize),
        (64, 16, 32, 32, 3, 2),
        (64, 32, 32, 16, 3, 1),
    ] {
        let x = Var::from_tensor(&Tensor::randn(0f32, 1.0, (b, cin, hw, hw), &dev)?)?;
        let w = Var::from_tensor(&Tensor::randn(0f32, 0.1, (cout, cin, k, k), &dev)?)?;
        let t = Instant::now();
        let y = x.as_tensor().conv2d(w.as_tensor(), k / 2, s, 1, 1)?;
        let f = t.elapsed();
        let t = Instant::now();
        let g = y.sqr()?.sum_all()?.backward()?;
        let bw = t.elapsed();
        let _ = g;
        // kernel-only grad
        let xc = x.as_tensor().detach();
        let y2 = xc.conv2d(w.as_tensor(), k / 2, s, 1, 1)?;
        let t = Instant::now();
        let _ = y2.sqr()?.sum_all()?.backward()?;
        let bk = t.elapsed();
        let conv = sayzen_skills::conv::Conv::new(
            w.as_tensor().clone(),
            Tensor::zeros(cout, candle_core::DType::F32, &dev)?,
            s,
        )?;
        use candle_core::Module;
        let t = Instant::now();
        let y3 = conv.forward(x.as_tensor())?;
        let f2 = t.elapsed();
        let t = Instant::now();
        let _ = y3.sqr()?.sum_all()?.backward()?;
        let b2 = t.elapsed();
        let y4 = conv.forward(&xc)?;
        let t = Instant::now();
        let _ = y4.sqr()?.sum_all()?.backward()?;
        let b3 = t.elapsed();
        println!("  ours: fwd {f2:?} bwd(all) {b2:?} bwd(kernel only) {b3:?}");
        println!("b{b} {cin}->{cout} {hw}px k{k} s{s}: fwd {f:?} bwd(all) {bw:?} bwd(kernel only) {bk:?}");
    }
    Ok(())
}
