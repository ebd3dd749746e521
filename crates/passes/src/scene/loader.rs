//! glTF 2.0 to [`Scene`]: validation, node flattening, materials, lights and cameras.
//!
//! Decisions, briefly:
//! - The gltf crate parses and validates the JSON; bytes, accessors and GLB
//!   chunks are read here (see `source` and `accessor`) so every bound is
//!   checked and every error names its element.
//! - POSITION accessors without `min`/`max` break a spec rule that matters to
//!   nobody who computes bounds from the data (this loader does), so that one
//!   rule only warns; every other validation failure is an error.
//! - The version and `extensionsRequired` are read before anything else, so
//!   a glTF 1.0 file or one that needs an unsupported extension (Draco) is
//!   refused by naming that, not by the type errors or missing data that the
//!   full validation would report first.
//! - Triangle strips and fans are converted to lists; points and lines are
//!   skipped with one warning per mode: they cast no shadow and occlude
//!   nothing, and refusing a whole file for its guide lines helps nobody.
//! - A triangle list whose count is not a multiple of 3 is an error, not truncated.
//! - Primitives without POSITION (the spec says: skip), with no triangles, or
//!   with zero total area are skipped with a warning; so are instances under a
//!   singular (zero-scale) transform.
//! - Missing normals become flat normals, as the glTF specification requires.
//! - A texture that cannot be read or decoded falls back to the base colour
//!   factor with a warning; a missing or truncated *buffer* is an error.
//!   Textures are decoded to RGBA8 with their alpha kept (an image without
//!   alpha gets 255), since alpha-tested materials read it.
//! - `alphaMode` `BLEND` is loaded as `MASK` at cutoff 0.5, with a warning
//!   per material: this renderer draws no translucency, and an alpha test
//!   keeps what is mostly opaque. An `alphaCutoff` too large for f32 (it
//!   parses as infinity) becomes 0.5, a negative one 0, each with a warning.
//! - Orthographic cameras are kept as [`Projection::Orthographic`].

use std::borrow::Cow;
use std::collections::BTreeSet;
use std::path::Path;
use std::sync::Arc;

use glam::{Mat3, Mat4, Quat, Vec2, Vec3, Vec4};
use gltf::json;
use gltf::mesh::Mode;
use gltf::Semantic;

use super::accessor::{read_indices, read_vectors, Site};
use super::error::{
    AccessorError, AccessorProblem, ElementRef, NodeProblem, PrimitiveProblem, PrimitiveRef,
    SceneError, SUPPORTED_REQUIRED,
};
use super::source::{read_file_prefix, resolve_uri, split_container, Buffers, UriTarget};
use super::{
    Aabb, AlphaMode, Camera, Light, LightKind, Material, Mesh, Projection, Scene, Texture,
};

/// Most vertices in a flattened scene (instancing multiplies them): 2^25,
/// about 1 GiB of positions, normals and texture coordinates, far beyond what
/// this renderer draws interactively.
const MAX_SCENE_VERTICES: u64 = 1 << 25;
/// Most indices in a flattened scene (2^26, 22 million triangles).
const MAX_SCENE_INDICES: u64 = 1 << 26;
/// Largest image file read for a texture.
const MAX_IMAGE_BYTES: u64 = 1 << 28;

/// Extensions whose content this loader uses.
const SUPPORTED_EXTENSIONS: &[&str] = &["KHR_lights_punctual", "KHR_mesh_quantization"];

/// Extensions the gltf crate does not know but this loader handles itself
/// (quantized attributes are read by `accessor`), so they may be required.
const REQUIRABLE_HERE: &[&str] = &["KHR_mesh_quantization"];

/// Collects warnings: to `tracing` and to [`Scene::warnings`].
struct Warnings {
    file: String,
    lines: Vec<String>,
    kinds: BTreeSet<String>,
}

impl Warnings {
    fn warn(&mut self, message: String) {
        let line = format!("{}: {}", self.file, message);
        tracing::warn!("{line}");
        self.lines.push(line);
    }

    /// Warns only the first time `kind` comes up in this file.
    fn once(&mut self, kind: &str, message: impl FnOnce() -> String) {
        if self.kinds.insert(kind.to_owned()) {
            self.warn(message());
        }
    }
}

/// A decoded primitive in its mesh's local space, shared by all nodes that place it.
struct Local {
    positions: Vec<Vec3>,
    normals: Option<Vec<Vec3>>,
    uvs: Option<Vec<Vec2>>,
    /// COLOR_0 as linear RGBA (alpha 1 for VEC3 colours).
    colors: Option<Vec<Vec4>>,
    /// Triangle list.
    indices: Vec<u32>,
    material: usize,
}

/// Loads a glTF or GLB document from `bytes`; `base` resolves external files.
pub(crate) fn load(bytes: &[u8], file: &str, base: Option<&Path>) -> Result<Scene, SceneError> {
    let container = split_container(bytes, file)?;
    check_preamble(container.json, file)?;
    let root: json::Root = json::deserialize::from_slice(container.json).map_err(|e| {
        version_from_shape(container.json, file).unwrap_or_else(|| SceneError::Json {
            file: file.to_owned(),
            message: e.to_string(),
        })
    })?;
    let mut warnings = Warnings {
        file: file.to_owned(),
        lines: Vec::new(),
        kinds: BTreeSet::new(),
    };
    check_position_indices(&root, file)?;
    validate(&root, file, &mut warnings)?;
    let document = gltf::Document::from_json_without_validation(root);
    let mut loader = Loader {
        file,
        base,
        buffers: Buffers::new(&document, file, base, container.bin),
        warnings,
        scene: Scene {
            name: file.to_owned(),
            ..Scene::default()
        },
        uv_sets: Vec::new(),
        default_material: None,
        decoded: Vec::new(),
        total_vertices: 0,
        total_indices: 0,
    };
    loader.run(&document)?;
    let mut scene = loader.scene;
    scene.warnings = loader.warnings.lines;
    Ok(scene)
}

/// The few top-level properties that decide whether the rest can be read at all.
#[derive(serde::Deserialize)]
struct Preamble {
    asset: Option<serde_json::Value>,
    #[serde(rename = "extensionsRequired")]
    extensions_required: Option<serde_json::Value>,
}

/// `<major>.<minor>` (or a bare `<major>`) as numbers; `None` for anything else.
fn parse_version(version: &str) -> Option<(u32, u32)> {
    let (major, minor) = version
        .trim()
        .split_once('.')
        .unwrap_or((version.trim(), "0"));
    Some((major.parse().ok()?, minor.parse().ok()?))
}

/// Refuses other glTF versions and unsupported required extensions by name.
/// JSON that does not parse, or has the wrong types here, is left to the full
/// parser, whose messages give line and column.
fn check_preamble(json: &[u8], file: &str) -> Result<(), SceneError> {
    let Ok(preamble) = serde_json::from_slice::<Preamble>(json) else {
        return Ok(());
    };
    let asset = preamble.asset.as_ref();
    for key in ["version", "minVersion"] {
        let version = match asset.and_then(|a| a.get(key)) {
            Some(serde_json::Value::String(v)) => v.clone(),
            // glTF 1.0 exporters sometimes wrote the version as a number.
            Some(serde_json::Value::Number(n)) => n.to_string(),
            _ => continue,
        };
        // The spec: any 2.x is readable by a 2.0 loader unless its minVersion
        // asks for more than 2.0.
        let readable = match key {
            // Only the major number matters here ("2.0.1" breaks the pattern
            // but is still meant as 2.x).
            "version" => version.trim().split('.').next() == Some("2"),
            _ => parse_version(&version).is_none_or(|v| v <= (2, 0)),
        };
        if !readable {
            return Err(SceneError::UnsupportedVersion {
                file: file.to_owned(),
                version,
                evidence: format!("asset.{key}"),
            });
        }
    }
    if let Some(serde_json::Value::Array(required)) = &preamble.extensions_required {
        for (index, extension) in required.iter().enumerate() {
            if let Some(extension) = extension.as_str() {
                if !SUPPORTED_REQUIRED.contains(&extension) {
                    return Err(SceneError::UnsupportedExtension {
                        file: file.to_owned(),
                        extension: extension.to_owned(),
                        index,
                    });
                }
            }
        }
    }
    Ok(())
}

/// After a parse failure: a document without a version whose collections are
/// objects (glTF 1.0 keys them by id; 2.0 uses arrays) is glTF 1.0.
fn version_from_shape(json: &[u8], file: &str) -> Option<SceneError> {
    const COLLECTIONS: &[&str] = &[
        "accessors",
        "bufferViews",
        "buffers",
        "meshes",
        "nodes",
        "scenes",
        "materials",
    ];
    let value: serde_json::Value = serde_json::from_slice(json).ok()?;
    let has_version = value.get("asset").and_then(|a| a.get("version")).is_some();
    if has_version {
        return None;
    }
    let key = COLLECTIONS
        .iter()
        .find(|k| value.get(**k).is_some_and(serde_json::Value::is_object))?;
    Some(SceneError::UnsupportedVersion {
        file: file.to_owned(),
        version: "1.0".to_owned(),
        evidence: format!("\"{key}\" being an object, as in glTF 1.0"),
    })
}

/// The gltf crate's validation indexes `accessors` with a primitive's POSITION
/// index before checking it, so a dangling one would panic there; catch it first.
fn check_position_indices(root: &json::Root, file: &str) -> Result<(), SceneError> {
    let key = json::validation::Checked::Valid(Semantic::Positions);
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, primitive) in mesh.primitives.iter().enumerate() {
            if let Some(index) = primitive.attributes.get(&key) {
                if index.value() >= root.accessors.len() {
                    return Err(SceneError::Validation {
                        file: file.to_owned(),
                        path: format!("meshes[{m}].primitives[{p}].attributes[\"POSITION\"]"),
                        problem: format!(
                            "accessor {} does not exist (the file has {})",
                            index.value(),
                            root.accessors.len()
                        ),
                        more: 0,
                    });
                }
            }
        }
    }
    Ok(())
}

/// Runs the gltf crate's validation, tolerating only missing POSITION bounds.
fn validate(root: &json::Root, file: &str, warnings: &mut Warnings) -> Result<(), SceneError> {
    use json::validation::{Error, Validate};
    let mut errors = Vec::new();
    root.validate(root, json::Path::new, &mut |path, error| {
        errors.push((path().to_string(), error))
    });
    let mut fatal = Vec::new();
    for (path, error) in errors {
        let bounds_only = matches!(error, Error::Missing)
            && path.contains("attributes[\"POSITION\"]")
            && (path.ends_with(".min") || path.ends_with(".max"));
        let handled_here = matches!(error, Error::Unsupported)
            && REQUIRABLE_HERE
                .iter()
                .any(|ext| path.ends_with(&format!("= \"{ext}\"")));
        if handled_here {
            continue;
        }
        if bounds_only {
            warnings.once("position-bounds", || {
                format!("{path} is missing (bounds are computed from the data instead)")
            });
        } else {
            fatal.push((path, error));
        }
    }
    let more = fatal.len().saturating_sub(1);
    match fatal.into_iter().next() {
        None => Ok(()),
        Some((path, error)) => Err(SceneError::Validation {
            file: file.to_owned(),
            path,
            problem: match error {
                Error::Unsupported => "this required extension is not supported".to_owned(),
                other => other.to_string(),
            },
            more,
        }),
    }
}

fn is_triangles(mode: Mode) -> bool {
    matches!(
        mode,
        Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan
    )
}

fn mode_name(mode: Mode) -> &'static str {
    match mode {
        Mode::Points => "POINTS",
        Mode::Lines => "LINES",
        Mode::LineLoop => "LINE_LOOP",
        Mode::LineStrip => "LINE_STRIP",
        Mode::Triangles => "TRIANGLES",
        Mode::TriangleStrip => "TRIANGLE_STRIP",
        Mode::TriangleFan => "TRIANGLE_FAN",
    }
}

/// The most vertices and indices one instance of `mesh` can add to the scene,
/// from the accessors' declared counts (nothing is read).
fn mesh_size_bound(mesh: &gltf::Mesh) -> (u64, u64) {
    let mut vertices = 0u64;
    let mut indices = 0u64;
    for primitive in mesh.primitives() {
        let mode = primitive.mode();
        let Some(positions) = primitive.get(&Semantic::Positions) else {
            continue;
        };
        if !is_triangles(mode) {
            continue;
        }
        let listed = primitive.indices().map_or(positions.count(), |a| a.count()) as u64;
        let triangulated = match mode {
            Mode::TriangleStrip | Mode::TriangleFan => listed.saturating_sub(2).saturating_mul(3),
            _ => listed,
        };
        // Without normals every triangle gets its own three vertices.
        let own = if primitive.get(&Semantic::Normals).is_some() {
            positions.count() as u64
        } else {
            triangulated
        };
        vertices = vertices.saturating_add(own);
        indices = indices.saturating_add(triangulated);
    }
    (vertices, indices)
}

fn node_ref(node: &gltf::Node) -> ElementRef {
    ElementRef::new(node.index(), node.name())
}

/// The node's local transform, rejecting NaN and infinity.
fn local_matrix(node: &gltf::Node, file: &str) -> Result<Mat4, SceneError> {
    let fail = |problem| SceneError::Node {
        file: file.to_owned(),
        node: node_ref(node),
        problem,
    };
    let non_finite = |part| fail(NodeProblem::NonFiniteTransform { part });
    match node.transform() {
        gltf::scene::Transform::Matrix { matrix } => {
            let m = Mat4::from_cols_array_2d(&matrix);
            if m.is_finite() {
                Ok(m)
            } else {
                Err(non_finite("matrix"))
            }
        }
        gltf::scene::Transform::Decomposed {
            translation,
            rotation,
            scale,
        } => {
            let t = Vec3::from(translation);
            let q = Quat::from_array(rotation);
            let s = Vec3::from(scale);
            if !t.is_finite() {
                return Err(non_finite("translation"));
            }
            if !q.is_finite() {
                return Err(non_finite("rotation"));
            }
            if !s.is_finite() {
                return Err(non_finite("scale"));
            }
            // Exporters write slightly denormalised quaternions; normalise
            // rather than let them shear the mesh.
            let length = q.length();
            if length <= 1e-12 {
                return Err(fail(NodeProblem::ZeroRotation));
            }
            Ok(Mat4::from_scale_rotation_translation(s, q / length, t))
        }
    }
}

/// Reads `key` from an element's `extras` object: absent is `Ok(None)`, a
/// value that is not a number is an error message.
fn extras_number(extras: &json::Extras, key: &str) -> Result<Option<f32>, String> {
    let Some(raw) = extras else {
        return Ok(None);
    };
    let value: serde_json::Value =
        serde_json::from_str(raw.get()).map_err(|e| format!("extras do not parse: {e}"))?;
    match value.get(key) {
        None => Ok(None),
        Some(v) => v
            .as_f64()
            .map(|x| Some(x as f32))
            .ok_or_else(|| format!("extras.{key} is not a number")),
    }
}

/// Unit triangle normal (counter-clockwise front), or zero for a degenerate triangle.
fn face_normal(a: Vec3, b: Vec3, c: Vec3) -> Vec3 {
    (b - a).cross(c - a).normalize_or_zero()
}

struct Loader<'a> {
    file: &'a str,
    base: Option<&'a Path>,
    buffers: Buffers<'a>,
    warnings: Warnings,
    scene: Scene,
    /// For each material: the TEXCOORD set its base colour texture reads, if it has one.
    uv_sets: Vec<Option<u32>>,
    default_material: Option<usize>,
    /// Per glTF mesh: its primitives once decoded (`None` for a skipped one).
    decoded: Vec<Option<Vec<Option<Local>>>>,
    total_vertices: u64,
    total_indices: u64,
}

impl<'a> Loader<'a> {
    fn run(&mut self, document: &gltf::Document) -> Result<(), SceneError> {
        self.notices(document);
        self.load_materials(document);
        self.decoded = document.meshes().map(|_| None).collect();

        let roots: Vec<usize> = match document
            .default_scene()
            .or_else(|| document.scenes().next())
        {
            Some(scene) => scene.nodes().map(|n| n.index()).collect(),
            None => {
                // No scene: the spec leaves this to the application; draw every root node.
                let mut has_parent = vec![false; document.nodes().len()];
                for node in document.nodes() {
                    for child in node.children() {
                        if let Some(flag) = has_parent.get_mut(child.index()) {
                            *flag = true;
                        }
                    }
                }
                if !has_parent.is_empty() {
                    self.warnings
                        .warn("the file defines no scene; drawing all root nodes".to_owned());
                }
                (0..has_parent.len()).filter(|&i| !has_parent[i]).collect()
            }
        };

        let nodes: Vec<gltf::Node> = document.nodes().collect();
        let mut visited = vec![false; nodes.len()];
        // Nodes that place a mesh, with their world transforms, in traversal order.
        let mut placements: Vec<(usize, Mat4)> = Vec::new();
        let mut stack: Vec<(usize, Mat4)> =
            roots.iter().rev().map(|&i| (i, Mat4::IDENTITY)).collect();
        while let Some((index, parent)) = stack.pop() {
            let Some(node) = nodes.get(index) else {
                continue; // validation guarantees valid indices
            };
            match visited.get_mut(index) {
                Some(seen) if !*seen => *seen = true,
                _ => {
                    return Err(SceneError::Node {
                        file: self.file.to_owned(),
                        node: node_ref(node),
                        problem: NodeProblem::NotATree,
                    })
                }
            }
            let world = parent * local_matrix(node, self.file)?;
            if !world.is_finite() {
                return Err(SceneError::Node {
                    file: self.file.to_owned(),
                    node: node_ref(node),
                    problem: NodeProblem::NonFiniteTransform {
                        part: "world transform",
                    },
                });
            }
            if node.mesh().is_some() {
                placements.push((index, world));
            }
            if let Some(light) = node.light() {
                self.place_light(node, &light, world)?;
            }
            if let Some(camera) = node.camera() {
                self.place_camera(node, &camera, world)?;
            }
            let children: Vec<usize> = node.children().map(|c| c.index()).collect();
            stack.extend(children.into_iter().rev().map(|c| (c, world)));
        }
        // Instancing lets a small file ask for an enormous scene: the
        // accessors' counts bound the result, so refuse before decoding.
        let mut vertices = 0u64;
        let mut indices = 0u64;
        for &(index, _) in &placements {
            if let Some(mesh) = nodes.get(index).and_then(gltf::Node::mesh) {
                let (v, i) = mesh_size_bound(&mesh);
                vertices = vertices.saturating_add(v);
                indices = indices.saturating_add(i);
            }
        }
        self.check_limits(vertices, indices)?;
        for (index, world) in placements {
            if let Some(node) = nodes.get(index) {
                if let Some(mesh) = node.mesh() {
                    self.place_mesh(node, &mesh, world)?;
                }
            }
        }
        Ok(())
    }

    /// One warning per kind of content that is ignored.
    fn notices(&mut self, document: &gltf::Document) {
        let animations = document.animations().len();
        if animations > 0 {
            self.warnings.once("animations", || {
                format!("{animations} animation(s) ignored: the scene is static")
            });
        }
        let skins = document.skins().len();
        if skins > 0 {
            self.warnings.once("skins", || {
                format!("{skins} skin(s) ignored: skinned meshes are drawn in their bind pose")
            });
        }
        // Points and lines are skipped: one line per mode says how many and where.
        let mut skipped: Vec<(Mode, usize, PrimitiveRef)> = Vec::new();
        for mesh in document.meshes() {
            for (index, primitive) in mesh.primitives().enumerate() {
                let mode = primitive.mode();
                if is_triangles(mode) {
                    continue;
                }
                match skipped.iter_mut().find(|(m, ..)| *m == mode) {
                    Some((_, count, _)) => *count += 1,
                    None => skipped.push((
                        mode,
                        1,
                        PrimitiveRef {
                            mesh: ElementRef::new(mesh.index(), mesh.name()),
                            primitive: index,
                        },
                    )),
                }
            }
        }
        for (mode, count, first) in skipped {
            let mode = mode_name(mode);
            let first = if count == 1 {
                format!("{first}")
            } else {
                format!("the first is {first}")
            };
            self.warnings.warn(format!(
                "{count} {mode} primitive(s) skipped ({first}): only triangles are drawn, \
                 cast shadows and occlude"
            ));
        }
        for extension in document.extensions_used() {
            if !SUPPORTED_EXTENSIONS.contains(&extension) {
                self.warnings
                    .once(extension, || format!("extension {extension} ignored"));
            }
        }
    }

    fn load_materials(&mut self, document: &gltf::Document) {
        let mut images: Vec<Option<Option<Arc<Texture>>>> = vec![None; document.images().len()];
        for material in document.materials() {
            let index = material.index().unwrap_or(self.scene.materials.len());
            let name = material
                .name()
                .map_or_else(|| format!("material {index}"), str::to_owned);
            let pbr = material.pbr_metallic_roughness();
            // The spec bounds the factor to 0..=1; clamping also absorbs
            // out-of-range numbers that parsed as infinity.
            let base_color = Vec4::from(pbr.base_color_factor()).to_array().map(|c| {
                if c.is_nan() {
                    1.0
                } else {
                    c.clamp(0.0, 1.0)
                }
            });
            let mut texture = None;
            let mut uv_set = None;
            if let Some(info) = pbr.base_color_texture() {
                let image = info.texture().source();
                let slot = images.get_mut(image.index());
                texture = match slot {
                    Some(Some(cached)) => cached.clone(),
                    Some(slot) => {
                        let loaded = self.load_image(&image, &name);
                        *slot = Some(loaded.clone());
                        loaded
                    }
                    None => None,
                };
                if texture.is_some() {
                    uv_set = Some(info.tex_coord());
                }
            }
            let alpha = self.alpha_mode(&material, index, &name);
            self.scene.materials.push(Material {
                name,
                base_color: Vec4::from_array(base_color),
                base_color_texture: texture,
                alpha,
                double_sided: material.double_sided(),
            });
            self.uv_sets.push(uv_set);
        }
    }

    /// The material's alpha mode. `BLEND` becomes a mask at 0.5 (this
    /// renderer does not blend) and a cutoff that is negative or not finite
    /// is replaced, each with a warning naming the material.
    fn alpha_mode(&mut self, material: &gltf::Material, index: usize, name: &str) -> AlphaMode {
        const DEFAULT_CUTOFF: f32 = 0.5;
        match material.alpha_mode() {
            gltf::material::AlphaMode::Opaque => AlphaMode::Opaque,
            gltf::material::AlphaMode::Blend => {
                self.warnings.warn(format!(
                    "material {index} {name:?} has alphaMode BLEND, which this renderer \
                     does not blend: drawn alpha-tested (MASK) at cutoff {DEFAULT_CUTOFF}"
                ));
                AlphaMode::Mask {
                    cutoff: DEFAULT_CUTOFF,
                }
            }
            gltf::material::AlphaMode::Mask => {
                let given = material.alpha_cutoff().unwrap_or(DEFAULT_CUTOFF);
                let cutoff = if !given.is_finite() {
                    DEFAULT_CUTOFF
                } else {
                    given.max(0.0)
                };
                if cutoff != given {
                    self.warnings.warn(format!(
                        "material {index} {name:?} has alphaCutoff {given}, which is not a \
                         finite number >= 0: using {cutoff}"
                    ));
                }
                AlphaMode::Mask { cutoff }
            }
        }
    }

    /// Decodes an image to RGBA8; on any failure warns and returns `None`.
    fn load_image(&mut self, image: &gltf::Image, material: &str) -> Option<Arc<Texture>> {
        let (name, bytes) = match image.source() {
            gltf::image::Source::View { view, .. } => {
                let name = image
                    .name()
                    .map_or_else(|| format!("image {}", image.index()), str::to_owned);
                let bytes = self.buffers.get(&view.buffer()).map_err(|e| e.to_string());
                let bytes = bytes.and_then(|data| {
                    let start = view.offset();
                    start
                        .checked_add(view.length())
                        .and_then(|end| data.get(start..end))
                        .map(|b| Cow::Owned(b.to_vec()))
                        .ok_or_else(|| format!("buffer view {} exceeds its buffer", view.index()))
                });
                (name, bytes)
            }
            gltf::image::Source::Uri { uri, .. } => {
                let name = image.name().map(str::to_owned).unwrap_or_else(|| {
                    if uri.starts_with("data:") {
                        format!("image {}", image.index())
                    } else {
                        uri.to_owned()
                    }
                });
                let bytes = match resolve_uri(uri, self.base) {
                    Ok(UriTarget::Data(d)) => Ok(Cow::Owned(d)),
                    Ok(UriTarget::File(path)) => read_file_prefix(&path, MAX_IMAGE_BYTES)
                        .map(Cow::Owned)
                        .map_err(|e| format!("cannot read {}: {e}", path.display())),
                    Err(problem) => Err(problem.to_string()),
                };
                (name, bytes)
            }
        };
        let decoded = bytes.and_then(|b| {
            image::load_from_memory(&b)
                .map(|d| d.to_rgba8())
                .map_err(|e| format!("cannot decode: {e}"))
        });
        match decoded {
            Ok(rgba) => Some(Arc::new(Texture {
                name,
                width: rgba.width(),
                height: rgba.height(),
                rgba8: rgba.into_raw(),
            })),
            Err(reason) => {
                self.warnings.warn(format!(
                    "image {} {name:?} (base colour of material {material:?}): {reason}; using the base colour factor instead",
                    image.index()
                ));
                None
            }
        }
    }

    fn default_material(&mut self) -> usize {
        if let Some(index) = self.default_material {
            return index;
        }
        let index = self.scene.materials.len();
        self.scene.materials.push(Material {
            name: "default".to_owned(),
            base_color: Vec4::ONE,
            base_color_texture: None,
            alpha: AlphaMode::Opaque,
            double_sided: false,
        });
        self.uv_sets.push(None);
        self.default_material = Some(index);
        index
    }

    fn place_mesh(
        &mut self,
        node: &gltf::Node,
        mesh: &gltf::Mesh,
        world: Mat4,
    ) -> Result<(), SceneError> {
        let slot = mesh.index();
        let primitives = match self.decoded.get_mut(slot).and_then(Option::take) {
            Some(p) => p,
            None => {
                let mut out = Vec::with_capacity(mesh.primitives().len());
                for (i, primitive) in mesh.primitives().enumerate() {
                    out.push(self.decode_primitive(mesh, i, &primitive)?);
                }
                out
            }
        };
        let result = (|| {
            let count = primitives.len();
            for (i, local) in primitives.iter().enumerate() {
                if let Some(local) = local {
                    self.instantiate(local, world, node, mesh, i, count)?;
                }
            }
            Ok(())
        })();
        if let Some(entry) = self.decoded.get_mut(slot) {
            *entry = Some(primitives);
        }
        result
    }

    fn decode_primitive(
        &mut self,
        mesh: &gltf::Mesh,
        index: usize,
        primitive: &gltf::Primitive,
    ) -> Result<Option<Local>, SceneError> {
        let file = self.file;
        let at = PrimitiveRef {
            mesh: ElementRef::new(mesh.index(), mesh.name()),
            primitive: index,
        };
        let mode = primitive.mode();
        if !is_triangles(mode) {
            // Reported once per mode by `notices`.
            return Ok(None);
        }
        if primitive.morph_targets().next().is_some() {
            self.warnings.once("morph targets", || {
                format!("morph targets ignored ({at} and maybe others): base shapes are used")
            });
        }
        let Some(position_accessor) = primitive.get(&Semantic::Positions) else {
            self.warnings
                .warn(format!("{at} has no POSITION attribute; skipped"));
            return Ok(None);
        };
        let vertex_count = position_accessor.count();
        for (semantic, accessor) in primitive.attributes() {
            if accessor.count() != vertex_count {
                return Err(SceneError::Accessor(Box::new(AccessorError {
                    file: file.to_owned(),
                    at: at.clone(),
                    semantic: semantic.to_string(),
                    accessor: accessor.index(),
                    problem: AccessorProblem::CountMismatch {
                        count: accessor.count(),
                        expected: vertex_count,
                    },
                })));
            }
        }
        fn site<'s>(file: &'s str, at: &'s PrimitiveRef, semantic: &'s str) -> Site<'s> {
            Site { file, at, semantic }
        }
        let positions: Vec<Vec3> = read_vectors::<3>(
            &position_accessor,
            &mut self.buffers,
            &site(file, &at, "POSITION"),
        )?
        .into_iter()
        .map(Vec3::from)
        .collect();
        let normals = match primitive.get(&Semantic::Normals) {
            Some(a) => Some(
                read_vectors::<3>(&a, &mut self.buffers, &site(file, &at, "NORMAL"))?
                    .into_iter()
                    .map(Vec3::from)
                    .collect::<Vec<_>>(),
            ),
            None => None,
        };
        let material = match primitive.material().index() {
            Some(i) if i < self.scene.materials.len() => i,
            _ => self.default_material(),
        };
        let uvs = match self.uv_sets.get(material).copied().flatten() {
            None => None,
            Some(set) => match primitive.get(&Semantic::TexCoords(set)) {
                Some(a) => {
                    let semantic = format!("TEXCOORD_{set}");
                    Some(
                        read_vectors::<2>(&a, &mut self.buffers, &site(file, &at, &semantic))?
                            .into_iter()
                            .map(Vec2::from)
                            .collect::<Vec<_>>(),
                    )
                }
                None => {
                    self.warnings.warn(format!(
                        "{at} has no TEXCOORD_{set} for its material's texture; drawn untextured"
                    ));
                    None
                }
            },
        };
        let colors = match primitive.get(&Semantic::Colors(0)) {
            Some(a) => {
                let at = site(file, &at, "COLOR_0");
                Some(if a.dimensions() == gltf::accessor::Dimensions::Vec3 {
                    read_vectors::<3>(&a, &mut self.buffers, &at)?
                        .into_iter()
                        .map(|c| Vec3::from(c).extend(1.0))
                        .collect::<Vec<_>>()
                } else {
                    read_vectors::<4>(&a, &mut self.buffers, &at)?
                        .into_iter()
                        .map(Vec4::from)
                        .collect()
                })
            }
            None => None,
        };
        let indices = match primitive.indices() {
            Some(a) => {
                let indices = read_indices(&a, &mut self.buffers, &site(file, &at, "indices"))?;
                if let Some((position, &bad)) = indices
                    .iter()
                    .enumerate()
                    .find(|(_, &i)| i as usize >= vertex_count)
                {
                    return Err(site(file, &at, "indices").error(
                        &a,
                        AccessorProblem::IndexOutOfRange {
                            position,
                            index: bad,
                            vertex_count,
                        },
                    ));
                }
                indices
            }
            // vertex_count ≤ 2^28 was checked when POSITION was read.
            None => (0..vertex_count as u32).collect(),
        };
        let triangles = match mode {
            Mode::TriangleStrip => (0..indices.len().saturating_sub(2))
                .flat_map(|i| {
                    // glTF: odd triangles swap their last two vertices to keep the winding.
                    let (b, c) = if i % 2 == 0 {
                        (i + 1, i + 2)
                    } else {
                        (i + 2, i + 1)
                    };
                    [indices[i], indices[b], indices[c]]
                })
                .collect(),
            Mode::TriangleFan => (1..indices.len().saturating_sub(1))
                .flat_map(|i| [indices[i], indices[i + 1], indices[0]])
                .collect(),
            _ => {
                if indices.len() % 3 != 0 {
                    return Err(SceneError::Primitive {
                        file: file.to_owned(),
                        at,
                        problem: PrimitiveProblem::NotTriangles {
                            count: indices.len(),
                            what: if primitive.indices().is_some() {
                                "indices"
                            } else {
                                "vertices"
                            },
                        },
                    });
                }
                indices
            }
        };
        if triangles.is_empty() {
            self.warnings
                .warn(format!("{at} has no triangles; skipped"));
            return Ok(None);
        }
        Ok(Some(Local {
            positions,
            normals,
            uvs,
            colors,
            indices: triangles,
            material,
        }))
    }

    /// Counts one instance against the limits (a backstop for
    /// [`mesh_size_bound`], which already bounded the whole scene).
    fn budget(&mut self, vertices: usize, indices: usize) -> Result<(), SceneError> {
        self.total_vertices += vertices as u64;
        self.total_indices += indices as u64;
        self.check_limits(self.total_vertices, self.total_indices)
    }

    fn check_limits(&self, vertices: u64, indices: u64) -> Result<(), SceneError> {
        for (what, count, limit) in [
            ("vertices", vertices, MAX_SCENE_VERTICES),
            ("indices", indices, MAX_SCENE_INDICES),
        ] {
            if count > limit {
                return Err(SceneError::TooLarge {
                    file: self.file.to_owned(),
                    what,
                    count,
                    limit,
                });
            }
        }
        Ok(())
    }

    fn instantiate(
        &mut self,
        local: &Local,
        world: Mat4,
        node: &gltf::Node,
        mesh: &gltf::Mesh,
        primitive: usize,
        primitive_count: usize,
    ) -> Result<(), SceneError> {
        let mesh_ref = ElementRef::new(mesh.index(), mesh.name());
        let linear = Mat3::from_mat4(world);
        let det = linear.determinant();
        if !det.is_finite() || det.abs() <= f32::MIN_POSITIVE {
            self.warnings.warn(format!(
                "node {} has a singular transform; its mesh {mesh_ref} is skipped",
                node_ref(node)
            ));
            return Ok(());
        }
        let flat = local.normals.is_none();
        let vertex_count = if flat {
            local.indices.len()
        } else {
            local.positions.len()
        };
        self.budget(vertex_count, local.indices.len())?;

        let transformed: Vec<Vec3> = local
            .positions
            .iter()
            .map(|p| world.transform_point3(*p))
            .collect();
        if transformed.iter().any(|p| !p.is_finite()) {
            return Err(SceneError::Node {
                file: self.file.to_owned(),
                node: node_ref(node),
                problem: NodeProblem::WorldOverflow { mesh: mesh_ref },
            });
        }
        let mut indices = local.indices.clone();
        if det < 0.0 {
            // A mirroring transform turns counter-clockwise into clockwise.
            for triangle in indices.chunks_exact_mut(3) {
                triangle.swap(1, 2);
            }
        }
        let corner = |i: u32| transformed.get(i as usize).copied().unwrap_or(Vec3::ZERO);

        let (positions, normals, uvs, colors, indices) = match &local.normals {
            Some(normals) => {
                // Inverse transpose keeps normals perpendicular under non-uniform scale.
                let normal_matrix = linear.inverse().transpose();
                let normals = normals
                    .iter()
                    .map(|n| (normal_matrix * *n).normalize_or_zero())
                    .collect();
                let colors = local.colors.clone();
                (
                    transformed.clone(),
                    normals,
                    local.uvs.clone(),
                    colors,
                    indices,
                )
            }
            None => {
                // Flat normals need each triangle to own its vertices.
                let mut positions = Vec::with_capacity(indices.len());
                let mut normals = Vec::with_capacity(indices.len());
                for triangle in indices.chunks_exact(3) {
                    let [a, b, c] = [triangle[0], triangle[1], triangle[2]].map(corner);
                    let n = face_normal(a, b, c);
                    positions.extend([a, b, c]);
                    normals.extend([n, n, n]);
                }
                let uvs = local.uvs.as_ref().map(|uvs| {
                    indices
                        .iter()
                        .map(|&i| uvs.get(i as usize).copied().unwrap_or(Vec2::ZERO))
                        .collect()
                });
                let colors = local.colors.as_ref().map(|colors| {
                    indices
                        .iter()
                        .map(|&i| colors.get(i as usize).copied().unwrap_or(Vec4::ONE))
                        .collect()
                });
                let flat = (0..indices.len() as u32).collect();
                (positions, normals, uvs, colors, flat)
            }
        };

        let area: f32 = indices
            .chunks_exact(3)
            .map(|t| {
                let p = |k: usize| positions.get(t[k] as usize).copied().unwrap_or(Vec3::ZERO);
                (p(1) - p(0)).cross(p(2) - p(0)).length() * 0.5
            })
            .sum();
        if area == 0.0 {
            self.warnings.warn(format!(
                "mesh {mesh_ref} primitive {primitive} (on node {}) has zero area; skipped",
                node_ref(node)
            ));
            return Ok(());
        }

        let node_name = node
            .name()
            .map_or_else(|| format!("node {}", node.index()), str::to_owned);
        let mesh_name = mesh
            .name()
            .map_or_else(|| format!("mesh {}", mesh.index()), str::to_owned);
        let name = if primitive_count > 1 {
            format!("{node_name}/{mesh_name}#{primitive}")
        } else {
            format!("{node_name}/{mesh_name}")
        };
        self.scene.meshes.push(Mesh {
            name,
            bounds: Aabb::from_points(&positions),
            positions,
            normals,
            uvs,
            colors,
            indices,
            material: local.material,
        });
        Ok(())
    }

    fn place_light(
        &mut self,
        node: &gltf::Node,
        light: &gltf::khr_lights_punctual::Light,
        world: Mat4,
    ) -> Result<(), SceneError> {
        let fail = |problem: String| SceneError::Light {
            file: self.file.to_owned(),
            light: ElementRef::new(light.index(), light.name()),
            node: node_ref(node),
            problem,
        };
        let color = Vec3::from(light.color());
        if !color.is_finite() || color.min_element() < 0.0 {
            return Err(fail(format!(
                "color {color} is not finite and non-negative"
            )));
        }
        let intensity = light.intensity();
        if !(intensity.is_finite() && intensity >= 0.0) {
            return Err(fail(format!(
                "intensity {intensity} is not finite and non-negative"
            )));
        }
        let range = light.range();
        if let Some(r) = range {
            if !(r.is_finite() && r > 0.0) {
                return Err(fail(format!("range {r} is not positive and finite")));
            }
        }
        let position = world.transform_point3(Vec3::ZERO);
        // Lights shine along their node's -Z; scale must not change the direction's length.
        let direction = world
            .transform_vector3(Vec3::NEG_Z)
            .try_normalize()
            .ok_or_else(|| fail("the node's transform collapses the light's direction".into()))?;
        let (kind, radius_key, radius_limit) = match light.kind() {
            gltf::khr_lights_punctual::Kind::Directional => (
                LightKind::Directional { direction },
                "angular_radius",
                std::f32::consts::FRAC_PI_2,
            ),
            gltf::khr_lights_punctual::Kind::Point => (
                LightKind::Point { position, range },
                "source_radius",
                f32::MAX,
            ),
            gltf::khr_lights_punctual::Kind::Spot {
                inner_cone_angle,
                outer_cone_angle,
            } => {
                let ok = inner_cone_angle >= 0.0
                    && inner_cone_angle < outer_cone_angle
                    && outer_cone_angle <= std::f32::consts::FRAC_PI_2 + 1e-6;
                if !ok {
                    return Err(fail(format!(
                        "cone angles inner {inner_cone_angle} and outer {outer_cone_angle} \
                         break 0 <= inner < outer <= pi/2"
                    )));
                }
                (
                    LightKind::Spot {
                        position,
                        direction,
                        range,
                        inner_cone: inner_cone_angle,
                        outer_cone: outer_cone_angle.min(std::f32::consts::FRAC_PI_2),
                    },
                    "source_radius",
                    f32::MAX,
                )
            }
        };
        let source_radius = extras_number(light.extras(), radius_key)
            .map_err(&fail)?
            .unwrap_or(0.0);
        if !(source_radius.is_finite() && (0.0..radius_limit).contains(&source_radius)) {
            return Err(fail(format!(
                "extras.{radius_key} {source_radius} is out of range"
            )));
        }
        let name = light
            .name()
            .map_or_else(|| format!("light {}", light.index()), str::to_owned);
        self.scene.lights.push(Light {
            name,
            kind,
            color,
            intensity,
            source_radius,
        });
        Ok(())
    }

    fn place_camera(
        &mut self,
        node: &gltf::Node,
        camera: &gltf::Camera,
        world: Mat4,
    ) -> Result<(), SceneError> {
        let fail = |problem: String| SceneError::Camera {
            file: self.file.to_owned(),
            camera: ElementRef::new(camera.index(), camera.name()),
            node: node_ref(node),
            problem,
        };
        let projection = match camera.projection() {
            gltf::camera::Projection::Perspective(p) => {
                let (yfov, znear, zfar, aspect) = (p.yfov(), p.znear(), p.zfar(), p.aspect_ratio());
                if !(yfov > 0.0 && yfov < std::f32::consts::PI) {
                    return Err(fail(format!("yfov {yfov} is not in (0, pi)")));
                }
                if !(znear.is_finite() && znear > 0.0) {
                    return Err(fail(format!("znear {znear} is not positive and finite")));
                }
                if let Some(f) = zfar {
                    if !(f.is_finite() && f > znear) {
                        return Err(fail(format!("zfar {f} is not finite and beyond znear")));
                    }
                }
                if let Some(a) = aspect {
                    if !(a.is_finite() && a > 0.0) {
                        return Err(fail(format!("aspectRatio {a} is not positive and finite")));
                    }
                }
                Projection::Perspective {
                    yfov,
                    aspect_ratio: aspect,
                    znear,
                    zfar,
                }
            }
            gltf::camera::Projection::Orthographic(o) => {
                let (xmag, ymag, znear, zfar) = (o.xmag(), o.ymag(), o.znear(), o.zfar());
                if !(xmag.is_finite() && ymag.is_finite() && xmag != 0.0 && ymag != 0.0) {
                    return Err(fail(format!(
                        "xmag {xmag} and ymag {ymag} must be finite and non-zero"
                    )));
                }
                if !(znear.is_finite() && znear >= 0.0 && zfar.is_finite() && zfar > znear) {
                    return Err(fail(format!(
                        "znear {znear} and zfar {zfar} break 0 <= znear < zfar"
                    )));
                }
                Projection::Orthographic {
                    xmag: xmag.abs(),
                    ymag: ymag.abs(),
                    znear,
                    zfar,
                }
            }
        };
        // Orthonormalise the node's axes: cameras ignore scale (and shear).
        let linear = Mat3::from_mat4(world);
        let basis = (-linear.z_axis).try_normalize().and_then(|forward| {
            let right = forward.cross(linear.y_axis).try_normalize()?;
            Some((forward, right, right.cross(forward)))
        });
        let Some((forward, right, up)) = basis else {
            return Err(fail(
                "the node's transform is degenerate: no orientation can be derived".into(),
            ));
        };
        let rotation = Quat::from_mat3(&Mat3::from_cols(right, up, -forward)).normalize();
        let name = camera
            .name()
            .or(node.name())
            .map_or_else(|| format!("camera {}", camera.index()), str::to_owned);
        self.scene.cameras.push(Camera {
            name,
            position: world.transform_point3(Vec3::ZERO),
            rotation,
            projection,
        });
        Ok(())
    }
}
