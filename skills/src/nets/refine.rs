//! A finer second object keypoint, on a crop of the full-resolution image (issue 18's
//! "finer second keypoint stage on a crop"; `PolicyConfig::refine`).
//!
//! The trunk's object keypoint is read off a 32×32 map (two pixels a cell) whose
//! receptive field is wider than a bowl, and it errs by about a pixel (0.8 cm) at the
//! median, which is about the cup's tolerance. Given the true image position instead,
//! the shipped pick picks 199 of 200 beside a same-colour bowl, against 192
//! (`--example hovertrace -- … given`). This stage looks again, at every pixel of a
//! [`CROP`]×[`CROP`] window around the trunk's keypoint:
//!
//! ```text
//! crop of [RGB, depth, colour map (upsampled, no gradient), local x, y]
//!   ─ conv3×3 (16) ─ FiLM(kind word) ─ ReLU ─ conv3×3 (16) ─ FiLM(kind word) ─ ReLU
//!   ─ conv3×3 (1) ─ softmax over the window ─ expected position
//! ```
//!
//! Its position takes the trunk's keypoint's place in the head's input. It is trained
//! after the network, alone, by its own losses (the recipe's refine stage), so the head
//! reads a more exact position of what it was trained on: what the `given` diagnostic
//! does with the true one. It is asked for the kind word alone: the colour comes from
//! the colour map, whose per-pixel design is what carries a colour word to a kind it
//! never named, so this stage never sees a colour and a kind as one vector either. The
//! window follows the trunk's keypoint (nothing flows back through where it is); where
//! the object is outside the window, or for a zone (no words), its losses are off, and
//! for a zone its position is the trunk's keypoint.

use candle_core::{Module, Result, Tensor, D};

use super::config::KEYPOINT_WEIGHT;
use super::film::Film;
use super::layers::conv;
use super::word_maps::word_given;
use crate::conv::Conv;
use crate::encoder::DIM;
use crate::params::Params;

/// Side of the window, in pixels of the full image.
pub const CROP: usize = 20;

/// Channels of the hidden layers.
const HIDDEN: usize = 16;

/// Fixed gain on the last layer's logits: with small starting weights the window's
/// softmax starts near uniform (the position near the trunk's), and this lets it grow
/// sharp without a learned temperature (whose value a network fixes when it is built).
const GAIN: f64 = 4.0;

/// Channels that go in: RGB, depth, the colour map, the window's own x and y.
const INPUTS: usize = 7;

/// The stage's parameters (`refine.*`).
pub struct Refine {
    convs: Vec<Conv>,
    films: Vec<Film>,
    /// The window's pixel offsets from its first pixel, (CROP², 2) in pixels, row-major.
    offsets: Tensor,
    /// The window's own coordinates, (1, 2, CROP, CROP) in [-1, 1].
    coords: Tensor,
}

/// What it found, for a batch.
pub struct Refined {
    /// Expected image position (B, 2) in [-1, 1]; the trunk's keypoint for a zone.
    pub position: Tensor,
    /// The window's own expected position (B, 2), zones too: what its losses read, so
    /// that their gradient stays inside this stage.
    pub found: Tensor,
    /// Log-probability of each pixel of the window (B, CROP²), row-major.
    pub log_map: Tensor,
    /// The image position of each window's first pixel's centre (B, 2) in [-1, 1].
    pub origin: Tensor,
    /// 1 where the conditioning names a kind (B,), 0 for a zone.
    pub given: Tensor,
    /// Side of the full image, in pixels.
    pub side: usize,
}

impl Refine {
    /// Draws the stage's parameters.
    pub fn new(p: &mut Params) -> Result<Refine> {
        let mut convs = Vec::new();
        let mut films = Vec::new();
        for (i, (inp, out)) in [(INPUTS, HIDDEN), (HIDDEN, HIDDEN), (HIDDEN, 1)]
            .into_iter()
            .enumerate()
        {
            convs.push(conv(p, &format!("refine.conv{}", i + 1), inp, out, 3, 1)?);
            if out == HIDDEN {
                films.push(Film::new(p, &format!("refine.film{}", i + 1), DIM, out)?);
            }
        }
        let dev = p.device().clone();
        let mut offsets = Vec::with_capacity(CROP * CROP * 2);
        let mut xy = vec![0f32; 2 * CROP * CROP];
        for row in 0..CROP {
            for col in 0..CROP {
                offsets.extend([col as f32, row as f32]);
                let at = |v: usize| (v as f32 + 0.5) / CROP as f32 * 2.0 - 1.0;
                xy[row * CROP + col] = at(col);
                xy[CROP * CROP + row * CROP + col] = at(row);
            }
        }
        Ok(Refine {
            convs,
            films,
            offsets: Tensor::from_vec(offsets, (CROP * CROP, 2), &dev)?,
            coords: Tensor::from_vec(xy, (1, 2, CROP, CROP), &dev)?,
        })
    }

    /// The finer keypoint for images (B, 4, S, S), the colour map's logits (B, 1, S/2,
    /// S/2), the words conditioning (B, 3 × 384) and the trunk's keypoint (B, 2).
    pub fn forward(
        &self,
        image: &Tensor,
        colour: &Tensor,
        words: &Tensor,
        coarse: &Tensor,
    ) -> Result<Refined> {
        let (b, _, side, _) = image.dims4()?;
        let half = CROP / 2;
        let colour = colour.detach().upsample_nearest2d(side, side)?;
        let padded = Tensor::cat(&[image, &colour], 1)?
            .pad_with_zeros(2, half, half)?
            .pad_with_zeros(3, half, half)?;
        // The pixel each keypoint falls in; the window starts `half` before it, which
        // in the padded image is the pixel's own index.
        let pixel = |v: f32| -> usize {
            let p = ((v + 1.0) / 2.0 * side as f32).floor();
            if p.is_finite() {
                p.clamp(0.0, side as f32 - 1.0) as usize
            } else {
                side / 2
            }
        };
        let centres = coarse.detach().to_vec2::<f32>()?;
        let mut crops = Vec::with_capacity(b);
        let mut origin = Vec::with_capacity(2 * b);
        for (i, c) in centres.iter().enumerate() {
            let (col, row) = (pixel(c[0]), pixel(c[1]));
            crops.push(
                padded
                    .narrow(0, i, 1)?
                    .narrow(2, row, CROP)?
                    .narrow(3, col, CROP)?,
            );
            let at = |p: usize| ((p as f32 - half as f32) + 0.5) / side as f32 * 2.0 - 1.0;
            origin.extend([at(col), at(row)]);
        }
        let coords = self.coords.broadcast_as((b, 2, CROP, CROP))?;
        let mut x = Tensor::cat(&[&Tensor::cat(&crops, 0)?, &coords], 1)?;
        let kind = words.narrow(1, 2 * DIM, DIM)?;
        let given = word_given(&kind)?;
        for (i, c) in self.convs.iter().enumerate() {
            x = c.forward(&x)?;
            if let Some(f) = self.films.get(i) {
                x = f.forward(&x, &kind)?.relu()?;
            }
        }
        let logits = (x.flatten_from(1)? * GAIN)?;
        let log_map = candle_nn::ops::log_softmax(&logits, D::Minus1)?;
        let pixels = log_map.exp()?.matmul(&self.offsets)?; // (B, 2), pixels from origin
        let origin = Tensor::from_vec(origin, (b, 2), image.device())?;
        let found = (&origin + (pixels * (2.0 / side as f64))?)?;
        let g = given.unsqueeze(1)?;
        let position = (found.broadcast_mul(&g)? + coarse.broadcast_mul(&(1.0 - &g)?)?)?;
        Ok(Refined {
            position,
            found,
            log_map,
            origin,
            given,
            side,
        })
    }
}

/// The window's loss where the object's true position `target` (B, 2) is known
/// (`known`, B) and inside the window: the cross-entropy of its map against a Gaussian
/// of one pixel around the target plus [`KEYPOINT_WEIGHT`] × the squared error of its
/// position, each the mean over those rows; with that squared error alone. `None`
/// where there are no such rows.
pub fn losses(r: &Refined, target: &Tensor, known: &Tensor) -> Result<Option<(Tensor, Tensor)>> {
    let b = target.dim(0)?;
    let t = target.to_vec2::<f32>()?;
    let o = r.origin.to_vec2::<f32>()?;
    let k = known.to_vec1::<f32>()?;
    let g = r.given.to_vec1::<f32>()?;
    let scale = r.side as f32 / 2.0;
    let mut want = vec![0f32; b * CROP * CROP];
    let mut mask = vec![0f32; b];
    for i in 0..b {
        // The target in the window's pixels.
        let (x, y) = ((t[i][0] - o[i][0]) * scale, (t[i][1] - o[i][1]) * scale);
        let inside =
            (-0.5..CROP as f32 - 0.5).contains(&x) && (-0.5..CROP as f32 - 0.5).contains(&y);
        if !(inside && k[i] > 0.0 && g[i] > 0.0) {
            continue;
        }
        mask[i] = 1.0;
        let row = &mut want[i * CROP * CROP..(i + 1) * CROP * CROP];
        for (j, w) in row.iter_mut().enumerate() {
            let (dx, dy) = ((j % CROP) as f32 - x, (j / CROP) as f32 - y);
            *w = (-0.5 * (dx * dx + dy * dy)).exp();
        }
        let sum: f32 = row.iter().sum();
        row.iter_mut().for_each(|w| *w /= sum);
    }
    let n: f32 = mask.iter().sum();
    if n == 0.0 {
        return Ok(None);
    }
    let dev = target.device();
    let want = Tensor::from_vec(want, (b, CROP * CROP), dev)?;
    let mask = Tensor::from_vec(mask, b, dev)?;
    let ce = (want * &r.log_map)?.sum(D::Minus1)?.neg()?;
    let ce = ((ce * &mask)?.sum_all()? / n as f64)?;
    let err = (&r.found - target)?.sqr()?.sum(D::Minus1)?;
    let err = ((err * &mask)?.sum_all()? / n as f64)?;
    Ok(Some(((ce + (&err * KEYPOINT_WEIGHT)?)?, err)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};

    fn stage() -> Refine {
        Refine::new(&mut Params::seeded(4)).unwrap()
    }

    /// Row 0 names a kind (the words' third slot), row 1 is a zone (zeros there).
    fn words() -> Tensor {
        let mut w = vec![0.1f32; 2 * 3 * DIM];
        w[3 * DIM + 2 * DIM..].iter_mut().for_each(|x| *x = 0.0);
        Tensor::from_vec(w, (2, 3 * DIM), &Device::Cpu).unwrap()
    }

    fn run(coarse: [[f32; 2]; 2]) -> Refined {
        let dev = Device::Cpu;
        let image = Tensor::randn(0f32, 0.3, (2, 4, 64, 64), &dev).unwrap();
        let colour = Tensor::zeros((2, 1, 32, 32), DType::F32, &dev).unwrap();
        let coarse = Tensor::from_vec(coarse.concat(), (2, 2), &dev).unwrap();
        stage().forward(&image, &colour, &words(), &coarse).unwrap()
    }

    #[test]
    fn the_window_is_around_the_trunks_keypoint_and_a_zone_keeps_the_trunks() {
        let r = run([[-0.5, 0.25], [0.3, -0.2]]);
        let origin = r.origin.to_vec2::<f32>().unwrap();
        // -0.5 falls in pixel 16 of 64, 0.25 in pixel 40; the window starts 10 before.
        let at = |p: f32| (p + 0.5) / 32.0 - 1.0;
        assert_eq!(origin[0], vec![at(6.0), at(30.0)]);
        let pos = r.position.to_vec2::<f32>().unwrap();
        let last = 2.0 * (CROP - 1) as f32 / 64.0;
        for (p, o) in pos[0].iter().zip(&origin[0]) {
            assert!(*p >= *o && *p <= o + last, "{p} outside the window at {o}");
        }
        assert_eq!(pos[1], vec![0.3, -0.2], "a zone keeps the trunk's keypoint");
        assert_eq!(r.given.to_vec1::<f32>().unwrap(), vec![1.0, 0.0]);
        // A keypoint off the image, or not a number, still gives a window on it.
        let r = run([[f32::NAN, 7.0], [-3.0, 0.0]]);
        let origin = r.origin.to_vec2::<f32>().unwrap();
        assert_eq!(origin[0], vec![at(22.0), at(53.0)]);
        assert_eq!(origin[1][0], at(-10.0));
    }

    #[test]
    fn its_losses_are_off_where_the_object_is_outside_the_window_or_for_a_zone() {
        let r = run([[0.0, 0.0], [0.0, 0.0]]);
        let dev = Device::Cpu;
        let known = Tensor::from_vec(vec![1f32, 1.0], 2, &dev).unwrap();
        let far = Tensor::from_vec(vec![0.9f32, 0.9, 0.0, 0.0], (2, 2), &dev).unwrap();
        // Row 0's target is outside its window, row 1 is a zone.
        assert!(losses(&r, &far, &known).unwrap().is_none());
        let near = Tensor::from_vec(vec![0.05f32, -0.05, 0.0, 0.0], (2, 2), &dev).unwrap();
        let (total, err) = losses(&r, &near, &known).unwrap().expect("row 0 counts");
        let (total, err) = (
            total.to_scalar::<f32>().unwrap(),
            err.to_scalar::<f32>().unwrap(),
        );
        assert!(
            total.is_finite() && total > 0.0 && err.is_finite(),
            "{total} {err}"
        );
        let unknown = Tensor::from_vec(vec![0f32, 1.0], 2, &dev).unwrap();
        assert!(losses(&r, &near, &unknown).unwrap().is_none());
    }
}
