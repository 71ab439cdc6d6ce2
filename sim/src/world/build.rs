//! Building the scene's bodies: the table, and each object (a dynamic block, or a fixed
//! bowl of several colliders).

use super::*;

/// The table: a fixed box whose top is the plane z = 0.
pub(super) fn insert_table(phys: &mut PhysicsWorld) {
    let env = InteractionGroups::new(G_ENV, G_OBJ, InteractionTestMode::And);
    let table = phys.insert_body(RigidBodyBuilder::fixed());
    phys.insert_collider(
        ColliderBuilder::cuboid(0.6, 0.5, 0.025)
            .translation(Vector::new(0.0, -0.1, -0.025))
            .friction(0.7)
            .collision_groups(env)
            .user_data(pack_rgb(TABLE_RGB)),
        Some(table),
    );
}

/// One object of the scene at `(x, y, yaw)` on the table: a dynamic block, or a fixed
/// bowl of several colliders.
pub(super) fn insert_object(
    phys: &mut PhysicsWorld,
    spec: ObjectSpec,
    [x, y, yaw]: [f64; 3],
) -> Object {
    let color = pack_rgb(scene::rgb(&spec.color).unwrap_or([0.5; 3]));
    let groups = InteractionGroups::new(G_OBJ, G_ENV | G_OBJ | G_CUP, InteractionTestMode::And);
    let body = match spec.kind {
        ObjectKind::Block => {
            let body = phys.insert_body(
                RigidBodyBuilder::dynamic()
                    .translation(Vector::new(x as f32, y as f32, BLOCK_HALF as f32))
                    .rotation(Vector::new(0.0, 0.0, yaw as f32))
                    .angular_damping(0.5)
                    .linear_damping(0.1)
                    .ccd_enabled(true),
            );
            let h = BLOCK_HALF as f32;
            phys.insert_collider(
                ColliderBuilder::cuboid(h, h, h)
                    .density(800.0)
                    .friction(0.8)
                    .collision_groups(groups)
                    .user_data(color),
                Some(body),
            );
            body
        }
        ObjectKind::Bowl => {
            let body = phys.insert_body(
                RigidBodyBuilder::fixed().translation(Vector::new(x as f32, y as f32, 0.0)),
            );
            for c in bowl_colliders() {
                phys.insert_collider(c.collision_groups(groups).user_data(color), Some(body));
            }
            body
        }
    };
    Object { spec, body }
}

/// The colliders of a bowl in its own frame: a round base and eight wall segments.
fn bowl_colliders() -> Vec<ColliderBuilder> {
    let mut out = vec![
        ColliderBuilder::cylinder((BOWL_BASE / 2.0) as f32, BOWL_RADIUS as f32)
            .rotation(Vector::new(std::f32::consts::FRAC_PI_2, 0.0, 0.0))
            .translation(Vector::new(0.0, 0.0, (BOWL_BASE / 2.0) as f32))
            .friction(0.6),
    ];
    let mid = BOWL_RADIUS - BOWL_WALL / 2.0;
    let half_len = mid * (std::f64::consts::PI / 8.0).tan() + BOWL_WALL / 2.0;
    for k in 0..8 {
        let theta = k as f64 * std::f64::consts::PI / 4.0;
        out.push(
            ColliderBuilder::cuboid(
                (BOWL_WALL / 2.0) as f32,
                half_len as f32,
                (BOWL_HEIGHT / 2.0) as f32,
            )
            .rotation(Vector::new(0.0, 0.0, theta as f32))
            .translation(vec_to_glam(&Vector3::new(
                mid * theta.cos(),
                mid * theta.sin(),
                BOWL_HEIGHT / 2.0,
            )))
            .friction(0.6),
        );
    }
    out
}
