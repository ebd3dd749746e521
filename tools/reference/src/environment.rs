//! Environment lighting with visibility, importance-sampled from the map
//! itself ([`Reference::environment_map_irradiance`]): the truth that an
//! environment's shadowed lights and its ambient term are both measured
//! against.
//!
//! Irradiance `E(p) = ∫ L(ω) V(p, ω) max(n·ω, 0) dω` over the sphere,
//! unoccluded to any distance. Half the rays follow the map (a texel drawn
//! in proportion to its luminance times its solid angle, a direction
//! uniform in solid angle within it), half the cosine lobe; both are
//! weighted by the balance heuristic, so a small bright source and a dim
//! wide sky both converge. Radiance is the texel's (nearest), the same
//! piecewise-constant map both strategies see.

use crate::points::SurfacePoints;
use crate::reference::Reference;
use crate::sampling::{cosine_hemisphere, stratified, to_world};
use crate::Result;
use glam::Vec3;
use penumbra_passes::ao::environment::{uv, EnvironmentImage};
use std::f32::consts::PI;

/// Random streams of the two strategies.
const STREAM_MAP: u32 = 0xe5e5_0001;
const STREAM_MAP_TEXEL: u32 = 0xe5e5_0002;
const STREAM_COSINE: u32 = 0xe5e5_0003;

/// A map prepared for sampling by luminance times solid angle.
struct MapSampler<'a> {
    map: &'a EnvironmentImage,
    /// Cumulative weight of the rows (the last is 1).
    rows: Vec<f64>,
    /// Per row, the cumulative weight of its columns (each row's last is 1).
    columns: Vec<Vec<f64>>,
    /// Per texel, its probability.
    probability: Vec<f64>,
}

/// Rec. 709 luminance.
fn luminance(c: [f32; 3]) -> f64 {
    f64::from(0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2])
}

/// The polar angle (from +Y) of the top of row `j` of `h` rows.
fn row_theta(j: u32, h: u32) -> f32 {
    PI * j as f32 / h as f32
}

/// Solid angle of a texel of row `j`.
fn texel_solid_angle(j: u32, w: u32, h: u32) -> f32 {
    (2.0 * PI / w as f32) * (row_theta(j, h).cos() - row_theta(j + 1, h).cos())
}

/// The index of the first entry of the increasing `cumulative` above `u`.
fn pick(cumulative: &[f64], u: f64) -> usize {
    cumulative
        .partition_point(|&c| c <= u)
        .min(cumulative.len() - 1)
}

impl<'a> MapSampler<'a> {
    /// `None` when the map holds no light.
    fn new(map: &'a EnvironmentImage) -> Option<Self> {
        let (w, h) = (map.width, map.height);
        let weight = |i: u32, j: u32| {
            luminance(map.texels[(j * w + i) as usize]) * f64::from(texel_solid_angle(j, w, h))
        };
        let row_sums: Vec<f64> = (0..h).map(|j| (0..w).map(|i| weight(i, j)).sum()).collect();
        let total: f64 = row_sums.iter().sum();
        if total <= 0.0 {
            return None;
        }
        let mut rows = Vec::with_capacity(h as usize);
        let mut acc = 0.0;
        for s in &row_sums {
            acc += s / total;
            rows.push(acc);
        }
        let mut columns = Vec::with_capacity(h as usize);
        let mut probability = vec![0.0; (w * h) as usize];
        for j in 0..h {
            let mut acc = 0.0;
            let mut row = Vec::with_capacity(w as usize);
            for i in 0..w {
                let p = weight(i, j);
                probability[(j * w + i) as usize] = p / total;
                acc += if row_sums[j as usize] > 0.0 {
                    p / row_sums[j as usize]
                } else {
                    1.0 / f64::from(w)
                };
                row.push(acc);
            }
            columns.push(row);
        }
        Some(Self {
            map,
            rows,
            columns,
            probability,
        })
    }

    /// The texel of direction `d`.
    fn texel(&self, d: Vec3) -> (u32, u32) {
        let (w, h) = (self.map.width, self.map.height);
        let (u, v) = uv(d);
        (
            ((u * w as f32) as u32).min(w - 1),
            ((v * h as f32) as u32).min(h - 1),
        )
    }

    fn radiance(&self, (i, j): (u32, u32)) -> Vec3 {
        Vec3::from(self.map.texels[(j * self.map.width + i) as usize])
    }

    /// Probability density per solid angle of drawing direction `d`.
    fn density(&self, (i, j): (u32, u32)) -> f32 {
        let (w, h) = (self.map.width, self.map.height);
        (self.probability[(j * w + i) as usize] / f64::from(texel_solid_angle(j, w, h))) as f32
    }

    /// A direction drawn by the map from uniforms `texel` (which texel) and
    /// `within` (where in it, uniform in solid angle), with its texel.
    fn draw(&self, texel: glam::Vec2, within: glam::Vec2) -> (Vec3, (u32, u32)) {
        let (w, h) = (self.map.width, self.map.height);
        let j = pick(&self.rows, f64::from(texel.y)) as u32;
        let i = pick(&self.columns[j as usize], f64::from(texel.x)) as u32;
        let (c0, c1) = (row_theta(j, h).cos(), row_theta(j + 1, h).cos());
        let cos_theta = c0 + (c1 - c0) * within.y;
        let sin_theta = (1.0 - cos_theta * cos_theta).max(0.0).sqrt();
        let phi = 2.0 * PI * (i as f32 + within.x) / w as f32 - PI;
        // The map's convention (environment.rs): d = (sin θ sin φ, cos θ, −sin θ cos φ).
        let d = Vec3::new(sin_theta * phi.sin(), cos_theta, -sin_theta * phi.cos());
        (d, (i, j))
    }
}

impl Reference {
    /// Irradiance from `map` (radiance per direction, unscaled) at every
    /// point, through every unblocked direction (no distance limit), per
    /// colour channel (NaN for background): `2 · samples_per_axis²` rays
    /// per point, half drawn from the map and half from the cosine lobe.
    /// Not cached.
    pub fn environment_map_irradiance(
        &self,
        points: &SurfacePoints,
        map: &EnvironmentImage,
        samples_per_axis: u32,
    ) -> Result<Vec<Vec3>> {
        points.validate()?;
        crate::reference::check_samples("samples_per_axis", samples_per_axis)?;
        let Some(sampler) = MapSampler::new(map) else {
            return Ok(points
                .points
                .iter()
                .map(|p| if p.is_some() { Vec3::ZERO } else { Vec3::NAN })
                .collect());
        };
        let tracer = self.tracer();
        let count = samples_per_axis * samples_per_axis;
        let values = self.per_point(points, "environment lighting", |index, p| {
            let origin = tracer.surface_origin(p.position, p.normal);
            let mut sum = glam::DVec3::ZERO;
            // One sample of direction d from either strategy, balance-weighted.
            let mut add = |d: Vec3, texel: (u32, u32)| {
                let cosine = d.dot(p.normal);
                if cosine <= 0.0 || tracer.occluded(origin, d, f32::INFINITY) {
                    return;
                }
                let densities = sampler.density(texel) + cosine / PI;
                sum += (sampler.radiance(texel) * (cosine / densities)).as_dvec3();
            };
            for s in 0..count {
                let (d, texel) = sampler.draw(
                    stratified(index, s, samples_per_axis, STREAM_MAP),
                    stratified(index, s, samples_per_axis, STREAM_MAP_TEXEL),
                );
                add(d, texel);
                let local =
                    cosine_hemisphere(stratified(index, s, samples_per_axis, STREAM_COSINE));
                let d = to_world(p.normal, local);
                add(d, sampler.texel(d));
            }
            (sum / f64::from(count)).as_vec3().to_array().to_vec()
        });
        Ok(values.into_iter().map(|v| Vec3::from_slice(&v)).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::points::SurfacePoint;
    use crate::Tracer;

    fn uniform(radiance: f32) -> EnvironmentImage {
        EnvironmentImage {
            width: 64,
            height: 32,
            texels: vec![[radiance; 3]; 64 * 32],
        }
    }

    /// An empty scene: nothing occludes.
    fn open_reference() -> Reference {
        Reference::from_tracer(Tracer::from_triangles(std::iter::empty()), Vec::new()).unwrap()
    }

    fn one_point(normal: Vec3) -> SurfacePoints {
        SurfacePoints {
            width: 1,
            height: 1,
            points: vec![SurfacePoint::new(Vec3::ZERO, normal)],
        }
    }

    #[test]
    fn a_uniform_sky_gives_pi_times_its_radiance() {
        let e = open_reference()
            .environment_map_irradiance(&one_point(Vec3::Y), &uniform(2.0), 16)
            .unwrap()[0];
        assert!((e.x - 2.0 * PI).abs() < 0.02 * 2.0 * PI, "{e}");
    }

    #[test]
    fn a_small_source_gives_its_radiance_times_solid_angle_and_cosine() {
        // A cap of texels 0.2 rad about a direction 37 degrees from the
        // normal, against the sum over those texels.
        let mut map = uniform(0.0);
        let (w, h) = (map.width, map.height);
        let light = Vec3::new(0.6, 0.8, 0.0).normalize();
        let mut expected = 0.0f32;
        for j in 0..h {
            for i in 0..w {
                let (u, v) = ((i as f32 + 0.5) / w as f32, (j as f32 + 0.5) / h as f32);
                let d = penumbra_passes::ao::environment::direction(u, v);
                if d.dot(light).acos() < 0.2 {
                    map.texels[(j * w + i) as usize] = [50.0; 3];
                    expected += 50.0 * texel_solid_angle(j, w, h) * d.y.max(0.0);
                }
            }
        }
        let e = open_reference()
            .environment_map_irradiance(&one_point(Vec3::Y), &map, 16)
            .unwrap()[0];
        assert!(
            (e.x - expected).abs() < 0.03 * expected,
            "{} against {expected}",
            e.x
        );
    }
}
