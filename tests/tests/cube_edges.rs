//! PCSS through a point light's cube faces against the ray-traced soft
//! truth, measured by the distance to the nearest cube-face edge (issue 16):
//! a kernel that reaches past its face must not turn into false umbrae
//! there.

use glam::Vec3;
use penumbra_passes::scene::Scene;
use penumbra_passes::shadow::{ShadowFilter, ShadowSettings};
use penumbra_passes::{CaptureTarget, FrameCapture, RenderSettings, Renderer};
use penumbra_reference::{Reference, Request, SoftShadowParams};
use penumbra_tests::scenes::first_point_light;
use penumbra_tests::{assert_no_validation_messages, validated_gpu};

const SIZE: u32 = 256;

/// Per pixel, the distance in texels of the light's own cube-face map from
/// the point's direction to the nearest edge of the region its face owns
/// (where its major axis changes). `None` for background and for points the
/// light cannot reach.
fn face_edge_distance(
    frame: &FrameCapture,
    renderer: &Renderer,
    light: usize,
    position: Vec3,
) -> Vec<Option<f32>> {
    const AXES: [Vec3; 6] = [
        Vec3::X,
        Vec3::NEG_X,
        Vec3::Y,
        Vec3::NEG_Y,
        Vec3::Z,
        Vec3::NEG_Z,
    ];
    const NAMES: [&str; 6] = ["+x", "-x", "+y", "-y", "+z", "-z"];
    // Texels per tangent unit of each face, from its own view: a point one
    // unit along the axis and one across projects to ndc 1/tan(half fov),
    // and the inner tile spans ndc -1..1 over its side.
    let stats = renderer.shadow_stats();
    let texels_per_tangent: Vec<Option<f32>> = (0..6)
        .map(|f| {
            let name = format!("shadow.light{light}.face{}", NAMES[f]);
            let tile = stats.tiles.iter().find(|t| t.name == name)?;
            let view_proj = glam::Mat4::from_cols_array(&tile.view_proj);
            let across = AXES[(f / 2 * 2 + 2) % 6];
            let clip = view_proj * (position + AXES[f] + across).extend(1.0);
            let ndc = (clip.truncate() / clip.w).truncate().abs().max_element();
            // Inner side: the tile less one guard texel on each side.
            let inner = tile.size as f32 - 2.0;
            Some(ndc * 0.5 * inner)
        })
        .collect();
    (0..frame.width * frame.height)
        .map(|i| {
            let p = frame.world_position(i % frame.width, i / frame.width)?;
            let d = p - position;
            let a = d.abs();
            let face = penumbra_passes::shadow::views::cube_face_for_direction(d);
            let major = a.max_element();
            if major <= 0.0 {
                return None;
            }
            let minor = (a.x + a.y + a.z - major - a.min_element()) / major;
            let per_tangent = texels_per_tangent[face]?;
            Some((1.0 - minor) * per_tangent)
        })
        .collect()
}

/// Error of one band of pixels.
#[derive(Debug, Default, Clone, Copy)]
struct Band {
    pixels: usize,
    abs_sum: f64,
    wrong: usize,
    false_umbra: usize,
    /// Penumbra pixels (visibility strictly between 0.1 and 0.9), rendered
    /// and exact.
    rendered_penumbra: usize,
    exact_penumbra: usize,
}

impl Band {
    fn add(&mut self, rendered: f32, exact: f32) {
        self.pixels += 1;
        self.abs_sum += f64::from((rendered - exact).abs());
        self.wrong += usize::from((rendered - exact).abs() > 0.5);
        // Full shadow where at least half the light is seen.
        self.false_umbra += usize::from(rendered < 0.05 && exact > 0.5);
        let penumbra = |v: f32| v > 0.1 && v < 0.9;
        self.rendered_penumbra += usize::from(penumbra(rendered));
        self.exact_penumbra += usize::from(penumbra(exact));
    }

    fn mae(&self) -> f64 {
        self.abs_sum / self.pixels.max(1) as f64
    }
}

/// PCSS (plain and adaptive) on `room`'s bulb, camera 0, against the soft
/// reference, by the distance to the nearest cube-face edge.
///
/// The whole view's MAE is reported, not held to the 0.01: what
/// remains away from face edges is PCSS's penumbra width (its own defect in
/// issue 16), not the cube faces'.
#[test]
fn pcss_near_cube_face_edges_matches_reference() {
    let gpu = validated_gpu();
    let scene = Scene::builtin("room").unwrap();
    let (light, position) = first_point_light(&scene).expect("room has a point light");
    let mut renderer = Renderer::new(&gpu, &scene).unwrap();
    let reference = Reference::new(&scene).unwrap();
    for adaptive in [false, true] {
        let filter = ShadowFilter::Pcss {
            blocker_taps: 16,
            filter_taps: 16,
            adaptive,
        };
        check_view(
            &gpu,
            &mut renderer,
            &scene,
            &reference,
            light,
            position,
            filter,
        );
    }
}

/// Renders `filter` on `scene`'s camera 0 and checks light `light` (a point
/// light at `position`) against `reference` band by band.
fn check_view(
    gpu: &penumbra_device::Gpu,
    renderer: &mut Renderer,
    scene: &Scene,
    reference: &Reference,
    light: usize,
    position: Vec3,
    filter: ShadowFilter,
) {
    let settings = RenderSettings {
        width: SIZE,
        height: SIZE,
        shadows: ShadowSettings::with_filter(filter),
        ..RenderSettings::default()
    };
    let frame = renderer
        .capture_frame(
            &scene.cameras[0],
            &settings,
            &[
                CaptureTarget::Depth,
                CaptureTarget::Normal,
                CaptureTarget::ShadowMask,
            ],
        )
        .unwrap();
    assert_no_validation_messages(gpu);
    let edge = face_edge_distance(&frame, renderer, light, position);
    let maps = reference
        .evaluate(
            &frame,
            &Request::default().with_soft(SoftShadowParams {
                samples_per_axis: 12,
            }),
        )
        .unwrap();
    let exact = &maps.soft.as_ref().unwrap()[light];
    let rendered = &frame.shadow_visibility.as_ref().unwrap()[light];
    let receives = &maps.receives[light];
    let (mut near2, mut near8, mut rest, mut all) = Default::default();
    for i in 0..rendered.len() {
        let Some(d) = edge[i] else { continue };
        if !(maps.foreground[i] && receives[i]) {
            continue;
        }
        let band: &mut Band = if d < 2.0 {
            &mut near2
        } else if d < 8.0 {
            &mut near8
        } else {
            &mut rest
        };
        band.add(rendered[i], exact[i]);
        Band::add(&mut all, rendered[i], exact[i]);
    }
    let label = filter.label();
    let report = |name: &str, b: &Band| {
        eprintln!(
            "{label}: {name:>10}: {:6} px, MAE {:.4}, wrong by > 0.5: {:5} ({:.2}%), \
             false umbra {}, penumbra px {} (exact {})",
            b.pixels,
            b.mae(),
            b.wrong,
            100.0 * b.wrong as f64 / b.pixels.max(1) as f64,
            b.false_umbra,
            b.rendered_penumbra,
            b.exact_penumbra
        );
    };
    report("< 2 texels", &near2);
    report("2..8", &near8);
    report(">= 8", &rest);
    report("all", &all);
    assert!(
        near2.pixels > 200 && near8.pixels > 1000,
        "{label}: too few pixels near face edges to judge: {near2:?} {near8:?}"
    );
    // A kernel clamped away from a face edge compares the receiver's plane
    // with other surfaces and finds false blockers: full umbrae where the
    // truth is mostly lit. None may be left anywhere.
    for (name, band) in [("< 2", &near2), ("2..8", &near8), (">= 8", &rest)] {
        assert_eq!(
            band.false_umbra, 0,
            "{label}: {name} texels from a face edge: {} false umbra pixels",
            band.false_umbra
        );
    }
    // Near the edges PCSS must be as good as away from them: what is left
    // there is PCSS's own error (its penumbra width), not the faces'.
    for (name, band) in [("< 2", &near2), ("2..8", &near8)] {
        assert!(
            band.mae() <= rest.mae() + 0.01,
            "{label}: {name} texels from a face edge: MAE {:.4} against {:.4} away from edges",
            band.mae(),
            rest.mae()
        );
    }
    assert!(
        all.wrong as f64 <= 0.015 * all.pixels as f64,
        "{label}: {} of {} pixels wrong by more than 0.5",
        all.wrong,
        all.pixels
    );
}
