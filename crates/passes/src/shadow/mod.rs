//! Shadow maps for every light type in one atlas.
//!
//! Each frame [`ShadowPlanner::plan`] decides which shadow views exist —
//! cascades for directional lights, one perspective view per spot light,
//! up to six cube faces per point light (faces that cannot reach a visible
//! receiver are skipped, lights whose influence misses the view get none) —
//! asks the [`atlas`] planner for a tile per view sized by its importance on
//! screen, fits the views ([`views`]) to their tiles and culls casters per
//! tile. The frame graph then gets one depth pass per tile ([`render`]) —
//! only for tiles whose content changed, when the atlas is kept across
//! frames ([`cache`]) — and a screen-space resolve ([`resolve`]) whose mask
//! or summed direct light the lighting pass reads.
//! Nothing runs when shadows are off or no light needs a map.

pub mod atlas;
pub mod cache;
pub mod depth_range;
pub mod moments;
pub mod render;
pub mod resolve;
pub mod settings;
pub mod temporal;
pub mod views;

use crate::gpu_scene::GpuScene;
use crate::scene::{Aabb, Camera, Light, LightKind, Projection};
use atlas::{AtlasPlanner, ShadowRequest, Tile};
use glam::{IVec4, Mat4, UVec4, Vec3, Vec4};
use render::TileRender;
use serde::Serialize;
pub use settings::{
    BiasMode, BiasSettings, CascadeFit, CascadeSettings, ContactShadowSettings, MomentKind,
    MomentSettings, ShadowFilter, ShadowSettings, EVSM_MAX_EXPONENT_16, EVSM_MAX_EXPONENT_32,
    MAX_RAYS,
};
use views::{CascadeCamera, CascadeParams, ProjectionKind, ShadowView};

/// `ShadowView` of shaders/common/shadows.glsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuShadowView {
    view_proj: Mat4,
    atlas_rect: Vec4,
    params: Vec4,
    light_axis: Vec4,
    tile: Vec4,
}

/// `ShadowLight` of shaders/common/shadows.glsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuShadowLight {
    info: UVec4,
    splits_lo: Vec4,
    splits_hi: Vec4,
    blend_lo: Vec4,
    blend_hi: Vec4,
    params: Vec4,
    position: Vec4,
    faces_lo: IVec4,
    faces_hi: IVec4,
}

/// The light-space distance (along the view's -Z, as its near and far
/// planes) of the nearest point of any of `casters`' boxes, at least the
/// near plane; the far plane when there is none. Nothing nearer the light
/// can block it, which bounds the PCSS blocker search.
fn nearest_caster_distance<'a>(
    view: &ShadowView,
    casters: impl Iterator<Item = &'a crate::scene::Aabb>,
) -> f32 {
    let nearest = casters
        .flat_map(|b| views::box_corners(b.min, b.max))
        .map(|corner| -view.view.transform_point3(corner).z)
        .fold(f32::INFINITY, f32::min);
    if nearest.is_finite() {
        nearest.clamp(view.near, view.far)
    } else {
        view.far
    }
}

impl GpuShadowLight {
    fn none() -> Self {
        Self {
            faces_lo: IVec4::splat(-1),
            faces_hi: IVec4::splat(-1),
            ..bytemuck::Zeroable::zeroed()
        }
    }
}

const KIND_DIRECTIONAL: u32 = 1;
const KIND_SPOT: u32 = 2;
const KIND_POINT: u32 = 3;

/// One shadow view of the frame, for the stats.
#[derive(Debug, Clone, Serialize)]
pub struct TileStats {
    /// Pass name.
    pub name: String,
    /// Light index.
    pub light: usize,
    /// Tile side in texels.
    pub size: u32,
    /// Draws that survived culling.
    pub draws: usize,
    /// Triangles drawn into the tile.
    pub triangles: u64,
    /// Whether the tile was drawn whole this frame (`false`: the persistent
    /// atlas already held it, or it scrolled; see [`cache`]).
    pub rendered: bool,
    /// Whether it scrolled: the atlas held it shifted by whole texels, so
    /// only the strips it did not hold were drawn.
    pub scrolled: bool,
    /// Texels drawn this frame: the tile's, a scroll's strips', or none.
    pub texels_drawn: u64,
    /// The view's world → clip matrix (column-major), so benchmarks can count
    /// the triangles that really intersect the tile's frustum.
    pub view_proj: [f32; 16],
}

/// What the shadow planner decided this frame.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ShadowStats {
    /// Side of the atlas texture allocated this frame (the smallest power
    /// of two that holds every tile, at most the budget).
    pub atlas_size: u32,
    /// Budget side ([`ShadowSettings::atlas_size`], clamped to the device).
    pub atlas_budget: u32,
    /// Fraction of the budget covered by tiles.
    pub occupancy: f32,
    /// Views whose size was reduced to fit the budget.
    pub scaled_down: usize,
    /// Views that got no tile at all (not even the minimum size fit).
    pub dropped: usize,
    /// View distances the cascades were split over (near, far), if any.
    pub cascade_range: Option<[f32; 2]>,
    /// Tiles drawn whole this frame.
    pub tiles_rendered: usize,
    /// Tiles that scrolled: copied within the atlas, their exposed strips
    /// drawn ([`cache`]).
    pub tiles_scrolled: usize,
    /// Tiles the persistent atlas already held, not rendered ([`cache`]).
    pub tiles_reused: usize,
    /// Texels drawn into the atlas this frame, over every tile.
    pub texels_drawn: u64,
    /// Every tile.
    pub tiles: Vec<TileStats>,
}

/// One frame's shadow work.
#[derive(Debug, Clone, Default)]
pub struct ShadowFrame {
    /// Depth passes to run, in order.
    pub tiles: Vec<TileRender>,
    /// Atlas texture side.
    pub atlas_size: u32,
    /// Views for the resolve pass.
    pub views: Vec<GpuShadowView>,
    /// One entry per light of the frame (lights without maps are `none`).
    pub lights: Vec<GpuShadowLight>,
    /// Stats.
    pub stats: ShadowStats,
    /// Tiles whose moments a filterable map makes this frame (see
    /// [`Self::moment_tiles`]); empty for the other filters.
    pub moment_tiles: Vec<moments::MomentTile>,
}

impl ShadowFrame {
    /// The tiles whose moments must be made this frame: with `all`, every
    /// view's; otherwise those drawn or scrolled this frame (a kept moment
    /// atlas holds the others' moments).
    pub fn moment_tiles(&self, all: bool) -> Vec<moments::MomentTile> {
        let size = self.atlas_size as f32;
        self.views
            .iter()
            .zip(&self.stats.tiles)
            .filter(|(_, stats)| all || stats.rendered || stats.scrolled)
            .map(|(view, stats)| {
                let r = view.atlas_rect * size;
                let texels = |v: f32| v.round() as u32;
                moments::MomentTile {
                    name: stats.name.clone(),
                    rect: [texels(r.x), texels(r.y), texels(r.z), texels(r.w)],
                    params: view.params,
                }
            })
            .collect()
    }

    /// Keeps only the tiles that `cache` says must be drawn into the
    /// persistent atlas this frame (for `scene` as it is now), marking
    /// those that scroll (tiles of at least `scroll_min_triangles`, see
    /// [`ShadowSettings::scroll_min_triangles`]); the stats say which were
    /// reused or scrolled.
    pub fn skip_cached_tiles(
        &mut self,
        cache: &mut cache::TileCache,
        scene: &GpuScene,
        scroll_min_triangles: u64,
    ) {
        use cache::TileUpdate;
        let updates = cache.plan(
            self.atlas_size,
            &self.tiles,
            &scene.draws,
            scroll_min_triangles,
        );
        let tiles = std::mem::take(&mut self.tiles);
        for ((mut tile, stats), update) in tiles.into_iter().zip(&mut self.stats.tiles).zip(updates)
        {
            stats.rendered = update == TileUpdate::Render;
            stats.scrolled = matches!(update, TileUpdate::Scroll(_));
            if let TileUpdate::Scroll(scroll) = update {
                tile.scroll = Some(scroll);
            }
            stats.texels_drawn = match update {
                TileUpdate::Reuse => 0,
                _ => tile
                    .areas()
                    .iter()
                    .map(|a| u64::from(a[2]) * u64::from(a[3]))
                    .sum(),
            };
            if update != TileUpdate::Reuse {
                self.tiles.push(tile);
            }
        }
        let count = |f: fn(&TileStats) -> bool| self.stats.tiles.iter().filter(|t| f(t)).count();
        self.stats.tiles_rendered = count(|t| t.rendered);
        self.stats.tiles_scrolled = count(|t| t.scrolled);
        self.stats.tiles_reused = self.stats.tiles.len() - self.tiles.len();
        self.stats.texels_drawn = self.stats.tiles.iter().map(|t| t.texels_drawn).sum();
    }
}

/// How much of the atlas one light asks for, where it differs from the
/// settings (lights cut from an environment map: a few cascades, tiles
/// sized by their share of the energy).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightShadowBudget {
    /// Cascades of a directional light, clamped to 1 up to the settings' count.
    pub cascades: u32,
    /// Multiplies the importance (screen share) its tiles ask for.
    pub importance: f32,
}

/// Plans shadow views and atlas tiles frame after frame (keeping the
/// atlas planner's hysteresis state).
pub struct ShadowPlanner {
    atlas: AtlasPlanner,
    budget: u32,
    min_tile: u32,
    /// The visible surfaces' (nearest, farthest) view distance from a recent
    /// frame's depth reduction, used when cascades fit the depth range.
    pub visible_range: Option<(f32, f32)>,
    /// Per light (by index), its budget; lights beyond the list ask for
    /// what the settings give.
    pub light_budgets: Vec<LightShadowBudget>,
    /// Each stable cascade's view, by (light, cascade), kept while it
    /// still covers its slice ([`keep_cascade`]).
    kept_cascades: Vec<((usize, usize), ShadowView)>,
    /// The fitted cascade range of recent frames ([`fitted_range`]).
    kept_range: Option<(f32, f32)>,
}

/// The view a stable cascade keeps from earlier frames: `kept` while it
/// still covers the slice's `corners` with `margin` texels (plus half a
/// texel of snapping) to spare, its depth range still holds the scene's
/// `scene` corners (the bounds grow when meshes move), and it matches the
/// `fresh` fit's light basis, texel size and resolution; else the fresh fit.
///
/// A fresh fit follows the camera by whole texels, which changes the view
/// and so redraws (or scrolls) the tile every frame the camera moves; a
/// kept view draws nothing until the slice leaves it. Its texels are the
/// fresh fit's, only their phase differs, so the shadow is as sharp and as
/// stable.
fn keep_cascade(
    kept: &ShadowView,
    fresh: ShadowView,
    corners: &[Vec3; 8],
    scene: &[Vec3; 8],
    margin: f32,
) -> ShadowView {
    let same_fit = kept.kind == ProjectionKind::Orthographic
        && fresh.kind == ProjectionKind::Orthographic
        && kept.view == fresh.view
        && kept.resolution == fresh.resolution
        && kept.texel_scale.to_bits() == fresh.texel_scale.to_bits();
    let limit = 1.0 - 2.0 * (margin + 0.5) / fresh.resolution.max(1) as f32;
    let covers = corners.iter().all(|&p| {
        let clip = kept.view_proj * p.extend(1.0);
        clip.x.abs() <= limit && clip.y.abs() <= limit
    });
    let holds_scene = scene.iter().all(|&p| {
        let depth = views::light_depth(&kept.view, p);
        (kept.near..=kept.far).contains(&depth)
    });
    if same_fit && covers && holds_scene {
        *kept
    } else {
        fresh
    }
}

/// A planned view before it is fitted to its tile.
enum Pending {
    Cascades {
        light: usize,
        dir: Vec3,
        count: u32,
    },
    Spot {
        light: usize,
        position: Vec3,
        direction: Vec3,
        outer: f32,
        range: f32,
    },
    Point {
        light: usize,
        position: Vec3,
        range: f32,
    },
}

fn key(light: usize, sub: usize) -> u64 {
    (light as u64) << 4 | sub as u64
}

/// Camera near/far and the fov, with a finite far.
fn camera_depths(camera: &Camera, scene: &Aabb, max_distance: f32) -> (f32, f32, f32) {
    let (yfov, near, far) = match camera.projection {
        Projection::Perspective {
            yfov, znear, zfar, ..
        } => (yfov, znear, zfar.unwrap_or(f32::INFINITY)),
        Projection::Orthographic { znear, zfar, .. } => {
            (std::f32::consts::FRAC_PI_4, znear.max(0.01), zfar)
        }
    };
    // Nothing beyond the scene's farthest corner can receive a shadow.
    let reach = if scene.is_empty() {
        max_distance
    } else {
        let far_corner = (camera.position - scene.min)
            .abs()
            .max((scene.max - camera.position).abs());
        far_corner.length()
    };
    let far = far.min(max_distance).min(reach).max(near * 2.0);
    (yfov, near.max(1e-3), far)
}

impl ShadowPlanner {
    /// A planner for an atlas budget of `budget`² texels.
    pub fn new(budget: u32, min_tile: u32) -> Result<Self, crate::PassesError> {
        let atlas = AtlasPlanner::new(budget, min_tile).map_err(|e| {
            crate::PassesError::InvalidSetting {
                name: "shadows.atlas_size".into(),
                reason: e.to_string(),
            }
        })?;
        Ok(Self {
            atlas,
            budget,
            min_tile,
            visible_range: None,
            light_budgets: Vec::new(),
            kept_cascades: Vec::new(),
            kept_range: None,
        })
    }

    /// Forgets the fitted cascade range of earlier frames (after a cut:
    /// the next measured range is snapped afresh).
    pub fn forget_fitted_range(&mut self) {
        self.kept_range = None;
    }

    /// The atlas budget side.
    pub fn budget(&self) -> u32 {
        self.budget
    }

    /// The tile floor.
    pub fn min_tile(&self) -> u32 {
        self.min_tile
    }

    /// Plans this frame's shadow views for `lights` seen by `camera` at `size`:
    /// the tiles each light asks for, their places in the atlas, the views
    /// in them, and what each tile draws.
    pub fn plan(
        &mut self,
        lights: &[Light],
        camera: &Camera,
        size: (u32, u32),
        scene: &GpuScene,
        settings: &ShadowSettings,
    ) -> ShadowFrame {
        let seen = SeenBy::new(camera, size, scene, settings);
        let (pending, requests) = self.tile_requests(lights, &seen, scene, settings);
        let plan = self.atlas.plan(&requests);

        let mut frame = ShadowFrame {
            lights: vec![GpuShadowLight::none(); lights.len()],
            ..Default::default()
        };
        let mut placed: Vec<PlacedView> = Vec::new();
        let bias = &settings.bias;
        for p in pending {
            let (light, mut entry) = match p {
                Pending::Cascades { light, dir, count } => {
                    let Some(entry) = self.place_cascades(
                        (light, dir, count),
                        &plan,
                        &seen,
                        scene,
                        settings,
                        &mut placed,
                        &mut frame.stats,
                    ) else {
                        continue;
                    };
                    (light, entry)
                }
                Pending::Spot {
                    light,
                    position,
                    direction,
                    outer,
                    range,
                } => {
                    let Some(tile) = plan.tile(key(light, 0)) else {
                        continue;
                    };
                    let view =
                        views::spot_view(position, direction, outer, range, tile.inner().width);
                    let mut entry = GpuShadowLight::none();
                    entry.info = UVec4::new(placed.len() as u32, 1, KIND_SPOT, 0);
                    entry.params = Vec4::new(range, 0.0, 0.0, 0.0);
                    entry.position = position.extend(0.0);
                    placed.push(PlacedView {
                        name: format!("shadow.light{light}.spot"),
                        light,
                        view: with_near_far_ratio(view, settings.near_far_ratio),
                        tile,
                    });
                    (light, entry)
                }
                Pending::Point {
                    light,
                    position,
                    range,
                } => (
                    light,
                    place_cube_faces((light, position, range), &plan, settings, &mut placed),
                ),
            };
            // Every kind carries the bias and the light's size the same way.
            entry.params = Vec4::new(
                entry.params.x,
                bias.normal_offset,
                bias.constant,
                bias.slope,
            );
            entry.position.w = lights[light].source_radius * settings.light_radius_scale;
            frame.lights[light] = entry;
        }

        // The texture only needs to hold the tiles actually placed.
        let extent = placed
            .iter()
            .map(|p| (p.tile.x + p.tile.size).max(p.tile.y + p.tile.size))
            .max()
            .unwrap_or(0);
        let atlas_size = extent.next_power_of_two().clamp(self.min_tile, self.budget);
        frame.atlas_size = atlas_size;
        let depth_bias = match bias.mode {
            BiasMode::SlopeScaled => (2.0, bias.slope),
            _ => (0.0, 0.0),
        };
        for p in placed {
            add_tile(&mut frame, scene, p, atlas_size, depth_bias);
        }
        frame.stats.atlas_size = atlas_size;
        frame.stats.atlas_budget = self.budget;
        frame.stats.occupancy = plan.occupancy;
        frame.stats.scaled_down = plan.scaled_down;
        frame.stats.dropped = plan.dropped.len();
        frame.stats.tiles_rendered = frame.tiles.len();
        frame.stats.texels_drawn = frame.stats.tiles.iter().map(|t| t.texels_drawn).sum();
        frame
    }

    /// The atlas tiles each light asks for, by importance (its share of the
    /// screen), and what to build in them once placed. Local lights whose
    /// range the camera cannot see ask for none; a point light asks only
    /// for the cube faces that reach visible receivers.
    fn tile_requests(
        &self,
        lights: &[Light],
        seen: &SeenBy,
        scene: &GpuScene,
        settings: &ShadowSettings,
    ) -> (Vec<Pending>, Vec<ShadowRequest>) {
        let mut pending = Vec::new();
        let mut requests = Vec::new();
        let request = |key, importance| ShadowRequest {
            key,
            importance,
            min_size: self.min_tile,
            max_size: self.budget,
        };
        for (i, light) in lights.iter().enumerate() {
            match light.kind {
                LightKind::Directional { direction } => {
                    let (count, importance) = match self.light_budgets.get(i) {
                        Some(b) => (
                            b.cascades.clamp(1, settings.cascades.count),
                            seen.screen * b.importance,
                        ),
                        None => (settings.cascades.count, seen.screen),
                    };
                    for c in 0..count as usize {
                        requests.push(request(key(i, c), importance));
                    }
                    pending.push(Pending::Cascades {
                        light: i,
                        dir: direction,
                        count,
                    });
                }
                LightKind::Spot {
                    position,
                    direction,
                    range,
                    outer_cone,
                    ..
                } => {
                    let Some(range) = seen.local_range(position, range, scene) else {
                        continue;
                    };
                    requests.push(request(key(i, 0), seen.influence(position, range)));
                    pending.push(Pending::Spot {
                        light: i,
                        position,
                        direction,
                        outer: outer_cone,
                        range,
                    });
                }
                LightKind::Point { position, range } => {
                    let Some(range) = seen.local_range(position, range, scene) else {
                        continue;
                    };
                    // Each face covers a quarter of the light's view: half the side.
                    let importance = 0.5 * seen.influence(position, range);
                    let faces = views::cube_face_views(position, range, 64, 0.0);
                    for (f, face) in faces.iter().enumerate() {
                        if views::face_reaches(face, seen.visible.min, seen.visible.max) {
                            requests.push(request(key(i, f), importance));
                        }
                    }
                    pending.push(Pending::Point {
                        light: i,
                        position,
                        range,
                    });
                }
            }
        }
        (pending, requests)
    }

    /// The cascades of directional light `light` (direction `dir`, `count`
    /// cascades) in their placed tiles, each fitted to its slice of the
    /// camera's depth (stable fits kept from frame to frame); `None` when
    /// the first cascade got no tile.
    #[allow(clippy::too_many_arguments)]
    fn place_cascades(
        &mut self,
        (light, dir, count): (usize, Vec3, u32),
        plan: &atlas::AtlasPlan,
        seen: &SeenBy,
        scene: &GpuScene,
        settings: &ShadowSettings,
        placed: &mut Vec<PlacedView>,
        stats: &mut ShadowStats,
    ) -> Option<GpuShadowLight> {
        let tile = plan.tile(key(light, 0))?;
        let params = CascadeParams {
            count,
            lambda: settings.cascades.lambda,
            fit: settings.cascades.fit,
            resolution: tile.inner().width,
            margin_texels: 2.0,
            blend: settings.cascades.blend,
        };
        // Normally zero; stability tests move the fit alone.
        let offset = Vec3::from_array(settings.cascades.fit_offset);
        // Depth-range fitting: split only the depth where surfaces are
        // visible (with a little slack for camera motion since the reduction).
        let (near, far) = match (settings.cascades.depth_range_fit, self.visible_range) {
            (true, Some(visible)) => {
                let limits = (seen.near, seen.far, settings.cascades.max_distance);
                let range = fitted_range(self.kept_range, visible, limits);
                self.kept_range = Some(range);
                range
            }
            _ => (seen.near, seen.far),
        };
        stats.cascade_range = Some([near, far]);
        let cam = CascadeCamera {
            view: seen.view * Mat4::from_translation(-offset),
            yfov: seen.yfov,
            aspect: seen.aspect,
            near,
            far,
            cover_near: seen.near,
        };
        let cascades = views::cascade_views(&cam, dir, scene.bounds.min, scene.bounds.max, &params);
        let mut entry = GpuShadowLight::none();
        entry.info = UVec4::new(placed.len() as u32, 0, KIND_DIRECTIONAL, 0);
        let mut splits = [f32::MAX; 8];
        let mut blends = [f32::MAX; 8];
        for (c, cascade) in cascades.iter().enumerate() {
            // Each cascade gets its own tile; refit when its size differs from cascade 0's.
            let Some(tile) = plan.tile(key(light, c)) else {
                break;
            };
            let mut view = if tile.inner().width == params.resolution {
                cascade.view
            } else {
                let mut p = params;
                p.resolution = tile.inner().width;
                views::cascade_views(&cam, dir, scene.bounds.min, scene.bounds.max, &p)[c].view
            };
            if params.fit == views::FitMode::Stable {
                let fit_near = match c {
                    0 => cascade.split_near.min(cam.cover_near),
                    _ => cascades[c - 1].blend_start.min(cascade.split_near),
                };
                let corners = views::camera_frustum_corners(
                    &cam.view,
                    seen.yfov,
                    seen.aspect,
                    fit_near,
                    cascade.split_far,
                );
                let id = (light, c);
                match self.kept_cascades.iter_mut().find(|(k, _)| *k == id) {
                    Some((_, kept)) => {
                        let bounds = views::box_corners(scene.bounds.min, scene.bounds.max);
                        view = keep_cascade(kept, view, &corners, &bounds, params.margin_texels);
                        *kept = view;
                    }
                    None => self.kept_cascades.push((id, view)),
                }
            }
            splits[c] = cascade.split_far;
            blends[c] = cascade.blend_start;
            placed.push(PlacedView {
                name: format!("shadow.light{light}.cascade{c}"),
                light,
                view,
                tile,
            });
            entry.info.y += 1;
        }
        entry.splits_lo = Vec4::from_slice(&splits[0..4]);
        entry.splits_hi = Vec4::from_slice(&splits[4..8]);
        entry.blend_lo = Vec4::from_slice(&blends[0..4]);
        entry.blend_hi = Vec4::from_slice(&blends[4..8]);
        Some(entry)
    }
}

/// Quarter-octave steps of the fitted cascade range ([`fitted_range`]).
const RANGE_STEP: f32 = 1.189_207_1;

/// The depth range the cascades split for the visible range `(n, f)` that
/// a recent reduction measured, within the view's `(near, far)`: with 5 %
/// slack for the camera's motion since, snapped outward to quarter-octave
/// steps (the near end one step farther out: surfaces come nearer as the
/// camera moves on), and the `kept` range of the frames before while it
/// still holds the slack range and is at most three steps wider at either
/// end. So a moving camera does not move the splits every
/// frame, which would redraw the cascades instead of scrolling them and
/// resample a shadow history. The snapped far end may pass the view's far
/// (which moves with the camera) up to the shadow distance `limit`.
fn fitted_range(
    kept: Option<(f32, f32)>,
    (n, f): (f32, f32),
    (near, far, limit): (f32, f32, f32),
) -> (f32, f32) {
    let lo = (n * 0.95).max(near);
    let hi = (f * 1.05).min(far).max(near * 2.0);
    let wide = RANGE_STEP.powi(3);
    if let Some((kn, kf)) = kept {
        let holds = |k: f32, x: f32| k <= x && k * wide >= x;
        if holds(kn, lo) && holds(hi, kf) {
            return (kn, kf);
        }
    }
    let snap = |x: f32, round: fn(f32) -> f32| RANGE_STEP.powf(round(x.ln() / RANGE_STEP.ln()));
    let kn = snap(lo / RANGE_STEP, f32::floor).max(near);
    (kn, snap(hi, f32::ceil).min(limit.max(hi)).max(kn))
}

/// The camera's side of a frame's shadow plan: its view, depth range and
/// field of view, the visible receivers' bounds, and how many pixels a
/// light's influence covers.
struct SeenBy {
    view: Mat4,
    view_proj: Mat4,
    yfov: f32,
    aspect: f32,
    near: f32,
    far: f32,
    position: Vec3,
    /// Where visible receivers can be: the camera frustum within the scene.
    visible: Aabb,
    /// The screen's longer side in pixels, times the resolution scale.
    screen: f32,
    /// Pixels per unit of tangent at the screen centre: projects angular sizes.
    pixels_per_tangent: f32,
}

impl SeenBy {
    fn new(
        camera: &Camera,
        (w, h): (u32, u32),
        scene: &GpuScene,
        settings: &ShadowSettings,
    ) -> Self {
        let aspect = w as f32 / h.max(1) as f32;
        let (yfov, near, far) =
            camera_depths(camera, &scene.bounds, settings.cascades.max_distance);
        let view = camera.view_matrix();
        let view_proj = glam::camera::rh::proj::vulkan::perspective(yfov, aspect, near, far) * view;
        let corners = views::camera_frustum_corners(&view, yfov, aspect, near, far);
        let frustum_box = Aabb::from_points(corners.iter());
        Self {
            view,
            view_proj,
            yfov,
            aspect,
            near,
            far,
            position: camera.position,
            visible: Aabb {
                min: frustum_box.min.max(scene.bounds.min),
                max: frustum_box.max.min(scene.bounds.max),
            },
            screen: w.max(h) as f32 * settings.resolution_scale,
            pixels_per_tangent: h as f32 / (2.0 * (0.5 * yfov).tan()) * settings.resolution_scale,
        }
    }

    /// The shadow range of a local light at `position` (its `range`, or the
    /// scene's extent from it), `None` where the camera sees nothing of it.
    fn local_range(&self, position: Vec3, range: Option<f32>, scene: &GpuScene) -> Option<f32> {
        let range = views::shadow_range(
            position,
            range.unwrap_or(0.0),
            scene.bounds.min,
            scene.bounds.max,
        );
        let extent = Vec3::splat(range);
        views::aabb_in_view(&self.view_proj, position - extent, position + extent).then_some(range)
    }

    /// Screen pixels a local light's influence covers (its importance).
    fn influence(&self, position: Vec3, range: f32) -> f32 {
        influence_pixels(
            self.position,
            position,
            range,
            self.pixels_per_tangent,
            self.screen,
        )
    }
}

/// A view placed in its atlas tile, named for its pass.
struct PlacedView {
    name: String,
    light: usize,
    view: ShadowView,
    tile: Tile,
}

/// `view` with its near plane at `far / ratio` where a ratio is set.
fn with_near_far_ratio(view: ShadowView, ratio: Option<f32>) -> ShadowView {
    match ratio {
        Some(ratio) => view.with_near(view.far / ratio),
        None => view,
    }
}

/// The cube faces of point light `light` (at `position`, `range`) that got
/// tiles, widened by the filter's guard band; its shadow entry.
fn place_cube_faces(
    (light, position, range): (usize, Vec3, f32),
    plan: &atlas::AtlasPlan,
    settings: &ShadowSettings,
    placed: &mut Vec<PlacedView>,
) -> GpuShadowLight {
    let mut entry = GpuShadowLight::none();
    entry.info = UVec4::new(placed.len() as u32, 0, KIND_POINT, 0);
    entry.params = Vec4::new(range, 0.0, 0.0, 0.0);
    entry.position = position.extend(0.0);
    let mut faces = [-1i32; 6];
    for (f, face_index) in faces.iter_mut().enumerate() {
        let Some(tile) = plan.tile(key(light, f)) else {
            continue;
        };
        // Widened so kernels near face edges read this face's depth
        // rather than being clamped onto other surfaces.
        let guard = resolve::cube_face_guard_texels(settings.filter, settings.filter_radius);
        let view = views::cube_face_views(position, range, tile.inner().width, guard)[f];
        *face_index = placed.len() as i32;
        placed.push(PlacedView {
            name: format!("shadow.light{light}.face{}", FACE_NAMES[f]),
            light,
            view: with_near_far_ratio(view, settings.near_far_ratio),
            tile,
        });
        entry.info.y += 1;
    }
    entry.faces_lo = IVec4::new(faces[0], faces[1], faces[2], faces[3]);
    entry.faces_hi = IVec4::new(faces[4], faces[5], -1, -1);
    entry
}

/// Adds placed view `p` to `frame`: its GPU view (its rectangle in an atlas
/// `atlas_size` texels wide), the draws whose bounds reach it, its stats
/// and its tile pass.
fn add_tile(
    frame: &mut ShadowFrame,
    scene: &GpuScene,
    p: PlacedView,
    atlas_size: u32,
    depth_bias: (f32, f32),
) {
    let PlacedView {
        name,
        light,
        view,
        tile,
    } = p;
    let inner = tile.inner();
    let draws: Vec<usize> = scene
        .draws
        .iter()
        .enumerate()
        .filter(|(_, d)| {
            caster_in_view(
                &view.view_proj,
                &corners_of(&view.view_proj),
                d.bounds.min,
                d.bounds.max,
            )
        })
        .map(|(i, _)| i)
        .collect();
    let triangles = draws
        .iter()
        .map(|&i| u64::from(scene.draws[i].index_count / 3))
        .sum();
    let axis = match view.kind {
        ProjectionKind::Orthographic | ProjectionKind::Perspective => {
            // The view looks along its -Z axis.
            -view
                .view
                .inverse()
                .z_axis
                .truncate()
                .normalize_or(Vec3::NEG_Y)
        }
    };
    let nearest_caster =
        nearest_caster_distance(&view, draws.iter().map(|&i| &scene.draws[i].bounds));
    frame.views.push(GpuShadowView {
        view_proj: view.view_proj,
        atlas_rect: Vec4::from(tile.uv_rect(atlas_size)),
        params: Vec4::new(
            view.texel_scale,
            if view.kind == ProjectionKind::Orthographic {
                1.0
            } else {
                0.0
            },
            view.near,
            view.far,
        ),
        light_axis: axis.extend(nearest_caster),
        // z: texels beyond the owned region the taps may read (cube
        // faces); w: the widest kernel the tile supports there.
        tile: Vec4::new(
            inner.width as f32,
            inner.height as f32,
            view.guard_texels,
            if view.guard_texels > 0.0 {
                (view.guard_texels - 1.5).max(1.0)
            } else {
                resolve::MAX_KERNEL_TEXELS
            },
        ),
    });
    frame.stats.tiles.push(TileStats {
        name: name.clone(),
        light,
        size: tile.size,
        draws: draws.len(),
        triangles,
        view_proj: view.view_proj.to_cols_array(),
        rendered: true,
        scrolled: false,
        texels_drawn: u64::from(inner.width) * u64::from(inner.height),
    });
    frame.tiles.push(TileRender {
        name,
        view_proj: view.view_proj,
        rect: [inner.x, inner.y, inner.width, inner.height],
        draws,
        depth_bias,
        scroll: None,
    });
}

/// World corners of the frustum of `view_proj` (Vulkan depth 0..1).
fn corners_of(view_proj: &Mat4) -> [Vec3; 8] {
    let inverse = view_proj.inverse();
    std::array::from_fn(|i| {
        let ndc = Vec4::new(
            if i & 1 == 0 { -1.0 } else { 1.0 },
            if i & 2 == 0 { -1.0 } else { 1.0 },
            if i & 4 == 0 { 0.0 } else { 1.0 },
            1.0,
        );
        let p = inverse * ndc;
        p.truncate() / p.w
    })
}

/// Whether a caster's box can intersect a shadow view's frustum: the box is
/// not entirely outside one frustum plane, and the frustum is not entirely
/// outside one face of the box. The second test removes the boxes that the
/// plane test alone keeps near the frustum's edges and corners.
fn caster_in_view(view_proj: &Mat4, corners: &[Vec3; 8], min: Vec3, max: Vec3) -> bool {
    if !views::aabb_in_view(view_proj, min, max) {
        return false;
    }
    (0..3).all(|axis| {
        let below = corners.iter().all(|c| c[axis] < min[axis]);
        let above = corners.iter().all(|c| c[axis] > max[axis]);
        !below && !above
    })
}

/// Triangles of `scene` that intersect the frustum of `view_proj` (none of
/// the frustum's planes has all three vertices outside): what exact,
/// per-triangle culling would draw. Benchmarks compare it with the drawn count.
pub fn triangles_in_view(scene: &crate::scene::Scene, view_proj: &Mat4) -> u64 {
    let planes = views::frustum_planes(view_proj);
    let mut count = 0;
    for mesh in &scene.meshes {
        for tri in mesh.indices.chunks_exact(3) {
            let v: Vec<Vec4> = tri
                .iter()
                .map(|&i| {
                    mesh.positions
                        .get(i as usize)
                        .copied()
                        .unwrap_or_default()
                        .extend(1.0)
                })
                .collect();
            if !planes.iter().any(|p| v.iter().all(|v| p.dot(*v) < 0.0)) {
                count += 1;
            }
        }
    }
    count
}

/// Cube face names in view order.
const FACE_NAMES: [&str; 6] = ["+x", "-x", "+y", "-y", "+z", "-z"];

/// Screen size in pixels of a light's sphere of influence, at most `screen`
/// (the screen's larger side, scaled): a map finer than the screen samples
/// it would be wasted. The camera inside the sphere gets `screen`.
fn influence_pixels(
    eye: Vec3,
    center: Vec3,
    radius: f32,
    pixels_per_tangent: f32,
    screen: f32,
) -> f32 {
    let distance = eye.distance(center);
    if distance <= radius {
        return screen;
    }
    let angular_radius = (radius / distance).asin();
    (2.0 * angular_radius.tan() * pixels_per_tangent).min(screen)
}

#[cfg(test)]
mod tests {
    use super::*;
    use views::{camera_frustum_corners, cascade_views, CascadeCamera, CascadeParams};

    #[test]
    fn the_nearest_caster_bounds_the_blocker_search() {
        // A spot 10 m above the ground looking down: distances along its axis.
        let view = views::spot_view(Vec3::new(0.0, 10.0, 0.0), Vec3::NEG_Y, 0.5, 20.0, 256);
        let boxed = |lo: [f32; 3], hi: [f32; 3]| crate::scene::Aabb {
            min: Vec3::from(lo),
            max: Vec3::from(hi),
        };
        let ground = boxed([-5.0, -0.1, -5.0], [5.0, 0.0, 5.0]);
        let post = boxed([1.0, 0.0, 1.0], [1.2, 1.5, 1.2]);
        let near = |boxes: &[crate::scene::Aabb]| nearest_caster_distance(&view, boxes.iter());
        assert!((near(&[ground]) - 10.0).abs() < 1e-4);
        assert!((near(&[ground, post]) - 8.5).abs() < 1e-4);
        // Nothing nearer than the near plane, nothing at all: the far plane.
        let lamp = boxed([-0.2, 9.9, -0.2], [0.2, 10.5, 0.2]);
        assert_eq!(near(&[lamp, ground]), view.near);
        assert_eq!(near(&[]), view.far);
    }

    fn camera(position: Vec3) -> CascadeCamera {
        CascadeCamera {
            view: glam::camera::rh::view::look_to_mat4(position, Vec3::NEG_Z, Vec3::Y),
            yfov: 1.0,
            aspect: 16.0 / 9.0,
            near: 0.1,
            far: 60.0,
            cover_near: 0.1,
        }
    }

    /// The first cascade of `camera` and its slice's corners.
    fn first_cascade(camera: &CascadeCamera, resolution: u32) -> (ShadowView, [Vec3; 8]) {
        let params = CascadeParams {
            resolution,
            ..CascadeParams::default()
        };
        let sun = Vec3::new(0.3, -1.0, 0.2);
        let (min, max) = (Vec3::splat(-100.0), Vec3::splat(100.0));
        let c = cascade_views(camera, sun, min, max, &params)[0];
        let corners = camera_frustum_corners(
            &camera.view,
            camera.yfov,
            camera.aspect,
            c.split_near,
            c.split_far,
        );
        (c.view, corners)
    }

    /// A kept cascade stays while its slice fits inside it; the fresh fit
    /// takes over once the slice leaves, or when the texel size changes.
    #[test]
    fn a_cascade_keeps_its_view_while_the_slice_fits() {
        let (kept, _) = first_cascade(&camera(Vec3::ZERO), 1024);
        let (fresh, corners) = first_cascade(&camera(Vec3::new(0.3, 0.0, -0.2)), 1024);
        assert_ne!(fresh.view_proj, kept.view_proj, "the fresh fit moved");
        let scene = views::box_corners(Vec3::splat(-100.0), Vec3::splat(100.0));
        assert_eq!(keep_cascade(&kept, fresh, &corners, &scene, 2.0), kept);
        // A scene grown past the kept depth range: fitted again.
        let grown = views::box_corners(Vec3::splat(-100.0), Vec3::splat(300.0));
        assert_eq!(keep_cascade(&kept, fresh, &corners, &grown, 2.0), fresh);

        let (fresh, corners) = first_cascade(&camera(Vec3::new(40.0, 0.0, 0.0)), 1024);
        assert_eq!(keep_cascade(&kept, fresh, &corners, &scene, 2.0), fresh);

        let (fresh, corners) = first_cascade(&camera(Vec3::ZERO), 512);
        assert_eq!(keep_cascade(&kept, fresh, &corners, &scene, 2.0), fresh);
    }
}
