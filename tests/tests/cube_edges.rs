//! PCSS through a point light's cube faces against the ray-traced soft
//! truth, measured by the distance to the nearest cube-face edge (issue 16):
//! a kernel that reaches past its face must not turn into false umbrae
//! there.

use glam::Vec3;
use penumbra_passes::ao::AoSettings;
use penumbra_passes::scene::Scene;
use penumbra_passes::shadow::ShadowFilter;
use penumbra_passes::Renderer;
use penumbra_reference::{Reference, Request, SoftShadowParams};
use penumbra_tests::accuracy::{capture, face_edge_distance, view_settings, SHADOW_TARGETS};
use penumbra_tests::scenes::first_point_light;
use penumbra_tests::validated_gpu;

const SIZE: u32 = 256;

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
    /// `beside_shadow`: a neighbouring pixel is more than half shadowed in
    /// the truth, so this one's answer depends on where the edge falls
    /// within it.
    fn add(&mut self, rendered: f32, exact: f32, beside_shadow: bool) {
        self.pixels += 1;
        self.abs_sum += f64::from((rendered - exact).abs());
        self.wrong += usize::from((rendered - exact).abs() > 0.5);
        // Full shadow where at least half the light is seen, away from the
        // true shadow's edge (a sharp but right edge is no false umbra).
        self.false_umbra += usize::from(rendered < 0.05 && exact > 0.5 && !beside_shadow);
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
    let settings = view_settings((SIZE, SIZE), filter, AoSettings::default());
    let frame = capture(gpu, renderer, scene, 0, &settings, &SHADOW_TARGETS);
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
        let (x, y) = ((i as u32 % SIZE) as i64, (i as u32 / SIZE) as i64);
        let beside_shadow = (-1..=1).any(|dy| {
            (-1..=1).any(|dx| {
                let (nx, ny) = (x + dx, y + dy);
                (0..SIZE as i64).contains(&nx)
                    && (0..SIZE as i64).contains(&ny)
                    && exact[(ny * SIZE as i64 + nx) as usize] < 0.5
            })
        });
        band.add(rendered[i], exact[i], beside_shadow);
        Band::add(&mut all, rendered[i], exact[i], beside_shadow);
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
