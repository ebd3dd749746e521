//! Vertex colours (glTF `COLOR_0`, issue 17) multiply the material's base
//! colour in the G-buffer: a grey ground whose vertices are pure green
//! shows green, and the same ground without colours stays grey.

use glam::{Vec3, Vec4};
use penumbra_passes::scene::Camera;
use penumbra_passes::{CaptureTarget, RenderSettings, Renderer};
use penumbra_tests::scenes::{ground, scene, sun_at};
use penumbra_tests::{assert_no_validation_messages, validated_gpu};

/// Mean of each RGB channel over the display.
fn mean_rgb(rgba: &[u8]) -> [f32; 3] {
    let mut sum = [0.0f32; 3];
    for p in rgba.chunks_exact(4) {
        for c in 0..3 {
            sum[c] += f32::from(p[c]);
        }
    }
    sum.map(|s| s / (rgba.len() / 4) as f32)
}

#[test]
fn vertex_colours_tint_the_surface() {
    let gpu = validated_gpu();
    let camera = Camera::looking_at("down", Vec3::new(0.0, 4.0, 0.01), Vec3::ZERO, 0.6);
    let render = |colors: Option<Vec<Vec4>>| {
        let mut plane = ground(40.0, 0);
        plane.colors = colors;
        let s = scene(vec![plane], vec![sun_at(60.0, 0.0)], camera.clone());
        let mut renderer = Renderer::new(&gpu, &s).unwrap();
        let settings = RenderSettings {
            width: 64,
            height: 48,
            ..RenderSettings::default()
        };
        let frame = renderer
            .capture_frame(&camera, &settings, &[CaptureTarget::Display])
            .unwrap();
        mean_rgb(frame.display.as_ref().unwrap())
    };
    let plain = render(None);
    let green = render(Some(vec![Vec4::new(0.0, 1.0, 0.0, 1.0); 4]));
    assert_no_validation_messages(&gpu);
    // Grey stays neutral (the sky tints it slightly blue at most).
    assert!((plain[0] - plain[1]).abs() < 12.0, "{plain:?}");
    assert!(
        green[1] > 3.0 * green[0] && green[1] > 3.0 * green[2],
        "{green:?}"
    );
    assert!((green[1] - plain[1]).abs() < 12.0, "{green:?} vs {plain:?}");
}
