//! Scene-loading errors. Every variant carries the file it came from and the
//! glTF element at fault, so a message alone is enough to find the problem.

use std::fmt;
use std::path::PathBuf;

/// A glTF element by index, with its name when the file gives one.
///
/// Displays as `3 "Wheel"`, or `3` when unnamed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ElementRef {
    /// Index of the element in its top-level glTF array.
    pub index: usize,
    /// The element's `name`, if any.
    pub name: Option<String>,
}

impl ElementRef {
    /// An element reference from an index and an optional name.
    pub fn new(index: usize, name: Option<&str>) -> Self {
        Self {
            index,
            name: name.map(str::to_owned),
        }
    }
}

impl fmt::Display for ElementRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.name {
            Some(name) => write!(f, "{} {:?}", self.index, name),
            None => write!(f, "{}", self.index),
        }
    }
}

/// One primitive of a glTF mesh.
///
/// Displays as `mesh 3 "Wheel" primitive 0`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PrimitiveRef {
    /// The mesh.
    pub mesh: ElementRef,
    /// Index of the primitive within the mesh.
    pub primitive: usize,
}

impl fmt::Display for PrimitiveRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "mesh {} primitive {}", self.mesh, self.primitive)
    }
}

/// Why a scene could not be loaded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SceneError {
    /// The scene file itself could not be read.
    #[error("{file}: cannot read the file: {source}")]
    Io {
        /// The file.
        file: String,
        /// The operating system's reason.
        #[source]
        source: std::io::Error,
    },

    /// The file is glTF, but not version 2 (glTF 1.0 is a different format:
    /// objects where 2.0 has arrays, GLSL shaders instead of PBR materials).
    #[error("{file}: glTF {version} is not supported, only glTF 2.0 (from {evidence}); convert the file to glTF 2.0 first")]
    UnsupportedVersion {
        /// The file.
        file: String,
        /// The version the file declares or implies, e.g. `1.0`.
        version: String,
        /// Where the version was read: `asset.version`, `asset.minVersion`,
        /// the GLB header, or the 1.0-style element that gave it away.
        evidence: String,
    },

    /// The file requires an extension this loader cannot honour (e.g. Draco
    /// mesh compression): drawing it without the extension would be wrong.
    #[error("{file}: extensionsRequired[{index}]: the required extension {extension} is not supported{}; supported required extensions: {}", extension_hint(extension), SUPPORTED_REQUIRED.join(", "))]
    UnsupportedExtension {
        /// The file.
        file: String,
        /// The extension's name, e.g. `KHR_draco_mesh_compression`.
        extension: String,
        /// Its position in `extensionsRequired`.
        index: usize,
    },

    /// The bytes are not a well-formed GLB container.
    #[error("{file}: not a valid GLB container: {reason}")]
    Container {
        /// The file.
        file: String,
        /// What is wrong with the header or chunks.
        reason: String,
    },

    /// The glTF JSON does not parse (syntax or schema); the message gives line and column.
    #[error("{file}: malformed glTF JSON: {message}")]
    Json {
        /// The file.
        file: String,
        /// The parser's message.
        message: String,
    },

    /// The glTF document breaks a rule of the specification (a dangling index,
    /// a missing required property, an unsupported required extension...).
    #[error("{file}: invalid glTF at {path}: {problem}{}", more_suffix(*more))]
    Validation {
        /// The file.
        file: String,
        /// JSON path of the first offending element, e.g. `meshes[0].primitives[1].indices`.
        path: String,
        /// What is wrong there.
        problem: String,
        /// How many further problems the document has.
        more: usize,
    },

    /// A buffer's data is missing, truncated or unreadable.
    #[error("{file}: buffer {buffer}: {problem}")]
    Buffer {
        /// The file.
        file: String,
        /// The buffer.
        buffer: ElementRef,
        /// What is wrong with it.
        problem: BufferProblem,
    },

    /// An accessor a primitive uses is malformed or holds unusable data
    /// (boxed: it is the largest variant and errors should stay cheap to return).
    #[error(transparent)]
    Accessor(Box<AccessorError>),

    /// A primitive cannot be turned into a triangle list.
    #[error("{file}: {at}: {problem}")]
    Primitive {
        /// The file.
        file: String,
        /// The primitive.
        at: PrimitiveRef,
        /// What is wrong.
        problem: PrimitiveProblem,
    },

    /// A node's transform or place in the hierarchy is unusable.
    #[error("{file}: node {node}: {problem}")]
    Node {
        /// The file.
        file: String,
        /// The node.
        node: ElementRef,
        /// What is wrong.
        problem: NodeProblem,
    },

    /// A KHR_lights_punctual light has out-of-range parameters.
    #[error("{file}: light {light} (on node {node}): {problem}")]
    Light {
        /// The file.
        file: String,
        /// The light.
        light: ElementRef,
        /// The node that places it.
        node: ElementRef,
        /// What is wrong.
        problem: String,
    },

    /// A camera has out-of-range parameters or a degenerate orientation.
    #[error("{file}: camera {camera} (on node {node}): {problem}")]
    Camera {
        /// The file.
        file: String,
        /// The camera.
        camera: ElementRef,
        /// The node that places it.
        node: ElementRef,
        /// What is wrong.
        problem: String,
    },

    /// The flattened scene would exceed a size limit (instancing can multiply a
    /// small file into a huge one).
    #[error("{file}: scene too large: {count} {what} exceed the limit of {limit}")]
    TooLarge {
        /// The file.
        file: String,
        /// What was counted (`vertices`, `indices`).
        what: &'static str,
        /// How many there would be.
        count: u64,
        /// The limit.
        limit: u64,
    },

    /// [`Scene::builtin`](super::Scene::builtin) was given a name it does not know.
    #[error("unknown built-in scene {name:?} (built-in scenes: {})", super::BUILTIN_SCENES.join(", "))]
    UnknownBuiltin {
        /// The name asked for.
        name: String,
    },

    /// [`Scene::from_name_or_path`](super::Scene::from_name_or_path) was given
    /// something that is neither a built-in name nor an existing file.
    #[error("{name:?} is neither a built-in scene ({}) nor an existing file", super::BUILTIN_SCENES.join(", "))]
    NoSuchScene {
        /// What was asked for.
        name: String,
    },
}

/// An accessor a primitive uses is malformed or holds unusable data.
#[derive(Debug, thiserror::Error)]
#[error("{file}: {at}, {semantic} (accessor {accessor}): {problem}")]
pub struct AccessorError {
    /// The file.
    pub file: String,
    /// The primitive that uses the accessor.
    pub at: PrimitiveRef,
    /// What the primitive uses it for: `POSITION`, `NORMAL`, `TEXCOORD_0`, `indices`...
    pub semantic: String,
    /// The accessor's index.
    pub accessor: usize,
    /// What is wrong.
    pub problem: AccessorProblem,
}

/// Extensions a file may list in `extensionsRequired` and still load.
pub(crate) const SUPPORTED_REQUIRED: &[&str] = &["KHR_lights_punctual", "KHR_mesh_quantization"];

/// What a known unsupported extension does, so the user knows what to convert.
fn extension_hint(extension: &str) -> &'static str {
    match extension {
        "KHR_draco_mesh_compression" | "EXT_meshopt_compression" => {
            " (its meshes are compressed: decompress the file first)"
        }
        "KHR_texture_basisu" | "EXT_texture_webp" | "MSFT_texture_dds" => {
            " (its textures use a format this loader cannot decode)"
        }
        _ => "",
    }
}

fn more_suffix(more: usize) -> String {
    match more {
        0 => String::new(),
        1 => " (and 1 more problem)".to_owned(),
        n => format!(" (and {n} more problems)"),
    }
}

/// What is wrong with a buffer.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BufferProblem {
    /// The external file could not be read (typically: it does not exist).
    #[error("cannot read {}: {source}", path.display())]
    Unreadable {
        /// The resolved path of the buffer file.
        path: PathBuf,
        /// The operating system's reason.
        #[source]
        source: std::io::Error,
    },
    /// Fewer bytes are available than `byteLength` declares.
    #[error("declares {expected} bytes but only {actual} are available")]
    Truncated {
        /// `byteLength`.
        expected: u64,
        /// Bytes actually present.
        actual: u64,
    },
    /// `byteLength` exceeds what this loader accepts.
    #[error("declares {length} bytes, more than the limit of {limit}")]
    TooLarge {
        /// `byteLength`.
        length: u64,
        /// The limit.
        limit: u64,
    },
    /// A `data:` URI that is not valid base64.
    #[error("malformed data URI: {reason}")]
    BadDataUri {
        /// What is wrong.
        reason: String,
    },
    /// A URI scheme other than `data:` or a relative path (e.g. `http:`).
    #[error("unsupported URI {uri:?} (only relative paths and base64 data URIs are supported)")]
    UnsupportedUri {
        /// The URI.
        uri: String,
    },
    /// The buffer has no URI but there is no GLB binary chunk to stand for it.
    #[error("has no URI and the file has no GLB binary chunk")]
    MissingBinChunk,
    /// An external file was referenced while loading from memory, where there is
    /// no directory to resolve it against.
    #[error("refers to the external file {uri:?}, but the scene was loaded from memory")]
    ExternalInMemory {
        /// The URI.
        uri: String,
    },
}

/// What is wrong with an accessor.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum AccessorProblem {
    /// Sparse accessors are not supported by this loader.
    #[error("sparse accessors are not supported")]
    Sparse,
    /// The accessor has no buffer view (and is not sparse).
    #[error("has no buffer view")]
    NoBufferView,
    /// Element type or component type is not the one this use requires.
    #[error("expected {expected}, found {found}")]
    Format {
        /// What the use requires.
        expected: &'static str,
        /// What the accessor declares.
        found: String,
    },
    /// `count` exceeds the per-accessor limit; checked before allocating.
    #[error("count {count} exceeds the limit of {limit}")]
    TooMany {
        /// `count`.
        count: u64,
        /// The limit.
        limit: u64,
    },
    /// `byteStride` smaller than one element.
    #[error("byte stride {stride} is smaller than the element size {element_size}")]
    Stride {
        /// The view's `byteStride`.
        stride: usize,
        /// Bytes per element.
        element_size: usize,
    },
    /// The accessor reads past the end of its buffer view.
    #[error(
        "reads up to byte {end} of buffer view {view}, which is only {view_length} bytes long"
    )]
    OutOfView {
        /// The buffer view.
        view: usize,
        /// One past the last byte read, relative to the view's start.
        end: u64,
        /// The view's `byteLength`.
        view_length: u64,
    },
    /// The accessor's buffer view reaches past the end of its buffer.
    #[error("its buffer view {view} ends at byte {end} of buffer {buffer}, which has only {buffer_length} bytes")]
    ViewOutOfBuffer {
        /// The buffer view.
        view: usize,
        /// One past the view's last byte within the buffer.
        end: u64,
        /// The buffer.
        buffer: usize,
        /// The buffer's length in bytes.
        buffer_length: u64,
    },
    /// An element holds NaN or an infinity.
    #[error("element {element} is not finite (NaN or infinite)")]
    NonFinite {
        /// Index of the first offending element.
        element: usize,
    },
    /// An index refers past the last vertex.
    #[error("index {index} at position {position} is out of range (the primitive has {vertex_count} vertices)")]
    IndexOutOfRange {
        /// Position of the first offending entry in the index accessor.
        position: usize,
        /// Its value.
        index: u32,
        /// The primitive's vertex count (the POSITION accessor's count).
        vertex_count: usize,
    },
    /// A vertex attribute's count differs from POSITION's.
    #[error("has {count} elements but POSITION has {expected}")]
    CountMismatch {
        /// This attribute's count.
        count: usize,
        /// POSITION's count.
        expected: usize,
    },
}

/// What is wrong with a primitive.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PrimitiveProblem {
    /// A triangle list whose vertex or index count is not a multiple of three.
    #[error("{count} {what} do not make whole triangles (not a multiple of 3)")]
    NotTriangles {
        /// The count.
        count: usize,
        /// `indices` or `vertices`.
        what: &'static str,
    },
}

/// What is wrong with a node.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum NodeProblem {
    /// A transform holds NaN or an infinity (the JSON can hold none, but numbers
    /// beyond f32's range become infinite).
    #[error("its {part} is not finite (NaN or infinite)")]
    NonFiniteTransform {
        /// `matrix`, `translation`, `rotation`, `scale` or `world transform`.
        part: &'static str,
    },
    /// A rotation quaternion of zero length cannot be normalised.
    #[error("its rotation quaternion has zero length")]
    ZeroRotation,
    /// The node hierarchy is not a forest.
    #[error("it is reached twice: it has more than one parent or lies on a cycle")]
    NotATree,
    /// The world transform maps finite model positions to infinite ones.
    #[error("the world transform makes positions of mesh {mesh} overflow to infinity")]
    WorldOverflow {
        /// The mesh placed by the node.
        mesh: ElementRef,
    },
}
