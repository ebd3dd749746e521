//! Shared helpers for the workspace-level integration tests in `tests/tests/`.

use penumbra_device::{DeviceOptions, Gpu};

/// A device with validation and synchronization validation required.
pub fn validated_gpu() -> Gpu {
    match Gpu::new(&DeviceOptions::validated()) {
        Ok(gpu) => gpu,
        Err(e) => panic!("cannot create a validated Vulkan device: {e}"),
    }
}

/// Fails the test if the validation layer reported any warning or error.
pub fn assert_no_validation_messages(gpu: &Gpu) {
    let messages = gpu.validation_log().messages();
    assert!(
        messages.is_empty(),
        "{} validation message(s):\n{}",
        messages.len(),
        messages
            .iter()
            .map(|m| format!("[{:?}] {}: {}", m.severity, m.id_name, m.text))
            .collect::<Vec<_>>()
            .join("\n")
    );
}

/// Depth, normals and ambient visibility of one `size`² frame of `camera`
/// with AO settings `ao` (and the defaults otherwise).
pub fn capture_ao(
    renderer: &mut penumbra_passes::Renderer,
    camera: &penumbra_passes::scene::Camera,
    ao: &penumbra_passes::settings::AoSettings,
    size: u32,
) -> penumbra_passes::FrameCapture {
    use penumbra_passes::CaptureTarget;
    let settings = penumbra_passes::RenderSettings {
        width: size,
        height: size,
        ao: ao.clone(),
        ..penumbra_passes::RenderSettings::default()
    };
    renderer
        .capture_frame(
            camera,
            &settings,
            &[
                CaptureTarget::Depth,
                CaptureTarget::Normal,
                CaptureTarget::AmbientVisibility,
            ],
        )
        .unwrap_or_else(|e| panic!("capturing the ambient visibility: {e}"))
}

/// Recording stability sweeps for the benchmark report.
pub mod sweeps {
    pub use penumbra_reference::Sweep;
    use std::path::PathBuf;

    /// Where sweeps are written: `$PENUMBRA_SWEEP_DIR`, else `target/sweeps`
    /// of the workspace (`penumbra bench --sweeps target/sweeps` draws them).
    pub fn dir() -> PathBuf {
        std::env::var_os("PENUMBRA_SWEEP_DIR")
            .filter(|d| !d.is_empty())
            .map(PathBuf::from)
            .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/sweeps"))
    }

    /// Writes `sweep` to [`dir`]. A sweep that cannot be written is
    /// reported, not fatal: the test's assertions are what pass or fail.
    pub fn record(sweep: &Sweep) {
        match sweep.write(&dir()) {
            Ok(path) => eprintln!("sweep `{}` written to {}", sweep.name, path.display()),
            Err(e) => eprintln!("warning: sweep `{}` not written: {e}", sweep.name),
        }
    }
}

pub mod accuracy;
pub mod contact;
pub mod golden;

/// Tiny scenes built in code, for tests that need exact geometry.
pub mod scenes {
    use glam::{Vec3, Vec4};
    use penumbra_passes::scene::{
        Aabb, AlphaMode, Camera, Light, LightKind, Material, Mesh, Scene,
    };

    /// The index and position of `scene`'s first point light.
    pub fn first_point_light(scene: &Scene) -> Option<(usize, Vec3)> {
        scene
            .lights
            .iter()
            .enumerate()
            .find_map(|(i, l)| match l.kind {
                LightKind::Point { position, .. } => Some((i, position)),
                _ => None,
            })
    }

    /// An axis-aligned box with outward normals (24 vertices, 12 triangles).
    pub fn cuboid(name: &str, center: Vec3, half: Vec3, material: usize) -> Mesh {
        let mut positions = Vec::new();
        let mut normals = Vec::new();
        let mut indices = Vec::new();
        for axis in 0..3 {
            for sign in [1.0f32, -1.0] {
                let mut n = Vec3::ZERO;
                n[axis] = sign;
                let u = Vec3::from_array(std::array::from_fn(|i| {
                    if i == (axis + 1) % 3 {
                        1.0
                    } else {
                        0.0
                    }
                }));
                let v = n.cross(u);
                let base = positions.len() as u32;
                for (a, b) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                    positions.push(center + (n + u * a + v * b) * half);
                    normals.push(n);
                }
                indices.extend_from_slice(&[base, base + 1, base + 2, base, base + 2, base + 3]);
            }
        }
        let bounds = Aabb::from_points(positions.iter());
        Mesh {
            name: name.into(),
            positions,
            normals,
            uvs: None,
            colors: None,
            indices,
            material,
            bounds,
        }
    }

    /// A square ground plane at y = 0 of side `size`, facing +Y.
    pub fn ground(size: f32, material: usize) -> Mesh {
        let h = size * 0.5;
        let positions = vec![
            Vec3::new(-h, 0.0, -h),
            Vec3::new(-h, 0.0, h),
            Vec3::new(h, 0.0, h),
            Vec3::new(h, 0.0, -h),
        ];
        let bounds = Aabb::from_points(positions.iter());
        Mesh {
            name: "ground".into(),
            normals: vec![Vec3::Y; 4],
            positions,
            uvs: None,
            colors: None,
            indices: vec![0, 1, 2, 0, 2, 3],
            material,
            bounds,
        }
    }

    /// Two materials: 0 light grey, 1 red.
    pub fn materials() -> Vec<Material> {
        vec![
            Material {
                name: "grey".into(),
                base_color: Vec4::new(0.8, 0.8, 0.8, 1.0),
                base_color_texture: None,
                alpha: AlphaMode::Opaque,
                double_sided: false,
            },
            Material {
                name: "red".into(),
                base_color: Vec4::new(0.8, 0.2, 0.1, 1.0),
                base_color_texture: None,
                alpha: AlphaMode::Opaque,
                double_sided: false,
            },
        ]
    }

    /// A sun travelling along `direction`.
    pub fn sun(direction: Vec3) -> Light {
        Light {
            name: "sun".into(),
            kind: LightKind::Directional {
                direction: direction.normalize(),
            },
            color: Vec3::ONE,
            intensity: 3.0,
            source_radius: 0.0,
        }
    }

    /// A sun at `elevation` degrees above the horizon and `azimuth` degrees around +Y.
    pub fn sun_at(elevation: f32, azimuth: f32) -> Light {
        let (e, a) = (elevation.to_radians(), azimuth.to_radians());
        sun(-Vec3::new(e.cos() * a.cos(), e.sin(), e.cos() * a.sin()))
    }

    /// A scene of `meshes` and `lights` seen by `camera`.
    pub fn scene(meshes: Vec<Mesh>, lights: Vec<Light>, camera: Camera) -> Scene {
        Scene {
            name: "test".into(),
            meshes,
            materials: materials(),
            lights,
            cameras: vec![camera],
            warnings: vec![],
        }
    }

    /// Pixel coordinates of a world point for a capture's camera, if on screen.
    pub fn to_pixel(view_proj: glam::Mat4, p: Vec3, width: u32, height: u32) -> Option<(u32, u32)> {
        let clip = view_proj * p.extend(1.0);
        if clip.w <= 0.0 {
            return None;
        }
        let ndc = clip.truncate() / clip.w;
        let x = (ndc.x * 0.5 + 0.5) * width as f32;
        let y = (ndc.y * 0.5 + 0.5) * height as f32;
        (x >= 0.0 && y >= 0.0 && x < width as f32 && y < height as f32)
            .then_some((x as u32, y as u32))
    }
}

/// Comparisons with the ray-traced ground truth.
pub mod reference {
    use crate::{assert_no_validation_messages, validated_gpu};
    use penumbra_passes::scene::Scene;
    use penumbra_passes::{CaptureTarget, RenderSettings, Renderer};
    use penumbra_reference::{Reference, Request};

    impl Comparison {
        /// Fraction of scored pixels that differ.
        pub fn error(&self) -> f32 {
            self.mismatched.len() as f32 / self.scored.len().max(1) as f32
        }
    }

    /// Rendered against traced hard shadows.
    pub struct Comparison {
        /// Scored pixels whose rendered and exact visibility disagree.
        pub mismatched: Vec<usize>,
        /// Pixels scored.
        pub scored: Vec<usize>,
        /// Scored pixels the reference puts in shadow.
        pub exact_shadowed: usize,
    }

    /// Renders `scene` with hard shadows and compares light `light` with the
    /// reference at every lit-side pixel away from the exact shadow's edges.
    pub fn compare_hard_shadows(
        scene: &Scene,
        light: usize,
        size: u32,
        settings: &RenderSettings,
        warmup: usize,
    ) -> (Comparison, penumbra_passes::FrameCapture) {
        let gpu = validated_gpu();
        let mut renderer = Renderer::new(&gpu, scene).unwrap();
        // Frames whose results later frames use (e.g. the depth range of
        // depth-range fitting) before the compared one.
        for _ in 0..warmup {
            renderer.render(&scene.cameras[0], settings, &[]).unwrap();
        }
        let frame = renderer
            .capture_frame(
                &scene.cameras[0],
                settings,
                &[
                    CaptureTarget::Depth,
                    CaptureTarget::Normal,
                    CaptureTarget::ShadowMask,
                ],
            )
            .unwrap();
        assert_no_validation_messages(&gpu);
        let reference = Reference::new(scene).unwrap();
        let maps = reference.evaluate(&frame, &Request::hard()).unwrap();
        let exact = &maps.hard.as_ref().unwrap()[light];
        let rendered = &frame.shadow_visibility.as_ref().unwrap()[light];
        let receives = &maps.receives[light];
        let at = |x: i64, y: i64| -> Option<bool> {
            if x < 0 || y < 0 || x >= size as i64 || y >= size as i64 {
                return None;
            }
            let i = (y as u32 * size + x as u32) as usize;
            (maps.foreground[i] && receives[i]).then(|| exact[i] > 0.5)
        };
        let (mut mismatched, mut scored, mut exact_shadowed) = (Vec::new(), Vec::new(), 0);
        for y in 0..size as i64 {
            for x in 0..size as i64 {
                let Some(lit) = at(x, y) else { continue };
                let near_edge = (-2..=2)
                    .any(|dy| (-2..=2).any(|dx| at(x + dx, y + dy).is_some_and(|v| v != lit)));
                if near_edge {
                    continue;
                }
                let i = (y as u32 * size + x as u32) as usize;
                scored.push(i);
                exact_shadowed += usize::from(!lit);
                if (rendered[i] > 0.5) != lit {
                    mismatched.push(i);
                }
            }
        }
        (
            Comparison {
                mismatched,
                scored,
                exact_shadowed,
            },
            frame,
        )
    }
}

/// Largest difference of any channel between two frames' display images
/// (RGBA8), and how many pixels differ at all.
pub fn display_difference(
    a: &penumbra_passes::FrameCapture,
    b: &penumbra_passes::FrameCapture,
) -> (u8, usize) {
    let (a, b) = (a.display.as_ref().unwrap(), b.display.as_ref().unwrap());
    let mut largest = 0;
    let mut pixels = 0;
    for (pa, pb) in a.chunks_exact(4).zip(b.chunks_exact(4)) {
        let d = pa
            .iter()
            .zip(pb)
            .map(|(x, y)| x.abs_diff(*y))
            .max()
            .unwrap();
        largest = largest.max(d);
        pixels += usize::from(d > 0);
    }
    (largest, pixels)
}
