//! The word maps ([`PolicyConfig::colour_map`], [`PolicyConfig::kind_map`]): small
//! detectors asked for one of the instructed object's words, each seeing only the part
//! of the image that word is about, whose logits join the object keypoint's map.
//!
//! ```text
//! colour: RGB ─ every other pixel ─ conv1×1 (16) ─ FiLM(colour word) ─ ReLU ─ conv1×1 (1)
//! kind:   depth ─ conv5×5/2 (8) ─ FiLM(kind word) ─ ReLU ─ conv3×3 (8) ─ FiLM ─ ReLU ─ conv1×1 (1)
//!   each × (word given), added to channel 0 of the trunk before the spatial softmax
//! ```
//!
//! The colour map sees one pixel's colour and nothing around it, so it cannot learn a
//! shape: what it learns for "purple" from purple bowls (places) is purple pixels, and
//! those are a purple block's too (a held-out pick). The kind map sees depth and no
//! colour, so what it learns for "block" holds for a block of any colour, and an orange
//! bowl (held out) is a bowl to it like any other. Each is trained on its own as well
//! (its map against the object's position, as channel 0 is), so that it locates by its
//! word whatever the trunk does.

use candle_core::{DType, Module, Result, Tensor, D};

use super::film::Film;
use super::layers::conv;
use crate::conv::Conv;
use crate::encoder::DIM;
use crate::params::Params;

/// Width of the colour map's hidden layer.
pub const HIDDEN: usize = 16;

/// Width of the kind map's hidden layers.
pub const KIND_HIDDEN: usize = 8;

/// A detector for one word of the object's.
pub struct WordMap {
    convs: Vec<Conv>,
    films: Vec<Film>,
    /// The image channels it sees: (first, count).
    channels: (usize, usize),
    /// Which word: 1 the colour, 2 the kind (the conditioning's second and third 384).
    slot: usize,
}

/// Its output for a batch.
pub struct WordLogits {
    /// Logits (B, 1, side/2, side/2), zero where no word was given.
    pub logits: Tensor,
    /// 1 where the conditioning carries the word, 0 for a zone (B,).
    pub given: Tensor,
}

/// 1 where a word's slot of the conditioning (B, 384) holds an embedding, 0 where it
/// is zeros (a zone has no object words) (B,).
pub fn word_given(word: &Tensor) -> Result<Tensor> {
    word.abs()?.sum(D::Minus1)?.gt(0f64)?.to_dtype(DType::F32)
}

impl WordMap {
    /// The colour map (`colour.*`).
    pub fn colour(p: &mut Params) -> Result<WordMap> {
        WordMap::new(
            p,
            "colour",
            (0, 3),
            1,
            &[(3, HIDDEN, 1, 2), (HIDDEN, 1, 1, 1)],
        )
    }

    /// The kind map (`kind.*`).
    pub fn kind(p: &mut Params) -> Result<WordMap> {
        let h = KIND_HIDDEN;
        WordMap::new(
            p,
            "kind",
            (3, 1),
            2,
            &[(1, h, 5, 2), (h, h, 3, 1), (h, 1, 1, 1)],
        )
    }

    /// Convs `(in, out, kernel, stride)`, a FiLM on the word after every one but the
    /// last (named `film`, `film2`, …).
    fn new(
        p: &mut Params,
        name: &str,
        channels: (usize, usize),
        slot: usize,
        layers: &[(usize, usize, usize, usize)],
    ) -> Result<WordMap> {
        let mut convs = Vec::new();
        let mut films = Vec::new();
        for (i, &(inp, out, k, stride)) in layers.iter().enumerate() {
            convs.push(conv(
                p,
                &format!("{name}.conv{}", i + 1),
                inp,
                out,
                k,
                stride,
            )?);
            if i + 1 < layers.len() {
                let f = match i {
                    0 => format!("{name}.film"),
                    _ => format!("{name}.film{}", i + 1),
                };
                films.push(Film::new(p, &f, DIM, out)?);
            }
        }
        Ok(WordMap {
            convs,
            films,
            channels,
            slot,
        })
    }

    /// The map for images (B, 4, side, side) and a words conditioning (B, 3 × 384).
    pub fn forward(&self, image: &Tensor, cond: &Tensor) -> Result<WordLogits> {
        let word = cond.narrow(1, self.slot * DIM, DIM)?;
        let given = word_given(&word)?;
        let mut x = image
            .narrow(1, self.channels.0, self.channels.1)?
            .contiguous()?;
        for (i, c) in self.convs.iter().enumerate() {
            x = c.forward(&x)?;
            if let Some(f) = self.films.get(i) {
                x = f.forward(&x, &word)?.relu()?;
            }
        }
        let mask = given.reshape((given.dim(0)?, 1, 1, 1))?;
        Ok(WordLogits {
            logits: x.broadcast_mul(&mask)?,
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
    fn a_network_with_the_word_maps_draws_every_other_weight_as_without_them() {
        let words = PolicyConfig::new(Variant::Film).with_words(true);
        let mut without = Params::seeded(5);
        Policy::new(&words, &mut without).unwrap();
        let mut with = Params::seeded(5);
        let both = words.with_colour_map(true).with_kind_map(true);
        Policy::new(&both, &mut with).unwrap();
        let names: Vec<&str> = without.named().map(|(n, _)| n).collect();
        for name in &names {
            assert_eq!(bits(&without, name), bits(&with, name), "{name}");
        }
        let extra: Vec<&str> = with
            .named()
            .map(|(n, _)| n)
            .filter(|n| !names.contains(n))
            .collect();
        assert!(extra.iter().any(|n| n.starts_with("colour.")));
        assert!(extra.iter().any(|n| n.starts_with("kind.")));
        assert!(extra
            .iter()
            .all(|n| n.starts_with("colour.") || n.starts_with("kind.")));
    }

    #[test]
    fn without_its_word_a_map_adds_nothing() {
        let mut p = Params::seeded(2);
        for map in [
            WordMap::colour(&mut p).unwrap(),
            WordMap::kind(&mut p).unwrap(),
        ] {
            check_gated(&map);
        }
    }

    fn check_gated(map: &WordMap) {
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

    #[test]
    fn with_the_colour_in_the_map_only_the_trunk_never_reads_the_colour_word() {
        let dev = Device::Cpu;
        let image = Tensor::randn(0f32, 0.3, (1, 4, 64, 64), &dev).unwrap();
        let proprio = Tensor::zeros((1, 7), candle_core::DType::F32, &dev).unwrap();
        // Two conditionings that differ only in the colour word's slot.
        let cond = |colour: f32| {
            let mut c = vec![0.05f32; 3 * DIM];
            c[DIM..2 * DIM].iter_mut().for_each(|x| *x = colour);
            Tensor::from_vec(c, (1, 3 * DIM), &dev).unwrap()
        };
        let film = PolicyConfig::new(Variant::Film)
            .with_words(true)
            .with_colour_map(true);
        let mut changed = Vec::new();
        for only in [false, true] {
            let cfg = film.clone().with_colour_in_map_only(only);
            assert_eq!(cfg.colour_in_map_only, only);
            let mut p = Params::seeded(4);
            let net = Policy::new(&cfg, &mut p).unwrap();
            // FiLM projections start at zero: give them weights, and silence the map.
            for (name, var) in p.named() {
                let t = var.as_tensor();
                if name.starts_with("film") {
                    var.set(&Tensor::randn(0f32, 0.05, t.dims(), &dev).unwrap())
                        .unwrap();
                }
                if name.starts_with("colour.conv2") {
                    var.set(&t.zeros_like().unwrap()).unwrap();
                }
            }
            let out = |c: f32| {
                let logits = net.forward(&image, &proprio, &cond(c)).unwrap();
                logits.flatten_all().unwrap().to_vec1::<f32>().unwrap()
            };
            changed.push(out(0.05) != out(0.5));
        }
        // Read by the trunk without the flag; with it, only the (silenced) map reads it.
        assert_eq!(changed, vec![true, false]);
        let no_map = film.with_colour_map(false).with_colour_in_map_only(true);
        assert!(!no_map.colour_in_map_only);
    }

    #[test]
    fn with_the_maps_alone_the_trunk_locates_only_a_zone() {
        let cfg = PolicyConfig::new(Variant::Film)
            .with_words(true)
            .with_maps_alone(true);
        let mut p = Params::seeded(3);
        let net = Policy::new(&cfg, &mut p).unwrap();
        let dev = Device::Cpu;
        let image = Tensor::randn(0f32, 0.3, (2, 4, 64, 64), &dev).unwrap();
        let proprio = Tensor::zeros((2, 7), candle_core::DType::F32, &dev).unwrap();
        // Row 0 names an object (colour and kind words), row 1 a zone (no words).
        let mut cond = vec![0.05f32; 2 * 3 * DIM];
        cond[3 * DIM..].iter_mut().skip(DIM).for_each(|x| *x = 0.0);
        let cond = Tensor::from_vec(cond, (2, 3 * DIM), &dev).unwrap();
        let (_, est) = net.forward_with_keypoints(&image, &proprio, &cond).unwrap();
        let norm = |row: usize, name: &str| -> f32 {
            let l = est.log_map.get(row).unwrap().sum_all().unwrap();
            let grads = (l * -1.0).unwrap().backward().unwrap();
            let (_, var) = p.named().find(|(n, _)| *n == name).unwrap();
            grads.get(var.as_tensor()).map_or(0.0, |g| {
                g.sqr()
                    .unwrap()
                    .sum_all()
                    .unwrap()
                    .to_scalar::<f32>()
                    .unwrap()
            })
        };
        assert_eq!(norm(0, "conv3.weight"), 0.0);
        assert!(norm(0, "colour.conv1.weight") > 0.0);
        assert!(norm(0, "kind.conv1.weight") > 0.0);
        assert!(norm(1, "conv3.weight") > 0.0);
        assert_eq!(norm(1, "colour.conv1.weight"), 0.0);
    }
}
