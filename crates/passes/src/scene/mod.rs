//! The scene model: plain CPU-side data that the renderer uploads and the
//! reference tracer intersects.
//!
//! Everything is flattened to world space when a file is loaded: each glTF
//! mesh primitive placed by a node becomes one [`Mesh`] whose positions and
//! normals are already transformed, so consumers never walk a hierarchy.
//! Instanced meshes are therefore duplicated; that costs memory but keeps the
//! GPU side (one vertex buffer per mesh, no per-instance transforms) and the
//! tracer (one triangle soup) simple. Units are meters, +Y is up and the
//! coordinate system is right-handed, as in glTF.
//!
//! Sources: [`Scene::load`] (`.gltf` with embedded or external data, `.glb`),
//! [`Scene::load_from_slice`], and the project's own scenes compiled into the
//! library, [`Scene::builtin`] (see `assets/README.md`).
//!
//! What is ignored, each with one warning per kind per file: skins (meshes are
//! drawn in their bind pose), morph targets (base shape), animations,
//! extensions other than `KHR_lights_punctual` (including material extensions),
//! material properties other than the base colour, the alpha mode and
//! `doubleSided`, and point and line primitives (only triangles are drawn).
//! `BLEND` materials are loaded as alpha-tested at cutoff 0.5 (this renderer
//! does not blend), with one warning per material. Warnings go to
//! `tracing` and are also kept in [`Scene::warnings`]. A file that *requires*
//! an extension this loader lacks (Draco compression, say), or is not glTF
//! 2.0, is refused with an error that names the extension or the version.

#![warn(missing_docs)]

mod accessor;
mod builtin;
mod error;
mod loader;
mod source;

use std::path::Path;
use std::sync::Arc;

use glam::{Mat4, Quat, Vec2, Vec3, Vec4};

pub use builtin::{builtin_scene_bytes, builtin_sky_hdr, BUILTIN_SCENES};
pub use error::{
    AccessorError, AccessorProblem, BufferProblem, ElementRef, NodeProblem, PrimitiveProblem,
    PrimitiveRef, SceneError,
};

/// An axis-aligned bounding box in world space.
///
/// The empty box ([`Aabb::EMPTY`]) has `min = +inf`, `max = -inf`, so that
/// growing it by any point gives that point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Smallest coordinates.
    pub min: Vec3,
    /// Largest coordinates.
    pub max: Vec3,
}

impl Aabb {
    /// The box containing nothing.
    pub const EMPTY: Aabb = Aabb {
        min: Vec3::INFINITY,
        max: Vec3::NEG_INFINITY,
    };

    /// The smallest box containing all `points` (empty for no points).
    pub fn from_points<'a>(points: impl IntoIterator<Item = &'a Vec3>) -> Aabb {
        points.into_iter().fold(Aabb::EMPTY, |b, p| Aabb {
            min: b.min.min(*p),
            max: b.max.max(*p),
        })
    }

    /// The smallest box containing both boxes.
    pub fn union(self, other: Aabb) -> Aabb {
        Aabb {
            min: self.min.min(other.min),
            max: self.max.max(other.max),
        }
    }

    /// Whether the box contains no point.
    pub fn is_empty(&self) -> bool {
        self.min.cmpgt(self.max).any()
    }

    /// The centre (meaningless for an empty box).
    pub fn center(&self) -> Vec3 {
        (self.min + self.max) * 0.5
    }

    /// Edge lengths (zero for an empty box).
    pub fn size(&self) -> Vec3 {
        if self.is_empty() {
            Vec3::ZERO
        } else {
            self.max - self.min
        }
    }
}

/// A triangle mesh in world space with one material.
#[derive(Debug, Clone)]
pub struct Mesh {
    /// `node name / mesh name`, with `#primitive` appended when the glTF mesh has several.
    pub name: String,
    /// World-space positions (meters).
    pub positions: Vec<Vec3>,
    /// Unit world-space normals, one per position. When the file has none they
    /// are flat (the glTF specification requires flat normals then), which
    /// gives every triangle its own three vertices.
    pub normals: Vec<Vec3>,
    /// Texture coordinates for the material's base colour texture, present
    /// only when that material has a texture (glTF convention: origin top-left).
    pub uvs: Option<Vec<Vec2>>,
    /// Linear RGBA vertex colours (glTF `COLOR_0`; alpha 1 where the file
    /// gives RGB), multiplied with the material's base colour; `None` when
    /// the file has none.
    pub colors: Option<Vec<Vec4>>,
    /// Triangle list; counter-clockwise is the front face in world space
    /// (winding was flipped where a node mirrors its mesh).
    pub indices: Vec<u32>,
    /// Index into [`Scene::materials`].
    pub material: usize,
    /// World-space bounds of `positions`.
    pub bounds: Aabb,
}

impl Mesh {
    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.indices.len() / 3
    }
}

/// A decoded texture image.
#[derive(Debug, Clone)]
pub struct Texture {
    /// The image's name, else its URI, else `image N`.
    pub name: String,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Row-major RGBA8 pixels, top row first. Base colour textures are
    /// sRGB-encoded: sample them through an `_SRGB` format.
    pub rgba8: Vec<u8>,
}

/// How a material's base colour alpha decides what is surface (glTF `alphaMode`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum AlphaMode {
    /// Alpha is ignored: every point of the surface is solid (glTF `OPAQUE`).
    #[default]
    Opaque,
    /// Alpha-tested (glTF `MASK`): a point is solid where its alpha is at
    /// least `cutoff` and absent (it is drawn, casts and occludes nothing)
    /// where the alpha is below it. glTF `BLEND` is loaded as `Mask` at 0.5.
    ///
    /// The alpha at a point is the product of [`Material::base_color`]`.w`,
    /// the interpolated [`Mesh::colors`] alpha (1 without colours) and the
    /// base colour texture's alpha (1 without a texture or without
    /// [`Mesh::uvs`]), sampled bilinearly with REPEAT wrapping and no mipmaps.
    Mask {
        /// Alpha below which the surface is cut out; finite and ≥ 0 (glTF
        /// `alphaCutoff`, 0.5 when the file gives none).
        cutoff: f32,
    },
}

impl AlphaMode {
    /// The cutoff of a masked material, `None` for an opaque one.
    pub fn cutoff(self) -> Option<f32> {
        match self {
            AlphaMode::Opaque => None,
            AlphaMode::Mask { cutoff } => Some(cutoff),
        }
    }
}

/// Surface description: only what shadows and ambient occlusion need to be seen.
#[derive(Debug, Clone)]
pub struct Material {
    /// The material's name, or `material N` (`default` for the glTF default material).
    pub name: String,
    /// Linear RGBA base colour factor, each component in 0..=1.
    pub base_color: Vec4,
    /// Base colour texture, multiplied with `base_color`. `None` also when the
    /// file names a texture that could not be read (a warning says so).
    /// Shared between materials that use the same image.
    pub base_color_texture: Option<Arc<Texture>>,
    /// Whether the alpha cuts the surface out (see [`AlphaMode`]).
    pub alpha: AlphaMode,
    /// glTF `doubleSided`: the back faces are meant to be seen (drawn with the
    /// normal flipped towards the viewer). When `false` a renderer may cull
    /// back faces from the camera; casting shadows and occluding do not
    /// depend on it (a single-sided wall still blocks light from behind).
    pub double_sided: bool,
}

/// What kind of light, and where it is.
#[derive(Debug, Clone, PartialEq)]
pub enum LightKind {
    /// Infinitely far away; `direction` is the unit vector the light travels along.
    Directional {
        /// Unit direction of travel (from the light towards the scene).
        direction: Vec3,
    },
    /// Emits in all directions from `position`.
    Point {
        /// World position.
        position: Vec3,
        /// Distance where the light's influence ends (`None`: unlimited).
        range: Option<f32>,
    },
    /// Emits a cone around `direction`.
    Spot {
        /// World position.
        position: Vec3,
        /// Unit direction of the cone's axis.
        direction: Vec3,
        /// Distance where the light's influence ends (`None`: unlimited).
        range: Option<f32>,
        /// Angle from the axis (radians) within which the light is at full strength.
        inner_cone: f32,
        /// Angle from the axis (radians) beyond which there is no light; at most π/2.
        outer_cone: f32,
    },
}

/// A KHR_lights_punctual light placed in the world.
#[derive(Debug, Clone, PartialEq)]
pub struct Light {
    /// The light's name, or `light N`.
    pub name: String,
    /// Kind and placement.
    pub kind: LightKind,
    /// Linear RGB colour.
    pub color: Vec3,
    /// glTF units: lux for directional lights, candela for point and spot lights.
    pub intensity: f32,
    /// Size of the emitter, for soft shadows; 0 is a hard point (or parallel) light.
    ///
    /// - Point and spot lights: radius of the emitting sphere in meters, from
    ///   the light's `extras`: `{"source_radius": 0.05}`.
    /// - Directional lights: *angular* radius in radians, from
    ///   `extras: {"angular_radius": 0.00465}` (the real sun is about 0.00465).
    ///
    /// Missing extras give 0, as glTF punctual lights are points by definition.
    pub source_radius: f32,
}

/// How a camera projects.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Projection {
    /// Perspective projection.
    Perspective {
        /// Vertical field of view in radians, in (0, π).
        yfov: f32,
        /// Width / height the file asks for, if any (a hint for choosing the image size).
        aspect_ratio: Option<f32>,
        /// Near plane distance, > 0.
        znear: f32,
        /// Far plane distance; `None` means infinite.
        zfar: Option<f32>,
    },
    /// Orthographic projection.
    Orthographic {
        /// Half the view's width in meters, as the file gives it.
        xmag: f32,
        /// Half the view's height in meters.
        ymag: f32,
        /// Near plane distance, ≥ 0.
        znear: f32,
        /// Far plane distance, > `znear`.
        zfar: f32,
    },
}

/// A camera placed in the world. It looks along its local -Z with +Y up (glTF
/// convention); node scale does not affect it.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    /// The camera's name, else its node's name, else `camera N`.
    pub name: String,
    /// World position of the eye.
    pub position: Vec3,
    /// Orientation: maps camera-local axes to world axes.
    pub rotation: Quat,
    /// Lens.
    pub projection: Projection,
}

impl Camera {
    /// A perspective camera at `eye` looking at `target` with world +Y up
    /// (+Z up when looking straight up or down). Near 0.05 m, infinite far.
    pub fn looking_at(name: &str, eye: Vec3, target: Vec3, yfov: f32) -> Camera {
        let forward = (target - eye).normalize_or(Vec3::NEG_Z);
        let up = if forward.cross(Vec3::Y).length_squared() < 1e-8 {
            Vec3::Z
        } else {
            Vec3::Y
        };
        let right = forward.cross(up).normalize();
        let up = right.cross(forward);
        Camera {
            name: name.to_owned(),
            position: eye,
            rotation: Quat::from_mat3(&glam::Mat3::from_cols(right, up, -forward)),
            projection: Projection::Perspective {
                yfov,
                aspect_ratio: None,
                znear: 0.05,
                zfar: None,
            },
        }
    }

    /// A camera that sees all of `bounds` from above and to the side, for files
    /// that bring no camera of their own.
    pub fn framing(bounds: &Aabb) -> Camera {
        let (center, radius) = if bounds.is_empty() {
            (Vec3::ZERO, 1.0)
        } else {
            (bounds.center(), (bounds.size().length() * 0.5).max(1e-3))
        };
        let yfov = 0.8f32;
        let distance = radius / (yfov * 0.5).sin() * 1.1;
        let direction = Vec3::new(0.6, 0.5, 0.8).normalize();
        let mut camera = Camera::looking_at("framing", center + direction * distance, center, yfov);
        if let Projection::Perspective { znear, .. } = &mut camera.projection {
            *znear = (distance - radius).max(distance * 1e-3);
        }
        camera
    }

    /// Unit world direction the camera looks along.
    pub fn forward(&self) -> Vec3 {
        self.rotation * Vec3::NEG_Z
    }

    /// The camera turned by `degrees` about the vertical axis through the
    /// point `distance` ahead of it: one step of an orbit.
    pub fn orbited(&self, degrees: f32, distance: f32) -> Camera {
        let pivot = self.position + self.forward() * distance;
        let turn = glam::Quat::from_rotation_y(degrees.to_radians());
        Camera {
            position: pivot + turn * (self.position - pivot),
            rotation: turn * self.rotation,
            ..self.clone()
        }
    }

    /// World-to-view matrix (right-handed view space: -Z forward, +Y up).
    pub fn view_matrix(&self) -> Mat4 {
        Mat4::from_rotation_translation(self.rotation, self.position).inverse()
    }

    /// View-to-clip matrix for Vulkan: depth 0 at the near plane and 1 at the
    /// far plane (or at infinity), and clip-space Y pointing *down*, so it is
    /// used with an ordinary positive-height viewport and no further flip.
    /// Triangles counter-clockwise as the camera sees them then have positive
    /// area in Vulkan's framebuffer formula: keep
    /// `vk::FrontFace::COUNTER_CLOCKWISE`.
    ///
    /// `aspect` is the image's width / height; the file's `aspect_ratio` is
    /// only a hint for choosing the image size. A non-positive or non-finite
    /// `aspect` is treated as 1.
    pub fn projection_matrix(&self, aspect: f32) -> Mat4 {
        use glam::camera::rh::proj::vulkan;
        let aspect = if aspect.is_finite() && aspect > 0.0 {
            aspect
        } else {
            1.0
        };
        match self.projection {
            Projection::Perspective {
                yfov, znear, zfar, ..
            } => match zfar {
                Some(zfar) => vulkan::perspective(yfov, aspect, znear, zfar),
                None => vulkan::perspective_infinite(yfov, aspect, znear),
            },
            Projection::Orthographic {
                ymag, znear, zfar, ..
            } => {
                // The image's aspect decides the width, as for perspective cameras.
                let xmag = ymag * aspect;
                vulkan::orthographic(-xmag, xmag, -ymag, ymag, znear, zfar)
            }
        }
    }
}

/// A loaded scene, flattened to world space.
#[derive(Debug, Clone, Default)]
pub struct Scene {
    /// The file (or built-in name) it came from.
    pub name: String,
    /// Triangle meshes; empty and zero-area ones are dropped at load.
    pub meshes: Vec<Mesh>,
    /// Materials; [`Mesh::material`] indexes this. A `default` material is
    /// appended when some primitive has none.
    pub materials: Vec<Material>,
    /// Lights, one per node that places one.
    pub lights: Vec<Light>,
    /// Cameras, one per node that places one, in node order.
    pub cameras: Vec<Camera>,
    /// What was ignored or recovered from while loading, one line each.
    pub warnings: Vec<String>,
}

impl Scene {
    /// Moves mesh `mesh`'s vertices (and bounds) by `offset`: the scene as
    /// [`crate::Renderer::set_mesh_transform`] with that translation draws
    /// it, for references of moved objects. Out-of-range meshes are left.
    pub fn translate_mesh(&mut self, mesh: usize, offset: Vec3) {
        let Some(m) = self.meshes.get_mut(mesh) else {
            return;
        };
        for p in &mut m.positions {
            *p += offset;
        }
        m.bounds.min += offset;
        m.bounds.max += offset;
    }

    /// Loads a `.gltf` (data embedded as data URIs or in files beside it) or
    /// `.glb` file. The format is recognised by content, not by extension.
    pub fn load(path: impl AsRef<Path>) -> Result<Scene, SceneError> {
        let path = path.as_ref();
        let file = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|source| SceneError::Io {
            file: file.clone(),
            source,
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        loader::load(&bytes, &file, Some(base))
    }

    /// Loads glTF or GLB from memory. External files cannot be resolved, so
    /// every buffer must be a data URI or the GLB binary chunk; images that
    /// are external files fall back to the base colour with a warning.
    /// `name_for_errors` names the source in errors and becomes [`Scene::name`].
    pub fn load_from_slice(bytes: &[u8], name_for_errors: &str) -> Result<Scene, SceneError> {
        loader::load(bytes, name_for_errors, None)
    }

    /// Loads glTF or GLB from memory, resolving external buffers and images
    /// against the directory `base` (as [`Scene::load`] does against the
    /// file's own directory): for glTF read from an archive or a network
    /// stream whose side files lie elsewhere. `name_for_errors` names the
    /// source in errors and becomes [`Scene::name`].
    pub fn load_from_slice_with_base(
        bytes: &[u8],
        name_for_errors: &str,
        base: &Path,
    ) -> Result<Scene, SceneError> {
        loader::load(bytes, name_for_errors, Some(base))
    }

    /// One of the project's own scenes, compiled into the library so that the
    /// program runs from any directory: `bench`, `room`, `street`, `crevices`,
    /// `demo`, `plaza`, `foliage`, `forest` or `gallery` (see [`BUILTIN_SCENES`] and
    /// `assets/README.md`).
    pub fn builtin(name: &str) -> Result<Scene, SceneError> {
        let bytes = builtin_scene_bytes(name).ok_or_else(|| SceneError::UnknownBuiltin {
            name: name.to_owned(),
        })?;
        Scene::load_from_slice(bytes, name)
    }

    /// A built-in scene if `name_or_path` is one of [`BUILTIN_SCENES`], else
    /// the file at that path. A built-in name wins over a file of that name in
    /// the current directory; write `./bench` to mean the file.
    pub fn from_name_or_path(name_or_path: &str) -> Result<Scene, SceneError> {
        if builtin_scene_bytes(name_or_path).is_some() {
            return Scene::builtin(name_or_path);
        }
        let path = Path::new(name_or_path);
        if !path.exists() {
            return Err(SceneError::NoSuchScene {
                name: name_or_path.to_owned(),
            });
        }
        Scene::load(path)
    }

    /// World-space bounds of all meshes (computed from [`Mesh::bounds`], so
    /// always current; [`Aabb::EMPTY`] when there are no meshes).
    pub fn bounds(&self) -> Aabb {
        self.meshes
            .iter()
            .fold(Aabb::EMPTY, |b, m| b.union(m.bounds))
    }

    /// Total number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.meshes.iter().map(Mesh::triangle_count).sum()
    }
}
