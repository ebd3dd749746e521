//! `penumbra bench --images DIR`: the truth, exported, so that anyone can
//! check the reference and the renderer against another exact renderer
//! pixel by pixel.
//!
//! Per scene and camera, a folder `DIR/<scene>-camera<index>/` holds:
//! - `view.json`: the scene, the camera (pose, projection and the matrices
//!   the renderer used), the size, every light as evaluated (source radius
//!   scaled), its truth, and the file of every map below;
//! - `foreground.png`: 65535 where a surface is (the reference's points);
//! - shadows, per light `i`: `light<i>-scored.png` (65535 where the pixel
//!   receives the light and is scored), `light<i>-reference-hard.png`,
//!   `light<i>-reference-soft.png` (when computed) and
//!   `light<i>-<variant>.png`, the captured shadow mask;
//! - AO: `ambient-reference.png` and `ambient-<variant>.png`.
//!
//! Every map is a 16-bit grey PNG, rows top to bottom, value
//! `round(v × 65535)` for `v` in 0..1; pixels without a value (background)
//! are 0, so read them through the masks. A pixel's value is at the surface
//! point the rasterizer produced at its centre, which is where the reference
//! traced: an external renderer tracing through pixel centres should agree
//! away from silhouettes.

use super::measure::ScoredReference;
use super::variants::{Family, Variant};
use super::BenchArgs;
use anyhow::{bail, Context, Result};
use penumbra_passes::scene::{Camera, Light, LightKind, Projection};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// The largest value of a 16-bit channel: visibility 1.
pub const ONE: f32 = 65535.0;

/// `v` (0..1; NaN for no value) as a 16-bit grey level.
pub fn quantize(v: f32) -> u16 {
    if v.is_nan() {
        0
    } else {
        (v.clamp(0.0, 1.0) * ONE).round() as u16
    }
}

/// Writes `values` (row-major, rows top to bottom) as a 16-bit grey PNG.
pub fn write_map(path: &Path, width: u32, height: u32, values: &[f32]) -> Result<()> {
    if values.len() != (width as usize) * (height as usize) {
        bail!(
            "{}: {} values for a {width}×{height} image",
            path.display(),
            values.len()
        );
    }
    let levels: Vec<u16> = values.iter().map(|&v| quantize(v)).collect();
    let image = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(width, height, levels)
        .context("building a 16-bit image")?;
    image
        .save(path)
        .with_context(|| format!("writing {}", path.display()))
}

fn write_mask(path: &Path, width: u32, height: u32, mask: &[bool]) -> Result<()> {
    let values: Vec<f32> = mask.iter().map(|&m| if m { 1.0 } else { 0.0 }).collect();
    write_map(path, width, height, &values)
}

/// A label as a file-name part: letters, digits, `-`, `_` and `.` kept.
fn stem(label: &str) -> String {
    label
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
                c
            } else {
                '_'
            }
        })
        .collect()
}

fn vec3(v: glam::Vec3) -> Value {
    json!([v.x, v.y, v.z])
}

fn camera_json(index: usize, camera: &Camera, framed: bool, size: (u32, u32)) -> Value {
    let aspect = size.0 as f32 / size.1 as f32;
    let projection = match camera.projection {
        Projection::Perspective {
            yfov, znear, zfar, ..
        } => json!({
            "type": "perspective",
            "yfov": yfov,
            "aspect": aspect,
            "znear": znear,
            "zfar": zfar,
        }),
        Projection::Orthographic {
            ymag, znear, zfar, ..
        } => json!({
            "type": "orthographic",
            // The image's aspect decides the width, as in the renderer.
            "xmag": ymag * aspect,
            "ymag": ymag,
            "znear": znear,
            "zfar": zfar,
        }),
    };
    json!({
        "index": index,
        "name": camera.name,
        "framed_automatically": framed,
        "position": vec3(camera.position),
        "rotation_xyzw": camera.rotation.to_array(),
        "forward": vec3(camera.forward()),
        "projection": projection,
        "view_matrix_column_major": camera.view_matrix().to_cols_array(),
        "projection_matrix_column_major": camera.projection_matrix(aspect).to_cols_array(),
        "convention": "glTF camera: looks along local -Z, +Y up; the projection is Vulkan's \
                       (depth 0..1, clip-space Y down)",
    })
}

fn light_json(index: usize, light: &Light) -> Value {
    let mut v = json!({
        "index": index,
        "name": light.name,
        "color": vec3(light.color),
        "intensity": light.intensity,
        "source_radius": light.source_radius,
    });
    let kind = match light.kind {
        LightKind::Directional { direction } => json!({
            "type": "directional",
            "direction": vec3(direction),
            "source_radius_unit": "radians (angular radius of the cone of directions)",
        }),
        LightKind::Point { position, range } => json!({
            "type": "point",
            "position": vec3(position),
            "range": range,
            "source_radius_unit": "meters (radius of the disk facing the point)",
        }),
        LightKind::Spot {
            position,
            direction,
            range,
            inner_cone,
            outer_cone,
        } => json!({
            "type": "spot",
            "position": vec3(position),
            "direction": vec3(direction),
            "range": range,
            "inner_cone": inner_cone,
            "outer_cone": outer_cone,
            "source_radius_unit": "meters (radius of the disk facing the point)",
        }),
    };
    if let (Some(v), Value::Object(k)) = (v.as_object_mut(), kind) {
        v.extend(k);
    }
    v
}

/// The images of one scene and camera, written as the bench measures.
pub struct Export {
    dir: PathBuf,
    size: (u32, u32),
    view: Value,
}

impl Export {
    /// Creates `DIR/<scene>-camera<index>/` and writes the foreground, the
    /// scored masks and the reference maps of `reference`.
    pub fn new(
        root: &Path,
        scene: &str,
        camera_index: usize,
        camera: &Camera,
        args: &BenchArgs,
        reference: &ScoredReference,
    ) -> Result<Export> {
        let dir = root.join(format!("{}-camera{camera_index}", stem(scene)));
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let maps = &reference.maps;
        let (w, h) = (maps.width, maps.height);
        write_mask(&dir.join("foreground.png"), w, h, &maps.foreground)?;
        let mut lights = Vec::new();
        if maps.hard.is_some() {
            for (i, light) in reference.lights.iter().enumerate() {
                let mut entry = light_json(i, light);
                let scored = format!("light{i}-scored.png");
                let receives = maps.receives.get(i).context("no receive mask")?;
                write_mask(&dir.join(&scored), w, h, receives)?;
                let mut files = serde_json::Map::new();
                for (kind, channels) in [("hard", &maps.hard), ("soft", &maps.soft)] {
                    if let Some(map) = channels.as_ref().and_then(|c| c.get(i)) {
                        let name = format!("light{i}-reference-{kind}.png");
                        write_map(&dir.join(&name), w, h, map)?;
                        files.insert(kind.into(), name.into());
                    }
                }
                let truth = reference.light_truth(i).name();
                let truth_file = files.get(truth).cloned();
                if let Some(e) = entry.as_object_mut() {
                    e.insert("truth".into(), truth.into());
                    e.insert("scored".into(), scored.into());
                    e.insert("reference".into(), Value::Object(files));
                    e.insert("truth_file".into(), truth_file.unwrap_or(Value::Null));
                    e.insert("variants".into(), json!({}));
                }
                lights.push(entry);
            }
        }
        let ambient = match &maps.ambient {
            Some(a) => {
                let name = "ambient-reference.png";
                write_map(&dir.join(name), w, h, &a.visibility)?;
                json!({ "reference": name, "variants": {} })
            }
            None => Value::Null,
        };
        let view = json!({
            "scene": scene,
            "camera": camera_json(camera_index, camera, false, (w, h)),
            "size": [w, h],
            "pixels": "rows top to bottom; a pixel's value is at the surface point the \
                       rasterizer produced at its centre",
            "encoding": "16-bit grey PNG, value round(v * 65535) for v in 0..1; 0 where there \
                         is no value (see foreground.png and light<i>-scored.png)",
            "light_radius_scale": args.light_radius_scale,
            "reference_samples_per_axis": args.reference_samples,
            "truth": reference.truth_kind.name(),
            "foreground": "foreground.png",
            "lights": lights,
            "ambient": ambient,
        });
        Ok(Export {
            dir,
            size: (w, h),
            view,
        })
    }

    /// Marks the camera as one the bench framed itself (the scene has none).
    pub fn framed_automatically(&mut self) {
        self.view["camera"]["framed_automatically"] = true.into();
    }

    /// Writes `variant`'s captured maps: per light for the shadow
    /// families, the ambient visibility for AO.
    pub fn variant(&mut self, variant: &Variant, visibility: &[Vec<f32>]) -> Result<()> {
        let (w, h) = self.size;
        let label = stem(&variant.label);
        if variant.family == Family::Ao {
            let map = visibility
                .first()
                .context("no ambient visibility captured")?;
            let name = format!("ambient-{label}.png");
            write_map(&self.dir.join(&name), w, h, map)?;
            self.view["ambient"]["variants"][&variant.label] = name.into();
            return Ok(());
        }
        let lights = self.view["lights"].as_array().map_or(0, Vec::len);
        if visibility.len() < lights {
            bail!(
                "{} light channel(s) captured for {lights} light(s)",
                visibility.len()
            );
        }
        for (i, map) in visibility.iter().take(lights).enumerate() {
            let name = format!("light{i}-{label}.png");
            write_map(&self.dir.join(&name), w, h, map)?;
            self.view["lights"][i]["variants"][&variant.label] = name.into();
        }
        Ok(())
    }

    /// Writes `view.json`; its path.
    pub fn finish(self) -> Result<PathBuf> {
        let path = self.dir.join("view.json");
        std::fs::write(&path, serde_json::to_string_pretty(&self.view)?)
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dequantize(v: u16) -> f32 {
        f32::from(v) / ONE
    }

    #[test]
    fn levels_round_trip_within_half_a_step() {
        for v in [0.0, 1.0, 0.5, 0.123_456, 0.999_99, 1e-6] {
            let back = dequantize(quantize(v));
            assert!((back - v).abs() <= 0.5 / ONE + 1e-7, "{v} -> {back}");
        }
        assert_eq!(quantize(f32::NAN), 0);
        assert_eq!(quantize(-0.5), 0);
        assert_eq!(quantize(1.5), 65535);
    }

    #[test]
    fn maps_are_16_bit_and_rows_top_down() {
        let dir = std::env::temp_dir().join(format!("penumbra-images-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("m.png");
        write_map(&path, 2, 2, &[0.0, 0.25, f32::NAN, 1.0]).unwrap();
        let img = image::open(&path).unwrap();
        assert_eq!(img.color(), image::ColorType::L16);
        assert_eq!(img.to_luma16().into_raw(), [0, 16384, 0, 65535]);
        assert!(write_map(&path, 3, 2, &[0.0; 4]).is_err());
        assert_eq!(stem("pcss16x16-adaptive"), "pcss16x16-adaptive");
        assert_eq!(stem("a/b c"), "a_b_c");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
