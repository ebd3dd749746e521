//! An environment map's bright regions as directional lights (issue 22):
//! the part of the map above a radiance threshold is cut by median cut
//! into regions of equal energy, each a directional light with the colour
//! and energy of its region, pointing from its energy-weighted centroid and
//! with an angular radius from its energy-weighted spread; the rest (the
//! map clamped to the threshold) stays a map, for the SH ambient with AO.
//! So a small bright source (a sun, a window) becomes lights that can cast
//! shadows, while the dim remainder keeps lighting everything softly.
//!
//! Median cut (Debevec 2005): a region of the latitude–longitude map is cut
//! across its longer side (its width measured at its middle latitude) where
//! the energy on both sides is equal; the region with the most energy is
//! cut next, until there are as many regions as lights asked for. Energy is
//! radiance times solid angle, so texels near the poles weigh less.

use crate::ao::environment::{direction, EnvironmentImage};
use glam::Vec3;
use std::f32::consts::PI;

/// The default of what counts as bright: luminance above this many times
/// the map's mean ([`mean_luminance`]).
pub const DEFAULT_THRESHOLD_FACTOR: f32 = 4.0;

/// The most environment lights a map is cut into by the command line and
/// the benchmark (each is a shadowed light with its own tiles).
pub const MAX_LIGHTS: usize = 64;

/// One light cut from an environment map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvironmentLight {
    /// Unit direction toward the light (the region's energy-weighted centroid).
    pub toward: Vec3,
    /// Irradiance the region gives a surface facing it, per colour channel
    /// (the sum of radiance times solid angle over its texels).
    pub irradiance: Vec3,
    /// Angular radius in radians: the energy-weighted RMS angle of the
    /// region's texels from `toward`.
    pub angular_radius: f32,
}

/// An environment map split into lights and what they leave.
#[derive(Debug, Clone)]
pub struct EnvironmentSplit {
    /// The lights, brightest first.
    pub lights: Vec<EnvironmentLight>,
    /// The map with every texel clamped to the threshold's luminance: what
    /// the lights do not carry.
    pub residual: EnvironmentImage,
}

/// Rec. 709 luminance of linear RGB.
fn luminance(c: [f32; 3]) -> f32 {
    0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]
}

/// Solid angle of one texel of row `j` of a `w` × `h` map.
fn texel_solid_angle(j: u32, w: u32, h: u32) -> f32 {
    let theta = |row: f32| PI * row / h as f32;
    (2.0 * PI / w as f32) * (theta(j as f32).cos() - theta(j as f32 + 1.0).cos())
}

/// Unit direction of the centre of texel (i, j).
fn texel_direction(i: u32, j: u32, w: u32, h: u32) -> Vec3 {
    direction((i as f32 + 0.5) / w as f32, (j as f32 + 0.5) / h as f32)
}

/// A rectangle of texels: columns `x0..x1`, rows `y0..y1`.
#[derive(Debug, Clone, Copy)]
struct Region {
    x0: u32,
    x1: u32,
    y0: u32,
    y1: u32,
}

/// A summed-area table of per-texel energy (f64: a 2048-wide map sums
/// millions of texels).
struct EnergyTable {
    w: u32,
    sums: Vec<f64>,
}

impl EnergyTable {
    fn new(energy: &[f32], w: u32, h: u32) -> Self {
        let stride = w as usize + 1;
        let mut sums = vec![0.0f64; stride * (h as usize + 1)];
        for y in 0..h as usize {
            let mut row = 0.0f64;
            for x in 0..w as usize {
                row += f64::from(energy[y * w as usize + x]);
                sums[(y + 1) * stride + x + 1] = sums[y * stride + x + 1] + row;
            }
        }
        Self { w, sums }
    }

    fn sum(&self, r: Region) -> f64 {
        let stride = self.w as usize + 1;
        let at = |x: u32, y: u32| self.sums[y as usize * stride + x as usize];
        at(r.x1, r.y1) - at(r.x0, r.y1) - at(r.x1, r.y0) + at(r.x0, r.y0)
    }
}

/// Cuts `region` in two of (nearly) equal energy across its longer side;
/// `None` when it is a single texel.
fn cut(region: Region, table: &EnergyTable, h: u32) -> Option<(Region, Region)> {
    let (cols, rows) = (region.x1 - region.x0, region.y1 - region.y0);
    if cols * rows <= 1 {
        return None;
    }
    // The width in rows' angle: a column spans 2 pi / w of azimuth, which
    // is that times sin(theta) of arc at polar angle theta; a row, pi / h.
    let middle = PI * (region.y0 + region.y1) as f32 * 0.5 / h as f32;
    let width = cols as f32 * (2.0 * h as f32 / table.w as f32) * middle.sin();
    let across_columns = (width >= rows as f32 && cols > 1) || rows == 1;
    let total = table.sum(region);
    let halves = |at: u32| {
        if across_columns {
            (Region { x1: at, ..region }, Region { x0: at, ..region })
        } else {
            (Region { y1: at, ..region }, Region { y0: at, ..region })
        }
    };
    let (lo, hi) = if across_columns {
        (region.x0 + 1, region.x1)
    } else {
        (region.y0 + 1, region.y1)
    };
    // The first cut whose first half holds at least half the energy, or the
    // one before it if that is nearer to half.
    let mut best = lo;
    for at in lo..hi {
        best = at;
        if table.sum(halves(at).0) >= 0.5 * total {
            if at > lo {
                let before = table.sum(halves(at - 1).0);
                let here = table.sum(halves(at).0);
                if 0.5 * total - before < here - 0.5 * total {
                    best = at - 1;
                }
            }
            break;
        }
    }
    Some(halves(best))
}

/// The mean luminance of `map` over the sphere (texels weighted by their
/// solid angle): a scale for thresholds that suits any map's exposure.
pub fn mean_luminance(map: &EnvironmentImage) -> f32 {
    let (w, h) = (map.width, map.height);
    let total: f64 = (0..h)
        .map(|j| {
            let row: f64 = (0..w)
                .map(|i| f64::from(luminance(map.texels[(j * w + i) as usize])))
                .sum();
            row * f64::from(texel_solid_angle(j, w, h))
        })
        .sum();
    (total / (4.0 * std::f64::consts::PI)) as f32
}

/// Splits `map` into at most `count` lights and the residual: texels
/// brighter than `threshold` (a luminance) give the part above it to the
/// lights. Regions without energy give no light; no light at all leaves
/// the whole map as the residual.
pub fn split_environment(map: &EnvironmentImage, count: usize, threshold: f32) -> EnvironmentSplit {
    if count == 0 {
        return EnvironmentSplit {
            lights: Vec::new(),
            residual: map.clone(),
        };
    }
    let (w, h) = (map.width, map.height);
    let mut residual = map.clone();
    // Per texel: the radiance above the threshold (scaled in colour, so
    // its hue is kept) and its energy.
    let mut peak = vec![[0.0f32; 3]; map.texels.len()];
    let mut energy = vec![0.0f32; map.texels.len()];
    for j in 0..h {
        let omega = texel_solid_angle(j, w, h);
        for i in 0..w {
            let k = (j * w + i) as usize;
            let c = map.texels[k];
            let y = luminance(c);
            if y > threshold && y > 0.0 {
                let keep = threshold / y;
                residual.texels[k] = c.map(|v| v * keep);
                peak[k] = c.map(|v| v * (1.0 - keep));
                energy[k] = luminance(peak[k]) * omega;
            }
        }
    }
    // The map's seam goes where the least energy is, so that no source is
    // cut in two by it: columns are taken from `seam` on, wrapping around.
    let column_energy = |i: u32| -> f64 {
        (0..h)
            .map(|j| f64::from(energy[(j * w + i) as usize]))
            .sum()
    };
    let seam = (0..w)
        .min_by(|&a, &b| column_energy(a).total_cmp(&column_energy(b)))
        .unwrap_or(0);
    let turned = |values: &[[f32; 3]]| -> Vec<[f32; 3]> {
        (0..w * h)
            .map(|k| values[((k / w) * w + (k % w + seam) % w) as usize])
            .collect()
    };
    let peak = turned(&peak);
    let energy: Vec<f32> = (0..w * h)
        .map(|k| energy[((k / w) * w + (k % w + seam) % w) as usize])
        .collect();
    let table = EnergyTable::new(&energy, w, h);
    let mut regions = vec![Region {
        x0: 0,
        x1: w,
        y0: 0,
        y1: h,
    }];
    while regions.len() < count {
        let (index, _) = regions
            .iter()
            .enumerate()
            .map(|(i, r)| (i, table.sum(*r)))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .expect("at least one region");
        let Some((a, b)) = cut(regions[index], &table, h) else {
            break;
        };
        regions[index] = a;
        regions.push(b);
    }
    let mut lights: Vec<EnvironmentLight> = regions
        .iter()
        .filter_map(|&r| region_light(r, &peak, &energy, (w, h), seam))
        .collect();
    lights.sort_by(|a, b| {
        luminance(b.irradiance.to_array()).total_cmp(&luminance(a.irradiance.to_array()))
    });
    EnvironmentSplit { lights, residual }
}

/// The light of one region of the map turned so that column 0 is its
/// column `seam`, `None` if the region holds no energy.
fn region_light(
    r: Region,
    peak: &[[f32; 3]],
    energy: &[f32],
    (w, h): (u32, u32),
    seam: u32,
) -> Option<EnvironmentLight> {
    let texel_direction = |i: u32, j: u32| texel_direction((i + seam) % w, j, w, h);
    let mut weighted = Vec3::ZERO;
    let mut irradiance = Vec3::ZERO;
    let mut total = 0.0f32;
    let texels = || (r.y0..r.y1).flat_map(move |j| (r.x0..r.x1).map(move |i| (i, j)));
    for (i, j) in texels() {
        let k = (j * w + i) as usize;
        if energy[k] > 0.0 {
            weighted += texel_direction(i, j) * energy[k];
            irradiance += Vec3::from(peak[k]) * texel_solid_angle(j, w, h);
            total += energy[k];
        }
    }
    if total <= 0.0 {
        return None;
    }
    let toward = weighted.normalize_or(Vec3::Y);
    let spread: f32 = texels()
        .map(|(i, j)| {
            let k = (j * w + i) as usize;
            let angle = texel_direction(i, j).dot(toward).clamp(-1.0, 1.0).acos();
            energy[k] * angle * angle
        })
        .sum();
    Some(EnvironmentLight {
        toward,
        irradiance,
        angular_radius: (spread / total).sqrt(),
    })
}

/// The captures [`rendered_irradiance`] reads (and [`unshadowed_irradiance`]).
pub const IRRADIANCE_CAPTURES: [crate::CaptureTarget; 5] = [
    crate::CaptureTarget::Depth,
    crate::CaptureTarget::Normal,
    crate::CaptureTarget::ShadowMask,
    crate::CaptureTarget::AmbientVisibility,
    crate::CaptureTarget::SsdoIrradiance,
];

/// The environment's irradiance at every pixel of `frame` as the renderer
/// lit it, without albedo or the sky intensity (which scale it and the
/// truth alike): the ambient term plus each environment light's
/// irradiance times its cosine and its shadow. The ambient term is SSDO's
/// irradiance divided by `sky_intensity` when the frame captured it (run
/// SSDO without its bounce to compare with a truth that has none), else
/// the SH irradiance `sh` at the normal times the ambient visibility.
/// `first_light` is the index of the first of `lights` in the frame's
/// shadow mask. Needs depth, normals, the shadow mask when `lights` is
/// not empty and the ambient visibility or SSDO irradiance; `None` for
/// background pixels (and for every pixel when a capture is missing).
pub fn rendered_irradiance(
    frame: &crate::FrameCapture,
    sh: &[Vec3; crate::ao::environment::SH_COEFFICIENTS],
    lights: &[EnvironmentLight],
    first_light: usize,
    sky_intensity: f32,
) -> Vec<Option<Vec3>> {
    let pixels = (frame.width * frame.height) as usize;
    let (Some(normals), Some(depth)) = (&frame.normal, &frame.depth) else {
        return vec![None; pixels];
    };
    let masks = frame.shadow_visibility.as_deref().unwrap_or(&[]);
    if masks.len() < first_light + lights.len() {
        return vec![None; pixels];
    }
    let ambient = |i: usize, n: Vec3| match (&frame.ssdo_irradiance, &frame.ambient_visibility) {
        (Some(ssdo), _) => Some(ssdo[i] / sky_intensity.max(1e-12)),
        (None, Some(ao)) => Some(crate::ao::environment::eval_sh(sh, n).max(Vec3::ZERO) * ao[i]),
        (None, None) => None,
    };
    (0..pixels)
        .map(|i| {
            if depth[i] >= 1.0 {
                return None;
            }
            let n = normals[i].normalize_or_zero();
            let mut e = ambient(i, n)?;
            for (k, l) in lights.iter().enumerate() {
                e += l.irradiance * n.dot(l.toward).max(0.0) * masks[first_light + k][i];
            }
            Some(e)
        })
        .collect()
}

/// The whole map's irradiance at every surface pixel of `frame` without
/// any shadow: the SH irradiance `sh` at the normal (`None` for
/// background). With the SH of the whole map (no lights cut out), the
/// scale that [`relative_error`] divides by.
pub fn unshadowed_irradiance(
    frame: &crate::FrameCapture,
    sh: &[Vec3; crate::ao::environment::SH_COEFFICIENTS],
) -> Vec<Option<Vec3>> {
    let pixels = (frame.width * frame.height) as usize;
    let (Some(normals), Some(depth)) = (&frame.normal, &frame.depth) else {
        return vec![None; pixels];
    };
    (0..pixels)
        .map(|i| {
            (depth[i] < 1.0).then(|| {
                crate::ao::environment::eval_sh(sh, normals[i].normalize_or_zero()).max(Vec3::ZERO)
            })
        })
        .collect()
}

/// Mean absolute error of `rendered` against `truth`, relative to the
/// unshadowed irradiance `scale` ([`unshadowed_irradiance`]):
/// sum |rendered − truth| / sum scale over colour channels and the pixels all three have
/// (NaN in `truth` marks pixels the reference skipped). Dividing by what
/// the map would give without shadows rather than by the truth keeps the
/// figure finite where little light gets in (inside a room, the truth is
/// nearly dark): 0.1 is an error of a tenth of the open sky's light.
pub fn relative_error(rendered: &[Option<Vec3>], truth: &[Vec3], scale: &[Option<Vec3>]) -> f64 {
    let (mut error, mut total) = (0.0f64, 0.0f64);
    for ((r, t), s) in rendered.iter().zip(truth).zip(scale) {
        if let (Some(r), false, Some(s)) = (r, t.is_nan(), s) {
            error += f64::from((*r - *t).abs().element_sum());
            total += f64::from(s.element_sum());
        }
    }
    error / total.max(1e-9)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 128 × 64 map of radiance `base` with discs of `radiance` and
    /// angular radius `radius` toward each of `spots`.
    fn map_with_spots(base: f32, spots: &[Vec3], radius: f32, radiance: f32) -> EnvironmentImage {
        let (width, height) = (128u32, 64u32);
        let texels = (0..width * height)
            .map(|k| {
                let d = texel_direction(k % width, k / width, width, height);
                let lit = spots
                    .iter()
                    .any(|s| d.dot(*s).clamp(-1.0, 1.0).acos() < radius);
                [if lit { radiance } else { base }; 3]
            })
            .collect();
        EnvironmentImage {
            width,
            height,
            texels,
        }
    }

    /// Sum of radiance times solid angle over a map, per channel.
    fn energy_of(map: &EnvironmentImage) -> Vec3 {
        (0..map.height)
            .flat_map(|j| (0..map.width).map(move |i| (i, j)))
            .map(|(i, j)| {
                Vec3::from(map.texels[(j * map.width + i) as usize])
                    * texel_solid_angle(j, map.width, map.height)
            })
            .sum()
    }

    #[test]
    fn a_uniform_map_has_its_radiance_as_mean() {
        let map = map_with_spots(0.3, &[], 0.1, 1.0);
        assert!((mean_luminance(&map) - 0.3).abs() < 1e-4);
    }

    #[test]
    fn texels_cover_the_sphere() {
        let total: f32 = (0..64).map(|j| texel_solid_angle(j, 128, 64) * 128.0).sum();
        assert!((total - 4.0 * PI).abs() < 1e-3, "{total}");
    }

    #[test]
    fn the_lights_and_the_residual_hold_the_whole_map() {
        let spots = [
            Vec3::new(0.3, 0.8, -0.5).normalize(),
            Vec3::new(-0.7, 0.4, 0.6).normalize(),
        ];
        let map = map_with_spots(0.2, &spots, 0.12, 40.0);
        for count in [1, 2, 4, 8, 16] {
            let split = split_environment(&map, count, 0.5);
            assert!(split.lights.len() <= count);
            let lights: Vec3 = split.lights.iter().map(|l| l.irradiance).sum();
            let total = lights + energy_of(&split.residual);
            let expected = energy_of(&map);
            assert!(
                (total - expected).abs().max_element() < 1e-3 * expected.max_element(),
                "{count} lights: {total} against {expected}"
            );
            // Below the threshold everything stays in the residual.
            assert!(split
                .residual
                .texels
                .iter()
                .all(|c| luminance(*c) <= 0.5 + 1e-4));
        }
    }

    #[test]
    fn one_light_sits_on_a_small_bright_source() {
        let spot = Vec3::new(-0.4, 0.64, 0.66).normalize();
        let radius = 0.1;
        let map = map_with_spots(0.12, &[spot], radius, 60.0);
        let split = split_environment(&map, 1, 1.0);
        assert_eq!(split.lights.len(), 1);
        let light = split.lights[0];
        let off = light.toward.dot(spot).clamp(-1.0, 1.0).acos();
        assert!(off < 0.01, "{off} rad off the source");
        // A uniform disc of radius r has an RMS angle of r / sqrt(2); the
        // texels (2.8 degrees) blur it a little.
        let rms = radius / 2f32.sqrt();
        assert!(
            (light.angular_radius - rms).abs() < 0.3 * rms,
            "angular radius {} against {rms}",
            light.angular_radius
        );
        // It carries the disc's radiance above the threshold.
        let expected = (60.0 - 1.0) * 2.0 * PI * (1.0 - radius.cos());
        assert!(
            (light.irradiance.x - expected).abs() < 0.15 * expected,
            "{} against {expected}",
            light.irradiance.x
        );
    }

    #[test]
    fn median_cut_finds_every_source_and_halves_the_energy() {
        // +Z lies on the map's seam (u = 0 and 1): cut there, it made two
        // half lights and none on it.
        let spots = [
            Vec3::new(1.0, 0.3, 0.0).normalize(),
            Vec3::new(-1.0, 0.3, 0.0).normalize(),
            Vec3::new(0.0, 0.3, 1.0).normalize(),
            Vec3::new(0.0, 0.3, -1.0).normalize(),
        ];
        let map = map_with_spots(0.1, &spots, 0.1, 50.0);
        let split = split_environment(&map, 4, 1.0);
        assert_eq!(split.lights.len(), 4);
        for s in spots {
            let nearest = split
                .lights
                .iter()
                .map(|l| l.toward.dot(s).clamp(-1.0, 1.0).acos())
                .fold(f32::INFINITY, f32::min);
            assert!(nearest < 0.03, "no light within {nearest} rad of {s}");
        }
        // Four equal sources: four equal lights (a texel column of slack).
        let energies: Vec<f32> = split.lights.iter().map(|l| l.irradiance.x).collect();
        let (lo, hi) = energies
            .iter()
            .fold((f32::INFINITY, 0.0f32), |(lo, hi), &e| {
                (lo.min(e), hi.max(e))
            });
        assert!(hi < 1.2 * lo, "{energies:?}");
        // Eight lights over four sources: each source is cut in two.
        let eight = split_environment(&map, 8, 1.0);
        assert_eq!(eight.lights.len(), 8);
        assert!(eight.lights.iter().all(|l| l.angular_radius < 0.1));
    }

    #[test]
    fn no_lights_leave_the_whole_map() {
        let map = map_with_spots(0.2, &[Vec3::Y], 0.1, 50.0);
        let split = split_environment(&map, 0, 1.0);
        assert!(split.lights.is_empty());
        assert_eq!(split.residual.texels, map.texels);
    }

    #[test]
    fn a_map_below_the_threshold_gives_no_light() {
        let map = map_with_spots(0.2, &[], 0.1, 1.0);
        let split = split_environment(&map, 8, 1.0);
        assert!(split.lights.is_empty());
        assert_eq!(split.residual.texels, map.texels);
    }
}
