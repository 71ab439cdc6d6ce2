//! The one place a training run writes its files: a skill's weights, config, report and
//! loss curve, its value network's weights, config and calibration plot.

use std::path::{Path, PathBuf};

use serde::Serialize;

use super::error::{io, Result};
use super::ValueReport;
use crate::data::Skill;
use crate::params::Params;
use crate::plot::{self, Series};
use crate::policy::{PolicyConfig, Variant};
use crate::runner::PolicyFile;
use crate::train::LossPoint;
use crate::value::ValueQuality;

/// Paths of a trained skill's files in `dir`.
pub fn paths(dir: &Path, skill: Skill, variant: Variant) -> [PathBuf; 4] {
    let stem = format!("{}-{}", skill.name(), variant.name());
    [
        dir.join(format!("{stem}.safetensors")),
        dir.join(format!("{stem}.json")),
        dir.join(format!("{stem}.report.json")),
        dir.join(format!("{stem}.loss.png")),
    ]
}

/// Paths of a skill's value network in `dir`: weights, config, calibration plot.
pub fn value_paths(dir: &Path, skill: Skill, variant: Variant) -> [PathBuf; 3] {
    let stem = format!("{}-{}-value", skill.name(), variant.name());
    [
        dir.join(format!("{stem}.safetensors")),
        dir.join(format!("{stem}.json")),
        dir.join(format!("{stem}.calibration.png")),
    ]
}

/// Writes `params` and their config (`PolicyFile`) as `weights` and `config`.
pub fn write_network(
    params: &Params,
    skill: Skill,
    cfg: &PolicyConfig,
    weights: &Path,
    config: &Path,
) -> Result<()> {
    params.save(weights)?;
    let file = PolicyFile {
        skill: skill.name().to_string(),
        config: cfg.clone(),
        camera: Some(crate::runner::training_camera()),
    };
    write_json(config, &file)
}

/// Writes `value` as pretty JSON.
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value).unwrap_or_default();
    std::fs::write(path, text).map_err(io(path))
}

/// Replaces the `value` section of the report at `path` (a missing or unreadable
/// report becomes one naming `skill`); the policy's figures are kept.
pub fn replace_report_value(path: &Path, skill: Skill, value: &ValueReport) -> Result<()> {
    let mut report: serde_json::Value = std::fs::read_to_string(path)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_else(|| serde_json::json!({ "skill": skill.name() }));
    if let Some(obj) = report.as_object_mut() {
        obj.insert(
            "value".into(),
            serde_json::to_value(value).unwrap_or_default(),
        );
    }
    write_json(path, &report)
}

/// Writes the value network's calibration on both colour sets as a PNG.
pub fn write_calibration_png(
    png: &Path,
    training: &ValueQuality,
    held_out: &ValueQuality,
) -> Result<()> {
    let cal = |q: &ValueQuality| -> Vec<(f64, f64)> {
        q.calibration
            .iter()
            .filter(|b| b.2 > 0)
            .map(|b| (b.0, b.1))
            .collect()
    };
    plot::write_png(
        png,
        &[
            Series {
                label: "perfect calibration",
                points: vec![(0.0, 0.0), (1.0, 1.0)],
                rgb: [170, 170, 170],
            },
            Series {
                label: "training colours",
                points: cal(training),
                rgb: [200, 40, 40],
            },
            Series {
                label: "held-out colours",
                points: cal(held_out),
                rgb: [40, 120, 200],
            },
        ],
        Some((0.0, 1.0)),
        false,
    )
    .map_err(io(png))
}

/// The loss every 10 steps, averaged over them.
pub fn loss_curve(curve: &[LossPoint]) -> Vec<LossPoint> {
    curve
        .chunks(10)
        .map(|c| {
            let n = c.len() as f32;
            LossPoint {
                step: c[0].step,
                total: c.iter().map(|p| p.total).sum::<f32>() / n,
                action: c.iter().map(|p| p.action).sum::<f32>() / n,
                suction: c.iter().map(|p| p.suction).sum::<f32>() / n,
                terminate: c.iter().map(|p| p.terminate).sum::<f32>() / n,
                keypoint: c.iter().map(|p| p.keypoint).sum::<f32>() / n,
                map: c.iter().map(|p| p.map).sum::<f32>() / n,
                refined: c.iter().map(|p| p.refined).sum::<f32>() / n,
            }
        })
        .collect()
}

/// One curve of the loss plot: its label, the part of the loss, its colour.
type LossPart = (&'static str, fn(&LossPoint) -> f32, [u8; 3]);

/// Writes the loss curve as a PNG.
pub fn write_loss_png(png: &Path, loss: &[LossPoint]) -> Result<()> {
    let pts = |f: fn(&LossPoint) -> f32| -> Vec<(f64, f64)> {
        loss.iter().map(|p| (p.step as f64, f(p) as f64)).collect()
    };
    let parts: [LossPart; 6] = [
        ("total", |p| p.total, [20, 20, 20]),
        ("action", |p| p.action, [200, 40, 40]),
        ("suction", |p| p.suction, [40, 120, 200]),
        ("terminate", |p| p.terminate, [40, 160, 60]),
        ("keypoint", |p| p.keypoint, [160, 60, 200]),
        ("object map", |p| p.map, [220, 140, 20]),
    ];
    let series: Vec<Series> = parts
        .iter()
        .map(|&(label, f, rgb)| Series {
            label,
            points: pts(f),
            rgb,
        })
        .collect();
    plot::write_png(png, &series, None, false).map_err(io(png))
}
