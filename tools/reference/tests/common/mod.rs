//! Scenes built in code for the analytic tests: a tessellated sphere over a
//! square ground plane at y = 0, and the exact geometry to check against.

#![allow(dead_code)]

use glam::Vec3;
use penumbra_passes::scene::{Aabb, Light, LightKind, Mesh, Scene};
use penumbra_reference::{Cache, Reference, SurfacePoint, SurfacePoints};

/// Longitude and latitude segments of the test sphere.
pub const SEGMENTS: u32 = 96;
/// Latitude rings of the test sphere.
pub const RINGS: u32 = 48;

/// Half the side of the ground plane (m). Small enough that the surface
/// offset (10⁻⁴ × diagonal ≈ 3.6 mm here) is far below the test tolerances.
pub const GROUND_HALF: f32 = 12.0;

fn mesh(name: &str, positions: Vec<Vec3>, indices: Vec<u32>) -> Mesh {
    Mesh {
        name: name.into(),
        normals: vec![Vec3::Y; positions.len()],
        bounds: Aabb::from_points(&positions),
        positions,
        uvs: None,
        colors: None,
        indices,
        material: 0,
    }
}

/// A UV sphere with its vertices on the exact sphere (counter-clockwise seen from outside).
pub fn sphere_mesh(center: Vec3, radius: f32) -> Mesh {
    let mut positions = Vec::new();
    for ring in 0..=RINGS {
        let theta = std::f32::consts::PI * ring as f32 / RINGS as f32;
        for seg in 0..=SEGMENTS {
            let phi = std::f32::consts::TAU * seg as f32 / SEGMENTS as f32;
            let dir = Vec3::new(
                theta.sin() * phi.cos(),
                theta.cos(),
                theta.sin() * phi.sin(),
            );
            positions.push(center + dir * radius);
        }
    }
    let row = SEGMENTS + 1;
    let mut indices = Vec::new();
    for ring in 0..RINGS {
        for seg in 0..SEGMENTS {
            let a = ring * row + seg;
            let (b, c, d) = (a + 1, a + row + 1, a + row);
            indices.extend([a, b, c, a, c, d]);
        }
    }
    mesh("sphere", positions, indices)
}

/// The square ground plane y = 0, facing up.
pub fn ground_mesh() -> Mesh {
    let s = GROUND_HALF;
    let positions = vec![
        Vec3::new(-s, 0.0, -s),
        Vec3::new(s, 0.0, -s),
        Vec3::new(s, 0.0, s),
        Vec3::new(-s, 0.0, s),
    ];
    mesh("ground", positions, vec![0, 2, 1, 0, 3, 2])
}

/// A sphere of `radius` centred at `(0, height, 0)` over the ground plane, lit by `lights`.
pub fn sphere_over_plane(radius: f32, height: f32, lights: Vec<Light>) -> Scene {
    Scene {
        name: "sphere over plane".into(),
        meshes: vec![
            ground_mesh(),
            sphere_mesh(Vec3::new(0.0, height, 0.0), radius),
        ],
        lights,
        ..Scene::default()
    }
}

/// A light of `kind` with `source_radius`.
pub fn light(kind: LightKind, source_radius: f32) -> Light {
    Light {
        name: "test light".into(),
        kind,
        color: Vec3::ONE,
        intensity: 1.0,
        source_radius,
    }
}

/// A point light at `position` with no range.
pub fn point_light(position: Vec3, source_radius: f32) -> Light {
    light(
        LightKind::Point {
            position,
            range: None,
        },
        source_radius,
    )
}

/// The reference for `scene` with its own lights, no cache, no progress bar.
pub fn reference(scene: &Scene) -> Reference {
    Reference::with_lights(scene, scene.lights.clone())
        .expect("valid lights")
        .with_cache(Cache::disabled())
        .with_progress(false)
}

/// Points on the ground plane (normal +Y) at the given (x, z).
pub fn ground_points(xz: impl IntoIterator<Item = (f32, f32)>) -> SurfacePoints {
    SurfacePoints::from_list(xz.into_iter().map(|(x, z)| SurfacePoint {
        position: Vec3::new(x, 0.0, z),
        normal: Vec3::Y,
    }))
}

/// Whether the segment from `p` to `q` passes within `radius` of `center`.
pub fn segment_hits_sphere(p: Vec3, q: Vec3, center: Vec3, radius: f32) -> bool {
    let d = q - p;
    let t = ((center - p).dot(d) / d.length_squared()).clamp(0.0, 1.0);
    (p + d * t - center).length() < radius
}

/// Whether the ray from `p` along unit `dir` passes within `radius` of `center`.
pub fn ray_hits_sphere(p: Vec3, dir: Vec3, center: Vec3, radius: f32) -> bool {
    let t = (center - p).dot(dir).max(0.0);
    (p + dir * t - center).length() < radius
}

/// Binomial standard deviation of a fraction `p` estimated from `n`
/// independent samples: an upper bound for the stratified estimator's.
pub fn binomial_sigma(p: f64, n: u32) -> f64 {
    (p * (1.0 - p) / f64::from(n)).sqrt()
}

/// The largest angle between a point of a sphere tessellated by
/// [`sphere_mesh`] and the nearest face plane, as a factor: every face lies
/// outside the sphere of radius `radius × inscribed_factor()`.
pub fn inscribed_factor() -> f32 {
    let half_lon = std::f32::consts::PI / SEGMENTS as f32;
    let half_lat = std::f32::consts::PI / (2.0 * RINGS as f32);
    (half_lon * half_lon + half_lat * half_lat).sqrt().cos()
}
