//! The RGB-D camera: fixed above the table at an angle, rendered by casting one ray per
//! pixel against the colliders. Colour is the collider's colour with Lambert shading;
//! depth is metres along the optical axis (0 where the ray hits nothing).

use ::nalgebra::{Isometry3, Matrix3, Rotation3, UnitQuaternion, Vector3};
use base64::Engine;
use rapier3d::prelude::*;
use sayzen_schemas::CameraImage;

use crate::convert::vec_to_glam;
use crate::SimError;

/// A camera's settings: the vocabulary's [`CameraSettings`](sayzen_schemas::vocab::CameraSettings).
pub type CameraConfig = sayzen_schemas::vocab::CameraSettings;

/// Most pixels per side a camera may have.
pub const MAX_SIDE: u32 = 1024;

/// A camera ready to render: its pose and the ray direction of every pixel.
#[derive(Clone, Debug)]
pub struct Camera {
    cfg: CameraConfig,
    world_from_camera: Isometry3<f64>,
    /// Unit ray directions in the world frame, row-major.
    rays: Vec<(Vector, f32)>,
}

/// One rendered frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `rgb8`, row-major.
    pub rgb: Vec<u8>,
    /// Metres along the optical axis, row-major.
    pub depth: Vec<f32>,
}

impl Frame {
    /// As the message type, base64 inside.
    pub fn to_message(&self) -> CameraImage {
        let b64 = base64::engine::general_purpose::STANDARD;
        let depth: Vec<u8> = self.depth.iter().flat_map(|d| d.to_le_bytes()).collect();
        CameraImage {
            width: self.width,
            height: self.height,
            rgb: b64.encode(&self.rgb),
            depth: b64.encode(depth),
        }
    }
}

const LIGHT: [f64; 3] = [0.3, -0.25, 1.0];
const BACKGROUND: [u8; 3] = [40, 44, 52];

impl Camera {
    /// A camera from its configuration; refuses sizes of zero or over [`MAX_SIDE`].
    pub fn new(cfg: CameraConfig) -> Result<Camera, SimError> {
        if cfg.width == 0 || cfg.height == 0 || cfg.width > MAX_SIDE || cfg.height > MAX_SIDE {
            return Err(SimError::BadConfig(format!(
                "camera size {}×{} must be between 1 and {MAX_SIDE} a side",
                cfg.width, cfg.height
            )));
        }
        if !(cfg.fov_y_deg > 1.0 && cfg.fov_y_deg < 170.0) {
            return Err(SimError::BadConfig(
                "camera field of view must be in (1°, 170°)".into(),
            ));
        }
        let eye = Vector3::from(cfg.eye);
        let forward = (Vector3::from(cfg.target) - eye).normalize();
        let right = forward.cross(&Vector3::z());
        if right.norm().is_nan() || right.norm() <= 1e-6 {
            return Err(SimError::BadConfig(
                "camera must not look straight up or down".into(),
            ));
        }
        let right = right.normalize();
        let down = forward.cross(&right);
        // Optical frame: x right, y down, z forward.
        let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[right, down, forward]));
        let world_from_camera =
            Isometry3::from_parts(eye.into(), UnitQuaternion::from_rotation_matrix(&rot));
        let f = (cfg.height as f64 / 2.0) / (cfg.fov_y_deg.to_radians() / 2.0).tan();
        let mut rays = Vec::with_capacity((cfg.width * cfg.height) as usize);
        for v in 0..cfg.height {
            for u in 0..cfg.width {
                let x = (u as f64 + 0.5 - cfg.width as f64 / 2.0) / f;
                let y = (v as f64 + 0.5 - cfg.height as f64 / 2.0) / f;
                let d = (right * x + down * y + forward).normalize();
                // Depth along the optical axis is toi times this cosine.
                rays.push((vec_to_glam(&d), d.dot(&forward) as f32));
            }
        }
        Ok(Camera {
            cfg,
            world_from_camera,
            rays,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &CameraConfig {
        &self.cfg
    }

    /// Pose of the optical frame in the world.
    pub fn world_from_camera(&self) -> Isometry3<f64> {
        self.world_from_camera
    }

    /// Where the world point `p` appears in the image, as (x, y) in [-1, 1] across the
    /// width and down the height (pixel centres at `(i + 0.5) / side · 2 − 1`); `None`
    /// behind the camera.
    pub fn project(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        let c = self
            .world_from_camera
            .inverse_transform_point(&Vector3::from(p).into());
        if c.z <= 1e-6 {
            return None;
        }
        let (w, h) = (self.cfg.width as f64, self.cfg.height as f64);
        let f = (h / 2.0) / (self.cfg.fov_y_deg.to_radians() / 2.0).tan();
        let u = f * c.x / c.z + w / 2.0;
        let v = f * c.y / c.z + h / 2.0;
        Some([u / w * 2.0 - 1.0, v / h * 2.0 - 1.0])
    }

    /// Renders the world as it is now.
    pub fn render(&self, phys: &PhysicsWorld) -> Frame {
        let qp = phys.query_pipeline();
        let eye = vec_to_glam(&self.world_from_camera.translation.vector);
        let light = vec_to_glam(&Vector3::from(LIGHT).normalize());
        let n = self.rays.len();
        let mut rgb = Vec::with_capacity(n * 3);
        let mut depth = Vec::with_capacity(n);
        for &(dir, cos) in &self.rays {
            let ray = Ray::new(eye, dir);
            match qp.cast_ray_and_get_normal(&ray, 5.0, true) {
                Some((handle, hit)) => {
                    let packed = phys.colliders.get(handle).map_or(0, |c| c.user_data);
                    let shade = 0.35 + 0.65 * hit.normal.dot(light).max(0.0);
                    for shift in [16, 8, 0] {
                        let c = ((packed >> shift) & 0xff) as f32;
                        rgb.push((c * shade).round().clamp(0.0, 255.0) as u8);
                    }
                    depth.push(hit.time_of_impact * cos);
                }
                None => {
                    rgb.extend_from_slice(&BACKGROUND);
                    depth.push(0.0);
                }
            }
        }
        Frame {
            width: self.cfg.width,
            height: self.cfg.height,
            rgb,
            depth,
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::{SimConfig, World};
    use sayzen_schemas::SceneSpec;

    #[test]
    fn a_projected_block_centre_lands_on_the_block() {
        let scene = SceneSpec {
            objects: vec!["red block".into(), "blue block".into(), "green bowl".into()],
            seed: 4,
            poses: None,
        };
        let world = World::new(SimConfig::default(), &scene).unwrap();
        let cam = world.camera().unwrap();
        let frame = world.render().unwrap();
        for (spec, pose) in world.objects() {
            if spec.name.ends_with("bowl") {
                continue;
            }
            let mut top = pose.translation.vector;
            top.z += 0.02;
            let [x, y] = cam.project([top.x, top.y, top.z]).unwrap();
            let u = ((x + 1.0) / 2.0 * frame.width as f64) as usize;
            let v = ((y + 1.0) / 2.0 * frame.height as f64) as usize;
            let px = &frame.rgb[3 * (v * frame.width as usize + u)..][..3];
            let (r, b) = (px[0] as i32, px[2] as i32);
            match spec.name.as_str() {
                "red block" => assert!(r > b + 40, "{}: {px:?}", spec.name),
                _ => assert!(b > r + 40, "{}: {px:?}", spec.name),
            }
        }
    }
}
