//! Shadows at contacts (issue 20): where a caster meets its receiver, a
//! shadow map's texels and its bias detach or blur the shadow, and contact
//! shadows are meant to restore it. This module finds the contact pixels of
//! a captured frame and scores a light's hard visibility there against the
//! reference tracer.

use crate::accuracy::{capture, view_settings, SHADOW_SIZE, SHADOW_TARGETS};
use glam::Vec3;
use penumbra_device::Gpu;
use penumbra_passes::ao::AoSettings;
use penumbra_passes::scene::Scene;
use penumbra_passes::shadow::ShadowSettings;
use penumbra_passes::{FrameCapture, Renderer};
use penumbra_reference::{Reference, Request};

/// Pixels within this many pixels of a contact crease are contact pixels.
pub const CONTACT_RADIUS_PX: i32 = 4;

/// Normals of the two sides of a crease differ by more than this angle
/// (cosine): 30°.
const CREASE_COS: f32 = 0.866;

/// Two neighbouring pixels belong to one surface patch, not to both sides of
/// a silhouette, when their points lie within this many pixel footprints.
const TOUCHING_FOOTPRINTS: f32 = 3.0;

/// Per pixel, whether it lies within [`CONTACT_RADIUS_PX`] of a concave
/// crease: two neighbouring surface pixels whose normals differ by more than
/// 30°, whose points touch (no depth jump between them), and each of which
/// lies above the other's tangent plane, as where a box stands on the floor.
/// Convex edges (a box's top rim) and silhouettes are not contacts.
pub fn contact_zone(frame: &FrameCapture) -> Vec<bool> {
    let (w, h) = (frame.width as i32, frame.height as i32);
    let normals = frame.normal.as_ref().expect("the capture has normals");
    let points: Vec<Option<Vec3>> = (0..w * h)
        .map(|i| frame.world_position((i % w) as u32, (i / w) as u32))
        .collect();
    // The camera's position: clip (0, 0, 1, 0) lies on the eye plane and
    // on the central ray.
    let inv = frame.view_proj.inverse();
    let eye_h = inv * glam::Vec4::new(0.0, 0.0, 1.0, 0.0);
    let eye = eye_h.truncate() / eye_h.w;
    // World size of a pixel at unit distance, from two neighbouring ndc rays.
    let a = inv.project_point3(Vec3::new(0.0, 0.0, 0.5));
    let b = inv.project_point3(Vec3::new(2.0 / h as f32, 0.0, 0.5));
    let per_distance = (b - a).length() / (a - eye).length();
    let concave = |i: usize, j: usize| -> bool {
        let (Some(p), Some(q)) = (points[i], points[j]) else {
            return false;
        };
        let (n, m) = (normals[i], normals[j]);
        let footprint = per_distance * (p - eye).length();
        n.dot(m) < CREASE_COS
            && (q - p).length() < TOUCHING_FOOTPRINTS * footprint
            && (q - p).dot(n) > 0.0
            && (p - q).dot(m) > 0.0
    };
    let mut crease = vec![false; (w * h) as usize];
    for y in 0..h {
        for x in 0..w {
            let i = (y * w + x) as usize;
            for (dx, dy) in [(1, 0), (0, 1)] {
                if x + dx < w && y + dy < h {
                    let j = ((y + dy) * w + x + dx) as usize;
                    if concave(i, j) {
                        crease[i] = true;
                        crease[j] = true;
                    }
                }
            }
        }
    }
    let r = CONTACT_RADIUS_PX;
    (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            points[i as usize].is_some()
                && (-r..=r).any(|dy| {
                    (-r..=r).any(|dx| {
                        let (u, v) = (x + dx, y + dy);
                        dx * dx + dy * dy <= r * r
                            && (0..w).contains(&u)
                            && (0..h).contains(&v)
                            && crease[(v * w + u) as usize]
                    })
                })
        })
        .collect()
}

/// How one configuration's visibility (lit above one half) fares against
/// the exact hard shadow.
#[derive(Debug, Clone, Copy, Default)]
pub struct Tally {
    /// Contact-zone receivers misclassified.
    pub zone_wrong: usize,
    /// Contact-zone receivers lit where the truth is shadowed (leaks: the
    /// detached shadow at a caster's base).
    pub zone_leaks: usize,
    /// Contact-zone receivers shadowed where the truth is lit.
    pub zone_false: usize,
    /// Receivers elsewhere misclassified.
    pub other_wrong: usize,
}

/// One light seen from one camera, scored for several configurations.
#[derive(Debug, Clone)]
pub struct ContactReport {
    /// Scene, camera and light.
    pub view: String,
    /// Lit receivers (facing the light, within reach) in the contact zone.
    pub zone_receivers: usize,
    /// Of those, the ones the truth shadows.
    pub zone_shadowed: usize,
    /// Lit receivers elsewhere.
    pub other_receivers: usize,
    /// One per configuration, in the order given.
    pub tallies: Vec<Tally>,
}

impl ContactReport {
    /// Configuration `k`'s misclassified fraction of the contact zone.
    pub fn zone_fraction(&self, k: usize) -> f64 {
        self.tallies[k].zone_wrong as f64 / self.zone_receivers.max(1) as f64
    }

    /// Configuration `k`'s misclassified fraction elsewhere.
    pub fn other_fraction(&self, k: usize) -> f64 {
        self.tallies[k].other_wrong as f64 / self.other_receivers.max(1) as f64
    }

    /// One line: the zone's and the rest's fractions per configuration.
    pub fn line(&self) -> String {
        let per: Vec<String> = (0..self.tallies.len())
            .map(|k| {
                format!(
                    "[{:.4} ({} leaks) | {:.4}]",
                    self.zone_fraction(k),
                    self.tallies[k].zone_leaks,
                    self.other_fraction(k)
                )
            })
            .collect();
        format!(
            "{}: zone {} px ({} shadowed), other {} px: {}",
            self.view,
            self.zone_receivers,
            self.zone_shadowed,
            self.other_receivers,
            per.join(" ")
        )
    }
}

/// Scores each of `configs` (shadow settings at the sweep's shadow size, no
/// AO) against the exact hard shadow of every light of every camera of
/// `scene`, in and out of the contact zone.
pub fn contact_reports(gpu: &Gpu, scene: &Scene, configs: &[ShadowSettings]) -> Vec<ContactReport> {
    let mut renderer = Renderer::new(gpu, scene).unwrap();
    let reference = Reference::new(scene).unwrap();
    let mut out = Vec::new();
    for camera in 0..scene.cameras.len() {
        let captures: Vec<FrameCapture> = configs
            .iter()
            .map(|shadows| {
                let mut settings =
                    view_settings(SHADOW_SIZE, shadows.filter, AoSettings::default());
                settings.shadows = *shadows;
                capture(
                    gpu,
                    &mut renderer,
                    scene,
                    camera,
                    &settings,
                    &SHADOW_TARGETS,
                )
            })
            .collect();
        let surface = &captures[0];
        let maps = reference.evaluate(surface, &Request::hard()).unwrap();
        let exact = maps.hard.as_ref().unwrap();
        let zone = contact_zone(surface);
        let lit = |v: f32| v > 0.5;
        for (light, l) in scene.lights.iter().enumerate() {
            let mut report = ContactReport {
                view: format!("{} camera {camera} `{}`", scene.name, l.name),
                zone_receivers: 0,
                zone_shadowed: 0,
                other_receivers: 0,
                tallies: vec![Tally::default(); configs.len()],
            };
            for i in 0..zone.len() {
                if !(maps.foreground[i] && maps.receives[light][i]) {
                    continue;
                }
                let truth = lit(exact[light][i]);
                if zone[i] {
                    report.zone_receivers += 1;
                    report.zone_shadowed += usize::from(!truth);
                } else {
                    report.other_receivers += 1;
                }
                for (tally, c) in report.tallies.iter_mut().zip(&captures) {
                    let mine = lit(c.shadow_visibility.as_ref().unwrap()[light][i]);
                    let wrong = usize::from(mine != truth);
                    if zone[i] {
                        tally.zone_wrong += wrong;
                        tally.zone_leaks += usize::from(mine && !truth);
                        tally.zone_false += usize::from(!mine && truth);
                    } else {
                        tally.other_wrong += wrong;
                    }
                }
            }
            out.push(report);
        }
    }
    out
}
