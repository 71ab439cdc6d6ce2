//! The colour map ([`PolicyConfig::colour_map`]): a per-pixel colour detector asked for
//! the instructed object's colour word, whose logits join the object keypoint's map.
//!
//! ```text
//! RGB 3×64×64 ─ every other pixel ─ conv1×1 (16) ─ FiLM(colour word) ─ ReLU ─ conv1×1 (1)
//!   ─ × (colour word given) ─ added to channel 0 of the trunk, before the spatial softmax
//! ```
//!
//! It sees one pixel's colour and nothing around it, so it cannot learn a shape: what it
//! learns for "purple" from purple bowls (places) is purple pixels, and those are a
//! purple block's too (a held-out pick). The trunk's channel 0 still tells a block from
//! a bowl. It is trained on its own as well (its map against the object's position, as
//! channel 0 is), so that it locates by colour whatever the trunk does.

use candle_core::{DType, Module, Result, Tensor, D};

use super::film::Film;
use super::layers::conv;
use crate::conv::Conv;
use crate::encoder::DIM;
use crate::params::Params;

/// Width of the colour map's hidden layer.
pub const HIDDEN: usize = 16;

/// The per-pixel colour detector.
pub struct ColourMap {
    first: Conv,
    film: Film,
    second: Conv,
}

/// Its output for a batch.
pub struct ColourLogits {
    /// Logits (B, 1, side/2, side/2), zero where no colour word was given.
    pub logits: Tensor,
    /// 1 where the conditioning carries a colour word, 0 for a zone (B,).
    pub given: Tensor,
}

impl ColourMap {
    /// Its parameters, drawn from or read by `p` (`colour.*`).
    pub fn new(p: &mut Params) -> Result<ColourMap> {
        Ok(ColourMap {
            first: conv(p, "colour.conv1", 3, HIDDEN, 1, 2)?,
            film: Film::new(p, "colour.film", DIM, HIDDEN)?,
            second: conv(p, "colour.conv2", HIDDEN, 1, 1, 1)?,
        })
    }

    /// The map for images (B, 4, side, side) and a words conditioning (B, 3 × 384): the
    /// colour word's embedding is its middle third.
    pub fn forward(&self, image: &Tensor, cond: &Tensor) -> Result<ColourLogits> {
        let word = cond.narrow(1, DIM, DIM)?;
        let given = word.abs()?.sum(D::Minus1)?.gt(0f64)?.to_dtype(DType::F32)?;
        let rgb = image.narrow(1, 0, 3)?.contiguous()?;
        let h = self
            .film
            .forward(&self.first.forward(&rgb)?, &word)?
            .relu()?;
        let logits = self.second.forward(&h)?;
        let mask = given.reshape((given.dim(0)?, 1, 1, 1))?;
        Ok(ColourLogits {
            logits: logits.broadcast_mul(&mask)?,
            given,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nets::{Policy, PolicyConfig, Variant};
    use candle_core::Device;

    fn bits(p: &Params, name: &str) -> Vec<u32> {
        let (_, v) = p.named().find(|(n, _)| *n == name).unwrap();
        let t = v.as_tensor().flatten_all().unwrap();
        t.to_vec1::<f32>()
            .unwrap()
            .iter()
            .map(|x| x.to_bits())
            .collect()
    }

    #[test]
    fn a_network_with_the_colour_map_draws_every_other_weight_as_without_it() {
        let words = PolicyConfig::new(Variant::Film).with_words(true);
        let mut without = Params::seeded(5);
        Policy::new(&words, &mut without).unwrap();
        let mut with = Params::seeded(5);
        Policy::new(&words.with_colour_map(true), &mut with).unwrap();
        let names: Vec<&str> = without.named().map(|(n, _)| n).collect();
        for name in &names {
            assert_eq!(bits(&without, name), bits(&with, name), "{name}");
        }
        let extra: Vec<&str> = with
            .named()
            .map(|(n, _)| n)
            .filter(|n| !names.contains(n))
            .collect();
        assert!(!extra.is_empty() && extra.iter().all(|n| n.starts_with("colour.")));
    }

    #[test]
    fn without_a_colour_word_the_map_adds_nothing() {
        let map = ColourMap::new(&mut Params::seeded(2)).unwrap();
        let dev = Device::Cpu;
        let image = Tensor::randn(0f32, 0.3, (2, 4, 64, 64), &dev).unwrap();
        // Row 0 names a colour word, row 1 (a zone) has zeros where the words go.
        let mut cond = vec![0.1f32; 2 * 3 * DIM];
        cond[3 * DIM..].iter_mut().skip(DIM).for_each(|x| *x = 0.0);
        let cond = Tensor::from_vec(cond, (2, 3 * DIM), &dev).unwrap();
        let out = map.forward(&image, &cond).unwrap();
        assert_eq!(out.logits.dims(), &[2, 1, 32, 32]);
        assert_eq!(out.given.to_vec1::<f32>().unwrap(), vec![1.0, 0.0]);
        let rows = out.logits.flatten_from(1).unwrap().abs().unwrap();
        let sums = rows.sum(1).unwrap().to_vec1::<f32>().unwrap();
        assert!(sums[0] > 0.0 && sums[1] == 0.0, "{sums:?}");
    }
}
