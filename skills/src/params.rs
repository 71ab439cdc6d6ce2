//! Parameters of a network: created from a seed (so the same seed gives the same
//! weights; candle's own CPU initialisers draw from an unseeded generator) or loaded from
//! a safetensors file, in one fixed order.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use crate::error::SkillsError;
use candle_core::{DType, Device, Result, Tensor, Var};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// How a new parameter starts.
#[derive(Clone, Copy, Debug)]
pub enum Init {
    /// Uniform in ±1/√fan_in (PyTorch's default for linear and conv layers).
    FanIn(usize),
    /// All zeros (FiLM projections, so they start as the identity).
    Zeros,
}

/// The parameters of one network.
pub struct Params {
    vars: BTreeMap<String, Var>,
    loaded: Option<HashMap<String, Tensor>>,
    /// A loaded tensor that is missing or of another shape is drawn fresh instead of
    /// being an error (warm starts).
    lenient: bool,
    rng: ChaCha8Rng,
    device: Device,
}

impl Params {
    /// Fresh parameters drawn from `seed`.
    pub fn seeded(seed: u64) -> Params {
        Params {
            vars: BTreeMap::new(),
            loaded: None,
            lenient: false,
            rng: ChaCha8Rng::seed_from_u64(seed),
            device: Device::Cpu,
        }
    }

    /// Parameters read from a safetensors file.
    pub fn load(path: &Path) -> Result<Params> {
        let loaded = candle_core::safetensors::load(path, &Device::Cpu)?;
        Ok(Params {
            vars: BTreeMap::new(),
            loaded: Some(loaded),
            lenient: false,
            rng: ChaCha8Rng::seed_from_u64(0),
            device: Device::Cpu,
        })
    }

    /// Parameters that start from `from`'s tensors where a name and shape match, and are
    /// drawn from `seed` elsewhere (a value network starting from its policy's trunk).
    pub fn warm(seed: u64, from: &Params) -> Params {
        Params {
            lenient: true,
            rng: ChaCha8Rng::seed_from_u64(seed),
            ..from.detached()
        }
    }

    /// A copy of these parameters' current values, to build the same network from
    /// again (every name must be there: nothing is drawn).
    pub fn detached(&self) -> Params {
        Params {
            loaded: Some(
                self.vars
                    .iter()
                    .map(|(k, v)| (k.clone(), v.as_tensor().detach()))
                    .collect(),
            ),
            ..Params::seeded(0)
        }
    }

    /// The device tensors live on.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// The parameter `name` of `shape`: loaded, or drawn by `init`.
    pub fn get(&mut self, name: &str, shape: &[usize], init: Init) -> Result<Tensor> {
        let reuse = match &self.loaded {
            Some(map) if self.lenient => map.get(name).is_some_and(|t| t.dims() == shape),
            Some(_) => true,
            None => false,
        };
        let t = match &self.loaded {
            Some(map) if reuse => {
                let t = map
                    .get(name)
                    .ok_or_else(|| SkillsError::MissingTensor(name.to_string()))?;
                if t.dims() != shape {
                    return Err(SkillsError::TensorShape {
                        name: name.to_string(),
                        file: t.dims().to_vec(),
                        want: shape.to_vec(),
                    }
                    .into());
                }
                t.to_dtype(DType::F32)?
            }
            _ => {
                let n: usize = shape.iter().product();
                let values: Vec<f32> = match init {
                    Init::Zeros => vec![0.0; n],
                    Init::FanIn(fan_in) => {
                        let bound = 1.0 / (fan_in.max(1) as f32).sqrt();
                        (0..n).map(|_| self.rng.gen_range(-bound..bound)).collect()
                    }
                };
                Tensor::from_vec(values, shape, &self.device)?
            }
        };
        let var = Var::from_tensor(&t)?;
        let out = var.as_tensor().clone();
        self.vars.insert(name.to_string(), var);
        Ok(out)
    }

    /// Every parameter, in name order (for the optimiser).
    pub fn vars(&self) -> Vec<Var> {
        self.vars.values().cloned().collect()
    }

    /// Every parameter with its name, in name order.
    pub fn named(&self) -> impl Iterator<Item = (&str, &Var)> {
        self.vars.iter().map(|(k, v)| (k.as_str(), v))
    }

    /// Number of scalar parameters.
    pub fn count(&self) -> usize {
        self.vars.values().map(|v| v.elem_count()).sum()
    }

    /// Writes every parameter to a safetensors file.
    pub fn save(&self, path: &Path) -> Result<()> {
        let map: HashMap<String, Tensor> = self
            .vars
            .iter()
            .map(|(k, v)| (k.clone(), v.as_tensor().clone()))
            .collect();
        candle_core::safetensors::save(&map, path)
    }
}
