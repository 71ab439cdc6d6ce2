//! Where the work area's corners (table and 25 cm above) and the arm's base fall in the
//! camera image, in pixels of a 64 × 64 frame, for a few fields of view.
use sayzen_sim::camera::{Camera, CameraConfig};
fn main() {
    for fov in [55.0, 50.0, 46.0, 44.0, 42.0] {
        let cfg = CameraConfig {
            fov_y_deg: fov,
            ..CameraConfig::default()
        };
        let cam = Camera::new(cfg).unwrap();
        let px = |p: [f64; 3]| {
            cam.project(p)
                .map(|q| [((q[0] + 1.0) * 32.0) as i32, ((q[1] + 1.0) * 32.0) as i32])
        };
        let pts = [
            [-0.25, -0.25, 0.0],
            [0.25, -0.25, 0.0],
            [-0.25, 0.25, 0.0],
            [0.25, 0.25, 0.0],
            [-0.25, 0.25, 0.25],
            [0.25, 0.25, 0.25],
            [0.0, -0.42, 0.3],
        ];
        let c: Vec<_> = pts.iter().map(|p| px(*p)).collect();
        println!(
            "fov {fov}: far {:?} {:?} near {:?} {:?} near, 25 cm up {:?} {:?} base, 30 cm up {:?}",
            c[0], c[1], c[2], c[3], c[4], c[5], c[6]
        );
    }
}
