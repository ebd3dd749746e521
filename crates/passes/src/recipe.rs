//! Capture recipes: everything a frame capture depends on, in one small,
//! versioned, human-readable JSON file, so that a capture can be reproduced
//! exactly (`penumbra render --recipe FILE`), saved from a command line or
//! from the viewer, and pinned by a regression runner.
//!
//! ```json
//! {
//!   "version": 1,
//!   "scene": "bench",
//!   "camera": { "index": 0 },
//!   "frames": 1,
//!   "views": ["lit", "visibility0"],
//!   "settings": { "width": 256, "height": 144, ... }
//! }
//! ```
//!
//! - `scene`: a built-in name (`bench`, `room`, ...) or a `.gltf`/`.glb`
//!   path; a relative path is resolved against the recipe file's folder, so
//!   a folder of recipes and scenes can move as a whole.
//! - `camera`: `{"index": N}` (the scene's camera N; index 0 of a scene
//!   without cameras frames it automatically, as the CLI does), or an
//!   explicit `{"pose": {...}}` (position, rotation quaternion xyzw,
//!   vertical field of view in radians, near and far planes) or
//!   `{"orthographic": {...}}`, which is what the viewer saves.
//! - `frames`: frames rendered per view, the last one captured (default 1;
//!   depth-range fitted cascades need a few).
//! - `views`: what to capture, by stable name ([`RecipeView::name`]):
//!   `lit`, `cascades`, `atlas`, `visibility<light>`, `ao`, `bent-normals`.
//! - `settings`: every [`RenderSettings`] field, size included. Its
//!   `debug_view` must be `null`: `views` decides it per capture.
//!
//! Reading is strict, because a recipe that silently means something else
//! pins the wrong image: unknown fields anywhere (also inside `settings`)
//! and other versions than [`RECIPE_VERSION`] are refused, and every error
//! names the file and the element (its field path and line:column).
//! serde's own `deny_unknown_fields` would need the attribute on every
//! settings type; instead the parsed document is compared with the
//! re-serialized recipe, and a key that did not survive is unknown.

use crate::scene::{Camera, Projection, Scene, SceneError, BUILTIN_SCENES};
use crate::{CaptureTarget, DebugView, PassesError, RenderSettings, Renderer};
use glam::{Quat, Vec3};
use penumbra_device::Gpu;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use serde_json::Value;
use std::fmt;
use std::path::{Path, PathBuf};

/// The recipe format version this library reads and writes.
pub const RECIPE_VERSION: u32 = 1;

/// Everything a capture depends on (see the module docs for the format).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Recipe {
    /// Format version; [`RECIPE_VERSION`].
    pub version: u32,
    /// A built-in scene name or a `.gltf`/`.glb` path (relative paths are
    /// resolved against the recipe file's folder).
    pub scene: String,
    /// Which camera, or an explicit pose.
    pub camera: RecipeCamera,
    /// Frames rendered per view; the last one is captured.
    #[serde(default = "one_frame")]
    pub frames: u32,
    /// What to capture, in order.
    pub views: Vec<RecipeView>,
    /// Every render setting, size included (`debug_view` is set per view).
    pub settings: RenderSettings,
    /// The file (or name) the recipe was read from, to name it in errors;
    /// not part of the file.
    #[serde(skip)]
    pub origin: Option<String>,
}

fn one_frame() -> u32 {
    1
}

/// Two recipes are equal when they capture the same thing: where they were
/// read from does not count.
impl PartialEq for Recipe {
    fn eq(&self, other: &Self) -> bool {
        self.version == other.version
            && self.scene == other.scene
            && self.camera == other.camera
            && self.frames == other.frames
            && self.views == other.views
            && self.settings == other.settings
    }
}

/// The camera of a recipe.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum RecipeCamera {
    /// The scene's camera of this index (`{"index": 0}`).
    Index(usize),
    /// A perspective camera placed explicitly (`{"pose": {...}}`).
    Pose {
        /// World position of the eye.
        position: [f32; 3],
        /// Orientation as a unit quaternion (x, y, z, w) mapping camera
        /// axes (looking along -Z, +Y up) to world axes.
        rotation: [f32; 4],
        /// Vertical field of view in radians, in (0, π).
        yfov: f32,
        /// Near plane distance (> 0; default 0.05).
        #[serde(default = "default_znear")]
        znear: f32,
        /// Far plane distance; `None` (or absent) for an infinite far plane.
        #[serde(default)]
        zfar: Option<f32>,
    },
    /// An orthographic camera placed explicitly (`{"orthographic": {...}}`).
    Orthographic {
        /// World position of the eye.
        position: [f32; 3],
        /// Orientation as a unit quaternion (x, y, z, w).
        rotation: [f32; 4],
        /// Half the view's height in meters (the width follows the image's aspect).
        ymag: f32,
        /// Near plane distance (≥ 0).
        znear: f32,
        /// Far plane distance (> `znear`).
        zfar: f32,
    },
}

fn default_znear() -> f32 {
    0.05
}

impl RecipeCamera {
    /// The explicit form of `camera` ([`RecipeCamera::Pose`] or
    /// [`RecipeCamera::Orthographic`]) that reproduces it exactly.
    pub fn from_camera(camera: &Camera) -> RecipeCamera {
        let position = camera.position.to_array();
        let rotation = camera.rotation.to_array();
        match camera.projection {
            Projection::Perspective {
                yfov, znear, zfar, ..
            } => RecipeCamera::Pose {
                position,
                rotation,
                yfov,
                znear,
                zfar,
            },
            Projection::Orthographic {
                ymag, znear, zfar, ..
            } => RecipeCamera::Orthographic {
                position,
                rotation,
                ymag,
                znear,
                zfar,
            },
        }
    }

    /// The camera this names in `scene`; `file` names the recipe in errors.
    pub fn resolve(&self, scene: &Scene, file: &str) -> Result<Camera, RecipeError> {
        let bad = |reason: String| RecipeError::BadCamera {
            file: file.to_owned(),
            reason,
        };
        let rotation = |q: [f32; 4]| -> Result<Quat, RecipeError> {
            let quat = Quat::from_array(q);
            let length = quat.length();
            if !(length.is_finite() && length > 1e-6) {
                return Err(bad(format!("rotation {q:?} is not a usable quaternion")));
            }
            // A hand-edited quaternion may be slightly off; a saved one is
            // used bit for bit so the capture reproduces exactly.
            Ok(if (length - 1.0).abs() > 1e-4 {
                quat / length
            } else {
                quat
            })
        };
        let position = |p: [f32; 3]| -> Result<Vec3, RecipeError> {
            if p.iter().all(|c| c.is_finite()) {
                Ok(Vec3::from_array(p))
            } else {
                Err(bad(format!("position {p:?} is not finite")))
            }
        };
        match *self {
            RecipeCamera::Index(index) => match scene.cameras.get(index) {
                Some(c) => Ok(c.clone()),
                None if index == 0 && scene.cameras.is_empty() => {
                    Ok(Camera::framing(&scene.bounds()))
                }
                None => Err(RecipeError::CameraIndex {
                    file: file.to_owned(),
                    scene: scene.name.clone(),
                    index,
                    count: scene.cameras.len(),
                }),
            },
            RecipeCamera::Pose {
                position: p,
                rotation: r,
                yfov,
                znear,
                zfar,
            } => {
                if !(yfov > 0.0 && yfov < std::f32::consts::PI) {
                    return Err(bad(format!("yfov {yfov} is not in (0, π) radians")));
                }
                if !(znear.is_finite() && znear > 0.0) {
                    return Err(bad(format!("znear {znear} must be positive")));
                }
                if let Some(far) = zfar {
                    if !(far.is_finite() && far > znear) {
                        return Err(bad(format!("zfar {far} must be beyond znear {znear}")));
                    }
                }
                Ok(Camera {
                    name: "recipe pose".into(),
                    position: position(p)?,
                    rotation: rotation(r)?,
                    projection: Projection::Perspective {
                        yfov,
                        aspect_ratio: None,
                        znear,
                        zfar,
                    },
                })
            }
            RecipeCamera::Orthographic {
                position: p,
                rotation: r,
                ymag,
                znear,
                zfar,
            } => {
                if !(ymag.is_finite() && ymag > 0.0) {
                    return Err(bad(format!("ymag {ymag} must be positive")));
                }
                if !(znear.is_finite() && znear >= 0.0 && zfar.is_finite() && zfar > znear) {
                    return Err(bad(format!(
                        "znear {znear} and zfar {zfar} must satisfy 0 <= znear < zfar"
                    )));
                }
                Ok(Camera {
                    name: "recipe orthographic".into(),
                    position: position(p)?,
                    rotation: rotation(r)?,
                    projection: Projection::Orthographic {
                        xmag: ymag,
                        ymag,
                        znear,
                        zfar,
                    },
                })
            }
        }
    }
}

/// What one capture of a recipe shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RecipeView {
    /// The lit, tonemapped image.
    Lit,
    /// A debug view instead of the lit image.
    Debug(DebugView),
}

impl RecipeView {
    /// The stable name used in recipes and output file names: `lit`,
    /// `cascades`, `atlas`, `visibility<light>` (e.g. `visibility0`), `ao`,
    /// `bent-normals`.
    pub fn name(&self) -> String {
        match self {
            RecipeView::Lit => "lit".into(),
            RecipeView::Debug(DebugView::Visibility { light }) => format!("visibility{light}"),
            RecipeView::Debug(view) => view.name().into(),
        }
    }

    /// Parses [`Self::name`].
    pub fn from_name(name: &str) -> Option<RecipeView> {
        if name == "lit" {
            return Some(RecipeView::Lit);
        }
        if let Some(light) = name.strip_prefix("visibility") {
            // Digits only: `visibility` alone or `visibility-1` is no view.
            if light.is_empty() || !light.bytes().all(|b| b.is_ascii_digit()) {
                return None;
            }
            return light
                .parse()
                .ok()
                .map(|light| RecipeView::Debug(DebugView::Visibility { light }));
        }
        match name {
            "cascades" | "atlas" | "ao" | "bent-normals" | "light-lists" => {
                DebugView::from_name(name, 0).map(RecipeView::Debug)
            }
            _ => None,
        }
    }

    /// The renderer's `settings.debug_view` for this view.
    pub fn debug_view(&self) -> Option<DebugView> {
        match self {
            RecipeView::Lit => None,
            RecipeView::Debug(v) => Some(*v),
        }
    }

    /// The view that shows `debug_view` (`None`: the lit image).
    pub fn from_debug_view(debug_view: Option<DebugView>) -> RecipeView {
        debug_view.map_or(RecipeView::Lit, RecipeView::Debug)
    }
}

impl fmt::Display for RecipeView {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.name())
    }
}

impl Serialize for RecipeView {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(&self.name())
    }
}

impl<'de> Deserialize<'de> for RecipeView {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let name = String::deserialize(deserializer)?;
        RecipeView::from_name(&name).ok_or_else(|| {
            serde::de::Error::custom(format!(
                "unknown view `{name}` (views: lit, cascades, atlas, visibility<light> \
                 e.g. visibility0, ao, bent-normals)"
            ))
        })
    }
}

/// One captured view of a recipe: the display image as RGBA8 (sRGB).
#[derive(Debug, Clone, PartialEq)]
pub struct ViewCapture {
    /// The view's name ([`RecipeView::name`]).
    pub view: String,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Row-major RGBA8 pixels, top row first.
    pub rgba: Vec<u8>,
}

/// Why a recipe could not be read, written or rendered. Every variant names
/// the recipe file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecipeError {
    /// The file could not be read or written.
    #[error("{file}: cannot {action} the recipe: {error}")]
    Io {
        /// The recipe file.
        file: String,
        /// `read` or `write`.
        action: &'static str,
        /// The operating system's reason (in the message, so not also a
        /// `source()`: a report would print it twice).
        error: std::io::Error,
    },
    /// The file is not well-formed JSON.
    #[error("{file}:{line}:{column}: not valid JSON: {message}")]
    Syntax {
        /// The recipe file.
        file: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// The parser's message.
        message: String,
    },
    /// The file's `version` is not [`RECIPE_VERSION`].
    #[error("{file}: `version`: recipe version {found} is not supported; this Penumbra reads version {RECIPE_VERSION}")]
    Version {
        /// The recipe file.
        file: String,
        /// The version the file gives, as written (or `missing`).
        found: String,
    },
    /// An element has the wrong type or value, or a required field is missing.
    #[error("{file}:{line}:{column}: `{path}`: {message}")]
    Invalid {
        /// The recipe file.
        file: String,
        /// The element's field path, e.g. `settings.shadows.filter`.
        path: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What is wrong.
        message: String,
    },
    /// A field the format does not have (a typo, or a newer format).
    #[error("{file}:{line}:{column}: `{path}`: unknown field")]
    UnknownField {
        /// The recipe file.
        file: String,
        /// The unknown field's path, e.g. `settings.shadows.atlas_sise`.
        path: String,
        /// 1-based line of its key.
        line: usize,
        /// 1-based column of its key.
        column: usize,
    },
    /// The recipe captures nothing, or one view twice.
    #[error("{file}: `views`: {reason}")]
    Views {
        /// The recipe file.
        file: String,
        /// What is wrong.
        reason: String,
    },
    /// `settings.debug_view` is set: the views decide it.
    #[error("{file}: `settings.debug_view`: must be null; list the view in `views` instead")]
    DebugViewInSettings {
        /// The recipe file.
        file: String,
    },
    /// The scene could not be loaded.
    #[error("{file}: `scene` {scene:?}: {error}")]
    Scene {
        /// The recipe file.
        file: String,
        /// The recipe's `scene`.
        scene: String,
        /// The loader's error (boxed: it is large; in the message).
        error: Box<SceneError>,
    },
    /// `camera.index` is past the scene's cameras.
    #[error("{file}: `camera.index`: camera {index} does not exist: scene `{scene}` has {count} camera(s)")]
    CameraIndex {
        /// The recipe file.
        file: String,
        /// The scene's name.
        scene: String,
        /// The index the recipe asks for.
        index: usize,
        /// How many cameras the scene has.
        count: usize,
    },
    /// An explicit camera is unusable.
    #[error("{file}: `camera`: {reason}")]
    BadCamera {
        /// The recipe file.
        file: String,
        /// What is wrong.
        reason: String,
    },
    /// Rendering a view failed (e.g. a debug view whose input the settings
    /// do not produce, or an impossible setting).
    #[error("{file}: view `{view}`: {error}")]
    Render {
        /// The recipe file.
        file: String,
        /// The view's name.
        view: String,
        /// The renderer's error (boxed: it is large; in the message).
        error: Box<PassesError>,
    },
}

impl Recipe {
    /// A recipe of the current format. `settings.debug_view` is cleared:
    /// `views` decides it per capture.
    pub fn new(
        scene: impl Into<String>,
        camera: RecipeCamera,
        settings: RenderSettings,
        views: Vec<RecipeView>,
    ) -> Recipe {
        Recipe {
            version: RECIPE_VERSION,
            scene: scene.into(),
            camera,
            frames: 1,
            views,
            settings: RenderSettings {
                debug_view: None,
                ..settings
            },
            origin: None,
        }
    }

    /// The name errors give this recipe: its file, or `recipe`.
    pub fn file_name(&self) -> &str {
        self.origin.as_deref().unwrap_or("recipe")
    }

    /// Reads and checks a recipe file.
    pub fn load(path: &Path) -> Result<Recipe, RecipeError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|error| RecipeError::Io {
            file: file.clone(),
            action: "read",
            error,
        })?;
        Recipe::from_json_str(&text, &file)
    }

    /// Writes the recipe as pretty-printed JSON.
    pub fn save(&self, path: &Path) -> Result<(), RecipeError> {
        let file = path.display().to_string();
        let mut text = self.to_json_string();
        text.push('\n');
        std::fs::write(path, text).map_err(|error| RecipeError::Io {
            file,
            action: "write",
            error,
        })
    }

    /// The recipe as pretty-printed JSON (what [`Self::save`] writes).
    pub fn to_json_string(&self) -> String {
        let mut recipe = self.clone();
        recipe.settings.debug_view = None;
        // Serializing plain data with string keys cannot fail.
        serde_json::to_string_pretty(&recipe).expect("a recipe serializes")
    }

    /// Parses and checks a recipe; `name_for_errors` names it in errors
    /// and becomes [`Recipe::origin`].
    pub fn from_json_str(text: &str, name_for_errors: &str) -> Result<Recipe, RecipeError> {
        let file = name_for_errors.to_owned();
        let document: Value = serde_json::from_str(text).map_err(|e| RecipeError::Syntax {
            file: file.clone(),
            line: e.line(),
            column: e.column(),
            message: strip_position(&e),
        })?;
        // The version first: a newer file's new fields would otherwise be
        // reported as unknown, hiding the real reason.
        match document.get("version") {
            Some(Value::Number(n)) if n.as_u64() == Some(u64::from(RECIPE_VERSION)) => {}
            Some(other) => {
                return Err(RecipeError::Version {
                    file,
                    found: other.to_string(),
                })
            }
            None if document.is_object() => {
                return Err(RecipeError::Version {
                    file,
                    found: "missing".into(),
                })
            }
            None => {}
        }
        let mut recipe: Recipe = serde_json::from_str(text).map_err(|e| {
            let (line, column) = (e.line(), e.column());
            RecipeError::Invalid {
                file: file.clone(),
                path: path_at(text, offset_of(text, line, column)),
                line,
                column,
                message: strip_position(&e),
            }
        })?;
        // Keys the typed recipe did not keep are unknown: compare with the
        // document it serializes back to.
        let kept = serde_json::to_value(&recipe).expect("a recipe serializes");
        if let Some(path) = first_unknown_key(&document, &kept, &mut Vec::new()) {
            let (line, column) = key_offset(text, &path)
                .map(|o| line_column(text, o))
                .unwrap_or((1, 1));
            return Err(RecipeError::UnknownField {
                file,
                path: format_path(&path),
                line,
                column,
            });
        }
        if recipe.views.is_empty() {
            return Err(RecipeError::Views {
                file,
                reason: "no views: list at least one, e.g. [\"lit\"]".into(),
            });
        }
        for (i, view) in recipe.views.iter().enumerate() {
            if recipe.views[..i].contains(view) {
                return Err(RecipeError::Views {
                    file,
                    reason: format!("`{view}` is listed twice"),
                });
            }
        }
        if recipe.frames == 0 {
            return Err(RecipeError::Invalid {
                path: "frames".into(),
                line: 1,
                column: 1,
                message: "must be at least 1".into(),
                file,
            }
            .with_position_of(text, &[Segment::Key("frames".into())]));
        }
        if recipe.settings.debug_view.is_some() {
            return Err(RecipeError::DebugViewInSettings { file });
        }
        recipe.origin = Some(file);
        Ok(recipe)
    }

    /// Loads the scene (a built-in name, or a path resolved against
    /// `recipe_dir`, the folder of the recipe file).
    pub fn load_scene(&self, recipe_dir: &Path) -> Result<Scene, RecipeError> {
        let result = if BUILTIN_SCENES.contains(&self.scene.as_str()) {
            Scene::builtin(&self.scene)
        } else {
            let path = recipe_dir.join(&self.scene);
            if path.exists() {
                Scene::load(&path)
            } else {
                Err(SceneError::NoSuchScene {
                    name: path.display().to_string(),
                })
            }
        };
        result.map_err(|error| RecipeError::Scene {
            file: self.file_name().to_owned(),
            scene: self.scene.clone(),
            error: Box::new(error),
        })
    }

    /// The scene and the camera the recipe names, for callers that keep
    /// their own renderer (the viewer).
    pub fn scene_and_camera(&self, recipe_dir: &Path) -> Result<(Scene, Camera), RecipeError> {
        let scene = self.load_scene(recipe_dir)?;
        let camera = self.camera.resolve(&scene, self.file_name())?;
        Ok((scene, camera))
    }

    /// The settings of one view: the recipe's with that view's debug view.
    pub fn view_settings(&self, view: RecipeView) -> RenderSettings {
        RenderSettings {
            debug_view: view.debug_view(),
            ..self.settings.clone()
        }
    }
}

impl RecipeError {
    /// Moves an `Invalid` error's line and column to the key at `path`.
    fn with_position_of(mut self, text: &str, path: &[Segment]) -> Self {
        if let RecipeError::Invalid { line, column, .. } = &mut self {
            if let Some(offset) = key_offset(text, path) {
                (*line, *column) = line_column(text, offset);
            }
        }
        self
    }
}

/// Loads the recipe's scene, builds a renderer on `gpu` and captures every
/// view (see [`render_recipe_with`]).
pub fn render_recipe(
    gpu: &Gpu,
    recipe: &Recipe,
    recipe_dir: &Path,
) -> Result<Vec<ViewCapture>, RecipeError> {
    let scene = recipe.load_scene(recipe_dir)?;
    let file = recipe.file_name().to_owned();
    let render_error = |error: PassesError| RecipeError::Render {
        file: file.clone(),
        view: recipe
            .views
            .first()
            .map(RecipeView::name)
            .unwrap_or_default(),
        error: Box::new(error),
    };
    let mut renderer = Renderer::new(gpu, &scene).map_err(render_error)?;
    let captures = render_recipe_with(&mut renderer, &scene, recipe)?;
    renderer.finish().map_err(render_error)?;
    Ok(captures)
}

/// Captures every view of `recipe` with an existing renderer of `scene`:
/// per view, `recipe.frames` frames with the view's settings, the display
/// image of the last one read back.
pub fn render_recipe_with(
    renderer: &mut Renderer,
    scene: &Scene,
    recipe: &Recipe,
) -> Result<Vec<ViewCapture>, RecipeError> {
    let file = recipe.file_name();
    let camera = recipe.camera.resolve(scene, file)?;
    let mut out = Vec::with_capacity(recipe.views.len());
    for view in &recipe.views {
        let name = view.name();
        let render_error = |error: PassesError| RecipeError::Render {
            file: file.to_owned(),
            view: name.clone(),
            error: Box::new(error),
        };
        let settings = recipe.view_settings(*view);
        renderer.prepare(&settings).map_err(render_error)?;
        let frames = recipe.frames.max(1);
        let mut last = None;
        for i in 0..frames {
            let captures: &[CaptureTarget] = if i + 1 == frames {
                &[CaptureTarget::Display]
            } else {
                &[]
            };
            last = Some(
                renderer
                    .render(&camera, &settings, captures)
                    .map_err(render_error)?,
            );
        }
        let submission = last.expect("at least one frame");
        let frame = renderer.read_capture(submission).map_err(render_error)?;
        let image = frame
            .display_capture()
            .ok_or(PassesError::NoCapture)
            .map_err(render_error)?;
        out.push(ViewCapture {
            view: name.clone(),
            width: image.width,
            height: image.height,
            rgba: image.rgba,
        });
    }
    Ok(out)
}

/// The recipe's `scene` for a scene given as `name_or_path` (a built-in
/// name, or a path relative to the working folder) and a recipe to be
/// written at `recipe_path`: built-in names stay, a path becomes relative
/// to the recipe's folder where both are on one tree (else absolute), so the
/// recipe finds the scene from wherever it is read.
pub fn scene_reference(name_or_path: &str, recipe_path: &Path) -> String {
    if BUILTIN_SCENES.contains(&name_or_path) {
        return name_or_path.to_owned();
    }
    let absolute = |p: &Path| -> Option<PathBuf> {
        let p = if p.is_absolute() {
            p.to_path_buf()
        } else {
            std::env::current_dir().ok()?.join(p)
        };
        // The scene exists; the recipe may not yet, but its folder does.
        p.canonicalize().ok().or(Some(p))
    };
    let scene = Path::new(name_or_path);
    let folder = recipe_path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    match (absolute(scene), absolute(folder)) {
        (Some(scene_abs), Some(folder_abs)) => relative_path(&scene_abs, &folder_abs)
            .unwrap_or(scene_abs)
            .to_string_lossy()
            .into_owned(),
        _ => name_or_path.to_owned(),
    }
}

/// `path` relative to the folder `base` (both absolute), with `..` steps;
/// `None` when they share no root (another drive).
fn relative_path(path: &Path, base: &Path) -> Option<PathBuf> {
    let path: Vec<_> = path.components().collect();
    let base: Vec<_> = base.components().collect();
    if path.first() != base.first() {
        return None;
    }
    let common = path.iter().zip(&base).take_while(|(a, b)| a == b).count();
    let mut out = PathBuf::new();
    for _ in common..base.len() {
        out.push("..");
    }
    for c in &path[common..] {
        out.push(c);
    }
    Some(out)
}

/// serde_json's message without its trailing " at line L column C", which
/// the error gives as fields.
fn strip_position(e: &serde_json::Error) -> String {
    let text = e.to_string();
    match text.rfind(" at line ") {
        Some(i) => text[..i].to_owned(),
        None => text,
    }
}

/// One step of a path into a JSON document.
#[derive(Debug, Clone, PartialEq)]
enum Segment {
    Key(String),
    Index(usize),
}

fn format_path(path: &[Segment]) -> String {
    let mut out = String::new();
    for s in path {
        match s {
            Segment::Key(k) => {
                if !out.is_empty() {
                    out.push('.');
                }
                out.push_str(k);
            }
            Segment::Index(i) => out.push_str(&format!("[{i}]")),
        }
    }
    if out.is_empty() {
        out.push_str("(top level)");
    }
    out
}

/// The first key of `document` (depth first, in file order where the
/// parser kept it) that `kept` lacks.
fn first_unknown_key(
    document: &Value,
    kept: &Value,
    path: &mut Vec<Segment>,
) -> Option<Vec<Segment>> {
    match (document, kept) {
        (Value::Object(doc), Value::Object(kept)) => {
            for (key, value) in doc {
                path.push(Segment::Key(key.clone()));
                match kept.get(key) {
                    None => return Some(path.clone()),
                    Some(k) => {
                        if let Some(found) = first_unknown_key(value, k, path) {
                            return Some(found);
                        }
                    }
                }
                path.pop();
            }
            None
        }
        (Value::Array(doc), Value::Array(kept)) => {
            for (i, (d, k)) in doc.iter().zip(kept).enumerate() {
                path.push(Segment::Index(i));
                if let Some(found) = first_unknown_key(d, k, path) {
                    return Some(found);
                }
                path.pop();
            }
            None
        }
        _ => None,
    }
}

/// Byte offset just past serde_json's 1-based line and column (the last
/// byte it read).
fn offset_of(text: &str, line: usize, column: usize) -> usize {
    let start: usize = text
        .split_inclusive('\n')
        .take(line.saturating_sub(1))
        .map(str::len)
        .sum();
    (start + column).min(text.len())
}

/// 1-based line and column of a byte offset.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
    (line, column)
}

/// A container the scanner is inside.
enum Frame {
    Object {
        key: Option<String>,
        expect_key: bool,
    },
    Array {
        index: usize,
    },
}

/// Walks the JSON text up to byte `stop` (which need not be well-formed
/// after it) and calls `on_key` with each key's path and offset; returns the
/// path of the element at `stop`.
fn scan(
    text: &str,
    stop: usize,
    mut on_key: impl FnMut(&[Segment], usize) -> bool,
) -> Vec<Segment> {
    let bytes = text.as_bytes();
    let mut stack: Vec<Frame> = Vec::new();
    let path_of = |stack: &[Frame]| -> Vec<Segment> {
        stack
            .iter()
            .filter_map(|f| match f {
                Frame::Object { key, .. } => key.clone().map(Segment::Key),
                Frame::Array { index } => Some(Segment::Index(*index)),
            })
            .collect()
    };
    let mut i = 0;
    while i < bytes.len() && i < stop {
        match bytes[i] {
            b'{' => stack.push(Frame::Object {
                key: None,
                expect_key: true,
            }),
            b'[' => stack.push(Frame::Array { index: 0 }),
            b'}' | b']' => {
                stack.pop();
            }
            b',' => match stack.last_mut() {
                Some(Frame::Object { expect_key, .. }) => *expect_key = true,
                Some(Frame::Array { index }) => *index += 1,
                None => {}
            },
            b'"' => {
                let start = i;
                i += 1;
                while i < bytes.len() && bytes[i] != b'"' {
                    if bytes[i] == b'\\' {
                        i += 1;
                    }
                    i += 1;
                }
                if let Some(Frame::Object { key, expect_key }) = stack.last_mut() {
                    if *expect_key {
                        let raw = &text[start + 1..i.min(text.len())];
                        *key = Some(
                            serde_json::from_str(&format!("\"{raw}\""))
                                .unwrap_or_else(|_| raw.to_owned()),
                        );
                        *expect_key = false;
                        if on_key(&path_of(&stack), start) {
                            return path_of(&stack);
                        }
                    }
                }
            }
            _ => {}
        }
        i += 1;
    }
    path_of(&stack)
}

/// The field path of the element that ends at byte `end` (exclusive), where
/// serde_json reports an error: it may have read on over the separator and
/// blanks that follow the element, which still belong to it.
fn path_at(text: &str, end: usize) -> String {
    let bytes = text.as_bytes();
    let mut end = end.min(bytes.len());
    while end > 0 && matches!(bytes[end - 1], b' ' | b'\t' | b'\r' | b'\n' | b',') {
        end -= 1;
    }
    format_path(&scan(text, end, |_, _| false))
}

/// The byte offset of the key at `path`.
fn key_offset(text: &str, path: &[Segment]) -> Option<usize> {
    let mut found = None;
    scan(text, usize::MAX, |p, offset| {
        if p == path {
            found = Some(offset);
            true
        } else {
            false
        }
    });
    found
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shadow::ShadowFilter;

    fn sample() -> Recipe {
        let mut settings = RenderSettings {
            width: 96,
            height: 64,
            ..RenderSettings::default()
        };
        settings.shadows.filter = ShadowFilter::Pcss {
            blocker_taps: 8,
            filter_taps: 12,
            adaptive: true,
        };
        settings.shadows.atlas_size = 1024;
        let mut recipe = Recipe::new(
            "bench",
            RecipeCamera::Pose {
                position: [1.25, 2.0, -3.5],
                rotation: Quat::from_rotation_y(0.3).to_array(),
                yfov: 0.7,
                znear: 0.1,
                zfar: Some(80.0),
            },
            settings,
            vec![
                RecipeView::Lit,
                RecipeView::Debug(DebugView::Visibility { light: 2 }),
                RecipeView::Debug(DebugView::BentNormals),
            ],
        );
        recipe.frames = 3;
        recipe
    }

    fn temp(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("penumbra-recipe-{}-{name}", std::process::id()))
    }

    #[test]
    fn save_and_load_round_trip() {
        let recipe = sample();
        let path = temp("round-trip.json");
        recipe.save(&path).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        // Human-readable: pretty-printed, views by name.
        assert!(text.contains("\n  \"version\": 1,"), "{text}");
        assert!(text.contains("\"visibility2\""), "{text}");
        assert!(text.contains("\"pose\""), "{text}");
        let loaded = Recipe::load(&path).unwrap();
        assert_eq!(loaded, recipe);
        // Bit for bit, so a saved viewer camera reproduces its frame.
        assert_eq!(loaded.camera, recipe.camera);
        assert_eq!(
            loaded.origin.as_deref(),
            Some(path.display().to_string().as_str())
        );
        let _ = std::fs::remove_file(&path);
        // Every camera form survives.
        for camera in [
            RecipeCamera::Index(4),
            RecipeCamera::Orthographic {
                position: [0.0, 10.0, 0.0],
                rotation: [0.0, 0.0, 0.0, 1.0],
                ymag: 5.0,
                znear: 0.0,
                zfar: 20.0,
            },
        ] {
            let r = Recipe { camera, ..sample() };
            let back = Recipe::from_json_str(&r.to_json_string(), "x.json").unwrap();
            assert_eq!(back, r);
        }
    }

    #[test]
    fn view_names_are_stable() {
        let names: Vec<String> = std::iter::once(RecipeView::Lit)
            .chain(DebugView::ALL.map(RecipeView::Debug))
            .map(|v| v.name())
            .collect();
        assert_eq!(
            names,
            [
                "lit",
                "cascades",
                "atlas",
                "visibility0",
                "ao",
                "bent-normals",
                "light-lists"
            ]
        );
        for name in &names {
            assert_eq!(RecipeView::from_name(name).unwrap().name(), *name);
        }
        for bad in [
            "visibility",
            "visibility-1",
            "visibilityx",
            "Lit",
            "bent_normals",
        ] {
            assert_eq!(RecipeView::from_name(bad), None, "{bad}");
        }
    }

    /// The sample's JSON with `edit` applied to the text.
    fn edited(find: &str, replace: &str) -> String {
        let text = sample().to_json_string();
        assert!(text.contains(find), "{find} not in {text}");
        text.replacen(find, replace, 1)
    }

    #[test]
    fn bad_json_names_file_line_and_column() {
        let text = edited("\"frames\": 3,", "\"frames\": 3,,");
        let e = Recipe::from_json_str(&text, "shots/a.json").unwrap_err();
        let line = text.lines().position(|l| l.contains("\"frames\"")).unwrap() + 1;
        let msg = e.to_string();
        assert!(
            matches!(e, RecipeError::Syntax { line: l, .. } if l == line),
            "{msg}"
        );
        assert!(msg.starts_with(&format!("shots/a.json:{line}:")), "{msg}");
    }

    #[test]
    fn unknown_fields_are_refused_at_any_depth() {
        // Top level.
        let text = edited("\"frames\": 3,", "\"frames\": 3,\n  \"frame\": 1,");
        let e = Recipe::from_json_str(&text, "a.json")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("a.json:") && e.contains("`frame`"), "{e}");
        assert!(e.contains("unknown field"), "{e}");
        // Inside the settings, which have no deny_unknown_fields of their own.
        let text = edited("\"atlas_size\"", "\"atlas_sise\": 7,\n    \"atlas_size\"");
        let e = Recipe::from_json_str(&text, "b.json").unwrap_err();
        let line = text.lines().position(|l| l.contains("atlas_sise")).unwrap() + 1;
        match &e {
            RecipeError::UnknownField {
                file,
                path,
                line: l,
                ..
            } => {
                assert_eq!(file, "b.json");
                assert_eq!(path, "settings.shadows.atlas_sise");
                assert_eq!(*l, line);
            }
            other => panic!("not an unknown field: {other}"),
        }
        assert!(e.to_string().contains("settings.shadows.atlas_sise"), "{e}");
        // Inside the camera pose.
        let text = edited("\"yfov\"", "\"fov\": 1.0,\n      \"yfov\"");
        let e = Recipe::from_json_str(&text, "c.json")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("c.json:") && e.contains("camera.pose.fov"),
            "{e}"
        );
    }

    #[test]
    fn wrong_types_and_missing_fields_name_the_element() {
        let text = edited("\"atlas_size\": 1024", "\"atlas_size\": \"big\"");
        let e = Recipe::from_json_str(&text, "d.json").unwrap_err();
        let line = text.lines().position(|l| l.contains("\"big\"")).unwrap() + 1;
        match &e {
            RecipeError::Invalid {
                file,
                path,
                line: l,
                ..
            } => {
                assert_eq!(file, "d.json");
                assert_eq!(path, "settings.shadows.atlas_size");
                assert_eq!(*l, line);
            }
            other => panic!("not invalid: {other}"),
        }
        let e = Recipe::from_json_str(&edited("\"lit\"", "\"shiny\""), "e.json")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("`views[0]`") && e.contains("unknown view `shiny`"),
            "{e}"
        );
        let text = edited("\"scene\": \"bench\",", "");
        let e = Recipe::from_json_str(&text, "f.json")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("f.json:") && e.contains("missing field `scene`"),
            "{e}"
        );
        let e = Recipe::from_json_str(&edited("\"frames\": 3", "\"frames\": 0"), "g.json")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("g.json:") && e.contains("`frames`"), "{e}");
        let e = Recipe::from_json_str(
            &edited("[\n    \"lit\",", "[\n    \"ao\", \"ao\","),
            "h.json",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("`ao` is listed twice"), "{e}");
        let e = Recipe::from_json_str(
            &edited("\"debug_view\": null", "\"debug_view\": \"ao\""),
            "i.json",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.starts_with("i.json:") && e.contains("settings.debug_view"),
            "{e}"
        );
    }

    #[test]
    fn other_versions_are_refused_by_name() {
        for (version, shown) in [("2", "2"), ("0", "0"), ("\"1\"", "\"1\"")] {
            // A newer file may have new fields: the version is what it reports.
            let text = edited(
                "\"version\": 1,",
                &format!("\"version\": {version},\n  \"lens\": 3,"),
            );
            let e = Recipe::from_json_str(&text, "v.json").unwrap_err();
            assert!(matches!(e, RecipeError::Version { .. }), "{e}");
            let msg = e.to_string();
            assert!(
                msg.starts_with("v.json: `version`: recipe version ")
                    && msg.contains(&format!("version {shown} is not supported")),
                "{msg}"
            );
        }
        let e = Recipe::from_json_str(&edited("\"version\": 1,", ""), "w.json").unwrap_err();
        assert!(e.to_string().contains("version missing"), "{e}");
    }

    #[test]
    fn bad_camera_index_names_the_file_and_the_camera_count() {
        let mut recipe = sample();
        recipe.camera = RecipeCamera::Index(7);
        let recipe = Recipe::from_json_str(&recipe.to_json_string(), "cams.json").unwrap();
        let e = recipe.scene_and_camera(Path::new(".")).unwrap_err();
        let count = Scene::builtin("bench").unwrap().cameras.len();
        let msg = e.to_string();
        assert!(
            matches!(e, RecipeError::CameraIndex { index: 7, count: c, .. } if c == count),
            "{msg}"
        );
        assert!(
            msg.starts_with("cams.json: `camera.index`: camera 7 does not exist")
                && msg.contains(&format!("has {count} camera(s)")),
            "{msg}"
        );
        // The scene's own cameras and a pose resolve.
        let recipe = Recipe {
            camera: RecipeCamera::Index(0),
            ..recipe
        };
        let (scene, camera) = recipe.scene_and_camera(Path::new(".")).unwrap();
        assert_eq!(camera, scene.cameras[0]);
        let pose = RecipeCamera::from_camera(&camera);
        assert_eq!(
            pose.resolve(&scene, "x").unwrap().view_matrix(),
            camera.view_matrix()
        );
        let bad = RecipeCamera::Pose {
            position: [0.0; 3],
            rotation: [0.0; 4],
            yfov: 1.0,
            znear: 0.1,
            zfar: None,
        };
        let e = bad.resolve(&scene, "p.json").unwrap_err().to_string();
        assert!(e.starts_with("p.json: `camera`: rotation"), "{e}");
    }

    #[test]
    fn scene_errors_keep_the_loader_error() {
        let dir = temp("scenes");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("broken.gltf"), "{ not gltf").unwrap();
        let recipe = Recipe {
            scene: "broken.gltf".into(),
            origin: Some("s.json".into()),
            ..sample()
        };
        // Relative to the recipe's folder, not the working folder.
        let e = recipe.load_scene(&dir).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.starts_with("s.json: `scene` \"broken.gltf\": "),
            "{msg}"
        );
        assert!(
            matches!(&e, RecipeError::Scene { error, .. } if matches!(**error, SceneError::Json { .. })),
            "{msg}"
        );
        let missing = Recipe {
            scene: "nowhere.glb".into(),
            ..recipe
        };
        assert!(matches!(
            missing.load_scene(&dir),
            Err(RecipeError::Scene { error, .. }) if matches!(*error, SceneError::NoSuchScene { .. })
        ));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn scene_paths_become_relative_to_the_recipe() {
        assert_eq!(scene_reference("bench", Path::new("/x/y.json")), "bench");
        let dir = temp("rel");
        std::fs::create_dir_all(dir.join("scenes")).unwrap();
        std::fs::create_dir_all(dir.join("recipes")).unwrap();
        let scene = dir.join("scenes/a.glb");
        std::fs::write(&scene, b"glb").unwrap();
        let reference = scene_reference(scene.to_str().unwrap(), &dir.join("recipes/r.json"));
        assert_eq!(Path::new(&reference), Path::new("../scenes/a.glb"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
