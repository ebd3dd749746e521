//! Alpha-tested casters: rays pass through a masked material where its
//! alpha is below the cutoff, and only there.

mod common;

use std::sync::Arc;

use common::{ground_mesh, ground_points, light, reference};
use glam::{Vec2, Vec3, Vec4};
use penumbra_passes::scene::{Aabb, AlphaMode, LightKind, Material, Mesh, Scene, Texture};
use penumbra_reference::Tracer;

/// Height of the masked card above the ground.
const CARD_HEIGHT: f32 = 2.0;

/// An 8×1 texture whose left half has alpha 0 and right half alpha 255.
fn half_transparent_texture() -> Arc<Texture> {
    let rgba8 = (0..8)
        .flat_map(|i| [40, 120, 30, if i < 4 { 0 } else { 255 }])
        .collect();
    Arc::new(Texture {
        name: "half".into(),
        width: 8,
        height: 1,
        rgba8,
    })
}

fn material(name: &str, alpha: AlphaMode, texture: Option<Arc<Texture>>) -> Material {
    Material {
        name: name.into(),
        base_color: Vec4::ONE,
        base_color_texture: texture,
        alpha,
        double_sided: true,
    }
}

/// A horizontal card x, z in -1..1 at `CARD_HEIGHT`, u = (x + 1) / 2, with material 1.
fn card(colors: Option<Vec<Vec4>>) -> Mesh {
    let positions: Vec<Vec3> = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
        .iter()
        .map(|&(x, z)| Vec3::new(x, CARD_HEIGHT, z))
        .collect();
    let uvs = positions
        .iter()
        .map(|p| Vec2::new((p.x + 1.0) * 0.5, (p.z + 1.0) * 0.5))
        .collect();
    Mesh {
        name: "card".into(),
        normals: vec![Vec3::Y; 4],
        bounds: Aabb::from_points(&positions),
        positions,
        uvs: Some(uvs),
        colors,
        indices: vec![0, 2, 1, 0, 3, 2],
        material: 1,
    }
}

/// The ground (opaque, material 0) under the card, lit straight from above.
fn scene(card_material: Material, colors: Option<Vec<Vec4>>) -> Scene {
    Scene {
        name: "masked card".into(),
        meshes: vec![ground_mesh(), card(colors)],
        materials: vec![material("ground", AlphaMode::Opaque, None), card_material],
        lights: vec![light(
            LightKind::Directional {
                direction: Vec3::NEG_Y,
            },
            0.0,
        )],
        ..Scene::default()
    }
}

/// x positions under the card's transparent half, its solid half, and outside it.
const CLEAR_XS: [f32; 4] = [-0.8, -0.6, -0.4, -0.2];
const SOLID_XS: [f32; 4] = [0.2, 0.4, 0.6, 0.8];
const OUTSIDE_XS: [f32; 2] = [-1.5, 1.5];

fn lit(scene: &Scene, xs: &[f32]) -> Vec<f32> {
    let points = ground_points(xs.iter().flat_map(|&x| [(x, -0.5), (x, 0.0), (x, 0.7)]));
    reference(scene).hard_visibility(&points).unwrap().remove(0)
}

#[test]
fn masked_card_shadows_only_where_its_texture_is_opaque() {
    let texture = half_transparent_texture();
    let masked = scene(
        material(
            "leaf",
            AlphaMode::Mask { cutoff: 0.5 },
            Some(texture.clone()),
        ),
        None,
    );
    assert_eq!(Tracer::new(&masked).masked_triangle_count(), 2);
    assert!(lit(&masked, &CLEAR_XS).iter().all(|&v| v == 1.0));
    assert!(lit(&masked, &SOLID_XS).iter().all(|&v| v == 0.0));
    assert!(lit(&masked, &OUTSIDE_XS).iter().all(|&v| v == 1.0));

    // The same card opaque shadows everywhere under it.
    let opaque = scene(material("leaf", AlphaMode::Opaque, Some(texture)), None);
    assert_eq!(Tracer::new(&opaque).masked_triangle_count(), 0);
    assert!(lit(&opaque, &CLEAR_XS).iter().all(|&v| v == 0.0));
    assert!(lit(&opaque, &SOLID_XS).iter().all(|&v| v == 0.0));
}

#[test]
fn rays_pass_cut_out_points_to_what_lies_behind() {
    let masked = scene(
        material(
            "leaf",
            AlphaMode::Mask { cutoff: 0.5 },
            Some(half_transparent_texture()),
        ),
        None,
    );
    let tracer = Tracer::new(&masked);
    let down = Vec3::NEG_Y;
    // Through the clear half: the ground, 3 m below.
    let t = tracer
        .closest_hit(Vec3::new(-0.5, 3.0, 0.1), down, f32::INFINITY)
        .unwrap();
    assert!((t - 3.0).abs() < 1e-5, "{t}");
    // On the solid half: the card, 1 m below.
    let t = tracer
        .closest_hit(Vec3::new(0.5, 3.0, 0.1), down, f32::INFINITY)
        .unwrap();
    assert!((t - 1.0).abs() < 1e-5, "{t}");
    // From below, too: alpha testing does not depend on the side.
    assert!(!tracer.occluded(Vec3::new(-0.5, 1.0, 0.1), Vec3::Y, 10.0));
    assert!(tracer.occluded(Vec3::new(0.5, 1.0, 0.1), Vec3::Y, 10.0));
}

#[test]
fn factor_and_vertex_colour_alphas_multiply_in() {
    // No texture: the vertex colour alpha falls from 1 at x = -1 to 0 at x = 1.
    let colors = Some(
        [1.0, 0.0, 0.0, 1.0]
            .map(|a| Vec4::new(1.0, 1.0, 1.0, a))
            .to_vec(),
    );
    let ramp = scene(
        material("ramp", AlphaMode::Mask { cutoff: 0.5 }, None),
        colors.clone(),
    );
    assert!(lit(&ramp, &CLEAR_XS).iter().all(|&v| v == 0.0));
    assert!(lit(&ramp, &SOLID_XS).iter().all(|&v| v == 1.0));
    // Halving the factor moves the edge to where the colour alpha is 1:
    // everything is cut out but the very edge.
    let mut faded = material("ramp", AlphaMode::Mask { cutoff: 0.5 }, None);
    faded.base_color.w = 0.5;
    let faded = scene(faded, colors.clone());
    assert!(lit(&faded, &[-0.6, -0.2, 0.2, 0.6])
        .iter()
        .all(|&v| v == 1.0));
    // Cutoff 0 keeps everything.
    let kept = scene(
        material("ramp", AlphaMode::Mask { cutoff: 0.0 }, None),
        colors,
    );
    assert!(lit(&kept, &SOLID_XS).iter().all(|&v| v == 0.0));
}

#[test]
fn keys_follow_the_alpha_data() {
    let texture = half_transparent_texture();
    let masked = |cutoff: f32, texture: Arc<Texture>| {
        scene(
            material("leaf", AlphaMode::Mask { cutoff }, Some(texture)),
            None,
        )
    };
    let key = |s: &Scene| Tracer::new(s).key();
    let base = key(&masked(0.5, texture.clone()));
    assert_eq!(base, key(&masked(0.5, texture.clone())));
    assert_ne!(base, key(&masked(0.4, texture.clone())));
    let mut flipped = (*texture).clone();
    flipped.rgba8[3] = 255;
    assert_ne!(base, key(&masked(0.5, Arc::new(flipped))));
    // The colour channels do not decide anything: the key stays.
    let mut recoloured = (*texture).clone();
    recoloured.rgba8[0] = 7;
    assert_eq!(base, key(&masked(0.5, Arc::new(recoloured))));

    // An opaque scene keeps the key of its triangles alone, as before alpha
    // testing existed, and so does a masked material that is solid everywhere.
    let opaque = scene(material("leaf", AlphaMode::Opaque, None), None);
    let triangles: Vec<[Vec3; 3]> = opaque
        .meshes
        .iter()
        .flat_map(|m| {
            m.indices
                .chunks_exact(3)
                .map(|t| [0, 1, 2].map(|k| m.positions[t[k] as usize]))
        })
        .collect();
    let plain = Tracer::from_triangles(triangles).key();
    assert_eq!(key(&opaque), plain);
    let solid = Arc::new(Texture {
        name: "solid".into(),
        width: 1,
        height: 1,
        rgba8: vec![1, 2, 3, 200],
    });
    let always_solid = masked(0.5, solid);
    assert_eq!(Tracer::new(&always_solid).masked_triangle_count(), 0);
    assert_eq!(key(&always_solid), plain);
    assert_ne!(base, plain);
}

/// The built-in `foliage` scene: the leaf cards' shadow on the ground has
/// holes where the leaf texture is clear, and fills in when the leaves are
/// made opaque.
#[test]
fn foliage_shadows_are_leaf_shaped() {
    let scene = Scene::builtin("foliage").unwrap();
    let sun = scene
        .lights
        .iter()
        .find_map(|l| match l.kind {
            LightKind::Directional { direction } => Some(direction),
            _ => None,
        })
        .unwrap();
    let mut opaque = scene.clone();
    for m in &mut opaque.materials {
        m.alpha = AlphaMode::Opaque;
    }
    let (masked, opaque) = (Tracer::new(&scene), Tracer::new(&opaque));
    assert!(masked.masked_triangle_count() > 0);
    assert_eq!(opaque.masked_triangle_count(), 0);
    // A 4 m square of ground around the first sapling's crown's shadow.
    let crown = scene
        .meshes
        .iter()
        .find(|m| m.name.starts_with("sapling 0/") && m.uvs.is_some())
        .unwrap()
        .bounds
        .center();
    let centre = crown - sun * (crown.y / -sun.y);
    let shadowed = |tracer: &Tracer| {
        let mut count = 0;
        for i in 0..40 {
            for j in 0..40 {
                let p = centre + Vec3::new(i as f32 * 0.1 - 2.0, 0.0, j as f32 * 0.1 - 2.0);
                let p = Vec3::new(p.x, 0.0, p.z);
                if tracer.segment_occluded_from_surface(p, Vec3::Y, p - sun * 100.0) {
                    count += 1;
                }
            }
        }
        count
    };
    let (through_leaves, solid) = (shadowed(&masked), shadowed(&opaque));
    assert!(
        through_leaves > 100 && through_leaves * 10 < solid * 8,
        "{through_leaves} points shadowed through the leaves, {solid} with opaque cards"
    );
}
