//! An analytic sky as an equirectangular Radiance HDR image.
//!
//! Pixel (i, j) of a W x H image covers the direction with azimuth
//! phi = 2 pi (i + 0.5) / W - pi and polar angle theta = pi (j + 0.5) / H (from +Y):
//! d = (sin theta sin phi, cos theta, -sin theta cos phi). So the centre column
//! looks along -Z, a quarter to the right +X, and the top row is the zenith.
//! Inverse: u = atan2(d.x, -d.z) / (2 pi) + 0.5, v = acos(d.y) / pi.

use std::f64::consts::PI;

use anyhow::Context;
use image::codecs::hdr::HdrEncoder;
use image::Rgb;

/// Image size: 256 x 128 texels, ~1.4 degrees each.
pub const WIDTH: usize = 256;
/// See [`WIDTH`].
pub const HEIGHT: usize = 128;

/// Angular radius of the painted sun disk (radians). Far larger than the real
/// sun (0.00465) so that it covers a few texels at this resolution.
const DISK_RADIUS: f64 = 0.03;

fn mix(a: [f64; 3], b: [f64; 3], t: f64) -> [f64; 3] {
    [0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * t)
}

fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Radiance arriving from direction `d` (unit) with the sun towards `sun` (unit).
fn radiance(d: [f64; 3], sun: [f64; 3]) -> [f64; 3] {
    let zenith = [0.12, 0.28, 0.75];
    let horizon = [0.75, 0.85, 1.0];
    let ground = [0.09, 0.08, 0.07];
    let y = d[1];
    let sky = mix(horizon, zenith, y.max(0.0).sqrt());
    // Below the horizon the ground takes over within about 6 degrees.
    let base = mix(sky, ground, smoothstep(0.0, 0.1, -y));
    let cos_sun = (d[0] * sun[0] + d[1] * sun[1] + d[2] * sun[2]).clamp(-1.0, 1.0);
    let glow = 0.8 * (40.0 * (cos_sun - 1.0)).exp() * smoothstep(-0.05, 0.05, y);
    let disk = if cos_sun.acos() < DISK_RADIUS {
        150.0
    } else {
        0.0
    };
    let sun_colour = [1.0, 0.95, 0.85];
    [0, 1, 2].map(|k| base[k] + (glow + disk) * sun_colour[k])
}

/// Angular radius of the studio map's light (radians): about 6 degrees.
pub const STUDIO_LIGHT_RADIUS: f64 = 0.1;

/// Radiance of the studio map's light: a surface facing it receives about
/// 1.9 from it (60 x pi x 0.1^2) against some 0.35 from the rest of the map.
pub const STUDIO_LIGHT_RADIANCE: f64 = 60.0;

/// Radiance of the studio map from direction `d` (unit): dim grey walls, a
/// darker floor, and one small bright light towards `light` (unit), the
/// high-contrast case where an environment's bright region should cast a
/// shadow of its own.
fn studio_radiance(d: [f64; 3], light: [f64; 3]) -> [f64; 3] {
    let walls = [0.12, 0.12, 0.13];
    let floor = [0.05, 0.045, 0.04];
    let base = mix(walls, floor, smoothstep(-0.05, 0.05, -d[1]));
    let cos_light = (d[0] * light[0] + d[1] * light[1] + d[2] * light[2]).clamp(-1.0, 1.0);
    let lamp = if cos_light.acos() < STUDIO_LIGHT_RADIUS {
        STUDIO_LIGHT_RADIANCE
    } else {
        0.0
    };
    [0, 1, 2].map(|k| base[k] + lamp)
}

/// The sky, with its sun towards `sun` (unit vector from the ground to the sun).
pub fn sky_hdr(sun: [f32; 3]) -> anyhow::Result<Vec<u8>> {
    let sun = sun.map(f64::from);
    equirectangular(|d| radiance(d, sun))
}

/// The studio map, its light towards `light` (unit vector).
pub fn studio_hdr(light: [f32; 3]) -> anyhow::Result<Vec<u8>> {
    let light = light.map(f64::from);
    equirectangular(|d| studio_radiance(d, light))
}

/// A [`WIDTH`] x [`HEIGHT`] Radiance HDR image of `radiance` per direction.
fn equirectangular(radiance: impl Fn([f64; 3]) -> [f64; 3]) -> anyhow::Result<Vec<u8>> {
    let mut pixels = Vec::with_capacity(WIDTH * HEIGHT);
    for j in 0..HEIGHT {
        let theta = PI * (j as f64 + 0.5) / HEIGHT as f64;
        for i in 0..WIDTH {
            let phi = 2.0 * PI * (i as f64 + 0.5) / WIDTH as f64 - PI;
            let d = [
                theta.sin() * phi.sin(),
                theta.cos(),
                -theta.sin() * phi.cos(),
            ];
            pixels.push(Rgb(radiance(d).map(|c| c as f32)));
        }
    }
    let mut out = Vec::new();
    HdrEncoder::new(&mut out)
        .encode(&pixels, WIDTH, HEIGHT)
        .context("encoding the map as Radiance HDR")?;
    Ok(out)
}
