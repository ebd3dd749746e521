//! A small glTF 2.0 writer: materials (matte, or alpha-tested with an
//! embedded PNG), shared geometry, nodes, KHR_lights_punctual lights and
//! perspective cameras, packed as GLB.
//!
//! Output is deterministic: arrays keep insertion order, JSON objects are
//! serde_json's sorted maps, and every float is written in its shortest
//! round-trip form.

use std::collections::BTreeMap;

use glam::{Mat3, Quat, Vec2, Vec3};
use serde_json::{json, Map, Value};

use crate::shapes::Shape;

/// A float as JSON, written in its shortest f32 form (`0.1`, not `0.10000000149011612`).
pub fn num(x: f32) -> Value {
    let shortest: f64 = x.to_string().parse().unwrap_or(0.0);
    Value::from(shortest)
}

fn vec3(v: Vec3) -> Value {
    Value::Array(v.to_array().into_iter().map(num).collect())
}

/// Where a node sits: translation, rotation and scale (glTF order T * R * S).
#[derive(Debug, Clone, Copy)]
pub struct Place {
    pub translation: Vec3,
    pub rotation: Quat,
    pub scale: Vec3,
}

impl Place {
    /// At `translation`, scaled by `scale`, turned `yaw` radians about +Y.
    pub fn new(translation: Vec3, scale: Vec3, yaw: f32) -> Place {
        Place {
            translation,
            rotation: Quat::from_rotation_y(yaw),
            scale,
        }
    }

    fn write(&self, node: &mut Map<String, Value>) {
        if self.translation != Vec3::ZERO {
            node.insert("translation".into(), vec3(self.translation));
        }
        if self.rotation != Quat::IDENTITY {
            let q = self.rotation.normalize().to_array();
            node.insert(
                "rotation".into(),
                Value::Array(q.into_iter().map(num).collect()),
            );
        }
        if self.scale != Vec3::ONE {
            node.insert("scale".into(), vec3(self.scale));
        }
    }
}

/// Rotation that turns a node's -Z (where glTF lights and cameras point)
/// towards `forward`, keeping its +Y as close to world +Y as possible.
fn facing(forward: Vec3) -> Quat {
    let forward = forward.normalize();
    let up = if forward.cross(Vec3::Y).length_squared() < 1e-8 {
        Vec3::Z
    } else {
        Vec3::Y
    };
    let right = forward.cross(up).normalize();
    let up = right.cross(forward);
    Quat::from_mat3(&Mat3::from_cols(right, up, -forward)).normalize()
}

/// A named shape generator; the name identifies the geometry within a file.
pub type Geometry = (&'static str, fn() -> Shape);

/// Geometry written once: accessor indices of positions, normals, texture
/// coordinates (for textured shapes) and indices.
#[derive(Debug, Clone, Copy)]
struct GeometryAccessors {
    positions: usize,
    normals: usize,
    uvs: Option<usize>,
    indices: usize,
}

impl GeometryAccessors {
    /// A glTF primitive drawing this geometry with `material`.
    fn primitive(&self, material: usize) -> Value {
        let mut attributes = json!({ "POSITION": self.positions, "NORMAL": self.normals });
        if let Some(uvs) = self.uvs {
            attributes["TEXCOORD_0"] = uvs.into();
        }
        json!({ "attributes": attributes, "indices": self.indices, "material": material })
    }
}

/// Accumulates one glTF document and its binary chunk.
#[derive(Default)]
pub struct Builder {
    bin: Vec<u8>,
    buffer_views: Vec<Value>,
    accessors: Vec<Value>,
    meshes: Vec<Value>,
    materials: Vec<Value>,
    nodes: Vec<Value>,
    cameras: Vec<Value>,
    lights: Vec<Value>,
    images: Vec<Value>,
    textures: Vec<Value>,
    samplers: Vec<Value>,
    geometries: BTreeMap<String, GeometryAccessors>,
    mesh_for: BTreeMap<(String, usize), usize>,
    model_for: BTreeMap<String, usize>,
}

impl Builder {
    /// Adds a matte material with linear base colour `rgb`; returns its index.
    pub fn material(&mut self, name: &str, rgb: [f32; 3]) -> usize {
        self.materials.push(json!({
            "name": name,
            "pbrMetallicRoughness": {
                "baseColorFactor": [num(rgb[0]), num(rgb[1]), num(rgb[2]), 1],
                "metallicFactor": 0,
                "roughnessFactor": num(0.8),
            }
        }));
        self.materials.len() - 1
    }

    /// Adds a PNG image as a texture sampled bilinearly with REPEAT wrap
    /// and no mipmaps (what the renderer does with every base colour
    /// texture); returns the texture's index.
    pub fn png_texture(&mut self, name: &str, png: &[u8]) -> usize {
        let view = self.view(png, None);
        self.images
            .push(json!({ "name": name, "bufferView": view, "mimeType": "image/png" }));
        if self.samplers.is_empty() {
            // LINEAR (9729) both ways, REPEAT (10497) both ways.
            self.samplers.push(json!({
                "magFilter": 9729,
                "minFilter": 9729,
                "wrapS": 10497,
                "wrapT": 10497,
            }));
        }
        self.textures.push(json!({
            "name": name,
            "sampler": 0,
            "source": self.images.len() - 1,
        }));
        self.textures.len() - 1
    }

    /// Adds a double-sided, alpha-tested material (glTF `MASK` at `cutoff`)
    /// whose base colour is `rgb` times `texture`; returns its index.
    pub fn masked_material(
        &mut self,
        name: &str,
        rgb: [f32; 3],
        texture: usize,
        cutoff: f32,
    ) -> usize {
        self.materials.push(json!({
            "name": name,
            "alphaMode": "MASK",
            "alphaCutoff": num(cutoff),
            "doubleSided": true,
            "pbrMetallicRoughness": {
                "baseColorFactor": [num(rgb[0]), num(rgb[1]), num(rgb[2]), 1],
                "baseColorTexture": { "index": texture },
                "metallicFactor": 0,
                "roughnessFactor": num(0.8),
            }
        }));
        self.materials.len() - 1
    }

    /// Appends `bytes` (4-byte aligned) as a buffer view; `target` for vertex
    /// and index data, `None` for an image.
    fn view(&mut self, bytes: &[u8], target: Option<u32>) -> usize {
        self.bin.resize(self.bin.len().next_multiple_of(4), 0);
        let mut view = json!({
            "buffer": 0,
            "byteOffset": self.bin.len(),
            "byteLength": bytes.len(),
        });
        if let Some(target) = target {
            view["target"] = target.into();
        }
        self.buffer_views.push(view);
        self.bin.extend_from_slice(bytes);
        self.buffer_views.len() - 1
    }

    /// Writes `floats` as vertex data; returns a float accessor of `count`
    /// elements of `kind` (`"VEC3"`, say) over it, not yet added.
    fn float_accessor(
        &mut self,
        floats: impl Iterator<Item = f32>,
        count: usize,
        kind: &str,
    ) -> Value {
        let bytes: Vec<u8> = floats.flat_map(f32::to_le_bytes).collect();
        let view = self.view(&bytes, Some(34962));
        json!({
            "bufferView": view,
            "componentType": 5126,
            "count": count,
            "type": kind,
        })
    }

    fn vec2_accessor(&mut self, data: &[Vec2]) -> usize {
        let accessor =
            self.float_accessor(data.iter().flat_map(|v| v.to_array()), data.len(), "VEC2");
        self.accessors.push(accessor);
        self.accessors.len() - 1
    }

    fn vec3_accessor(&mut self, data: &[Vec3], with_bounds: bool) -> usize {
        let mut accessor =
            self.float_accessor(data.iter().flat_map(|v| v.to_array()), data.len(), "VEC3");
        if with_bounds {
            let min = data.iter().fold(Vec3::INFINITY, |a, &b| a.min(b));
            let max = data.iter().fold(Vec3::NEG_INFINITY, |a, &b| a.max(b));
            accessor["min"] = vec3(min);
            accessor["max"] = vec3(max);
        }
        self.accessors.push(accessor);
        self.accessors.len() - 1
    }

    fn index_accessor(&mut self, indices: &[u32], vertex_count: usize) -> usize {
        let (bytes, component): (Vec<u8>, u32) = if vertex_count <= usize::from(u16::MAX) {
            let bytes = indices
                .iter()
                .flat_map(|&i| (i as u16).to_le_bytes())
                .collect();
            (bytes, 5123)
        } else {
            (indices.iter().flat_map(|i| i.to_le_bytes()).collect(), 5125)
        };
        let view = self.view(&bytes, Some(34963));
        self.accessors.push(json!({
            "bufferView": view,
            "componentType": component,
            "count": indices.len(),
            "type": "SCALAR",
        }));
        self.accessors.len() - 1
    }

    /// Writes `geometry`'s shape the first time its name is seen; returns its accessors.
    fn geometry(&mut self, geometry: Geometry) -> GeometryAccessors {
        if let Some(&g) = self.geometries.get(geometry.0) {
            return g;
        }
        let shape = (geometry.1)();
        let positions = self.vec3_accessor(&shape.positions, true);
        let normals = self.vec3_accessor(&shape.normals, false);
        let uvs = (!shape.uvs.is_empty()).then(|| self.vec2_accessor(&shape.uvs));
        let g = GeometryAccessors {
            positions,
            normals,
            uvs,
            indices: self.index_accessor(&shape.indices, shape.positions.len()),
        };
        self.geometries.insert(geometry.0.to_owned(), g);
        g
    }

    /// Places `geometry` with `material`; one glTF mesh serves each
    /// (geometry, material) pair, and all share the geometry's accessors.
    pub fn object(&mut self, name: &str, geometry: Geometry, material: usize, place: Place) {
        let key = (geometry.0.to_owned(), material);
        let mesh = match self.mesh_for.get(&key) {
            Some(&m) => m,
            None => {
                let g = self.geometry(geometry);
                self.meshes.push(json!({
                    "name": geometry.0,
                    "primitives": [g.primitive(material)]
                }));
                let m = self.meshes.len() - 1;
                self.mesh_for.insert(key, m);
                m
            }
        };
        self.mesh_node(name, mesh, place);
    }

    /// Places a model of several parts, each a geometry with its material,
    /// as one node: one glTF mesh with a primitive per part serves every
    /// placement of the model named `model` (instancing).
    pub fn model(&mut self, name: &str, model: &str, parts: &[(Geometry, usize)], place: Place) {
        let mesh = match self.model_for.get(model) {
            Some(&m) => m,
            None => {
                let primitives: Vec<Value> = parts
                    .iter()
                    .map(|&(geometry, material)| self.geometry(geometry).primitive(material))
                    .collect();
                self.meshes
                    .push(json!({ "name": model, "primitives": primitives }));
                let m = self.meshes.len() - 1;
                self.model_for.insert(model.to_owned(), m);
                m
            }
        };
        self.mesh_node(name, mesh, place);
    }

    fn mesh_node(&mut self, name: &str, mesh: usize, place: Place) {
        let mut node = Map::new();
        node.insert("name".into(), name.into());
        node.insert("mesh".into(), mesh.into());
        place.write(&mut node);
        self.nodes.push(Value::Object(node));
    }

    fn light_node(&mut self, name: &str, light: Value, position: Vec3, rotation: Quat) {
        self.lights.push(light);
        let mut node = Map::new();
        node.insert("name".into(), name.into());
        node.insert(
            "extensions".into(),
            json!({ "KHR_lights_punctual": { "light": self.lights.len() - 1 } }),
        );
        Place {
            translation: position,
            rotation,
            scale: Vec3::ONE,
        }
        .write(&mut node);
        self.nodes.push(Value::Object(node));
    }

    /// A directional light travelling along `direction`; `angular_radius` in radians.
    pub fn sun(
        &mut self,
        name: &str,
        direction: Vec3,
        rgb: [f32; 3],
        lux: f32,
        angular_radius: f32,
    ) {
        let light = json!({
            "name": name,
            "type": "directional",
            "color": rgb.map(num),
            "intensity": num(lux),
            "extras": { "angular_radius": num(angular_radius) },
        });
        self.light_node(name, light, Vec3::ZERO, facing(direction));
    }

    /// A point light with a spherical emitter of `source_radius` meters.
    pub fn point(
        &mut self,
        name: &str,
        position: Vec3,
        rgb: [f32; 3],
        candela: f32,
        range: f32,
        source_radius: f32,
    ) {
        let light = json!({
            "name": name,
            "type": "point",
            "color": rgb.map(num),
            "intensity": num(candela),
            "range": num(range),
            "extras": { "source_radius": num(source_radius) },
        });
        self.light_node(name, light, position, Quat::IDENTITY);
    }

    /// A spot light; cone angles in radians from the axis.
    #[allow(clippy::too_many_arguments)]
    pub fn spot(
        &mut self,
        name: &str,
        position: Vec3,
        direction: Vec3,
        rgb: [f32; 3],
        candela: f32,
        range: f32,
        cone: (f32, f32),
        source_radius: f32,
    ) {
        let light = json!({
            "name": name,
            "type": "spot",
            "color": rgb.map(num),
            "intensity": num(candela),
            "range": num(range),
            "spot": { "innerConeAngle": num(cone.0), "outerConeAngle": num(cone.1) },
            "extras": { "source_radius": num(source_radius) },
        });
        self.light_node(name, light, position, facing(direction));
    }

    /// A perspective camera at `eye` looking at `target`, for 16:9 images.
    pub fn camera(&mut self, name: &str, eye: Vec3, target: Vec3, yfov: f32, zfar: f32) {
        self.cameras.push(json!({
            "name": name,
            "type": "perspective",
            "perspective": {
                "yfov": num(yfov),
                "aspectRatio": num(16.0 / 9.0),
                "znear": num(0.1),
                "zfar": num(zfar),
            }
        }));
        let mut node = Map::new();
        node.insert("name".into(), name.into());
        node.insert("camera".into(), (self.cameras.len() - 1).into());
        Place {
            translation: eye,
            rotation: facing(target - eye),
            scale: Vec3::ONE,
        }
        .write(&mut node);
        self.nodes.push(Value::Object(node));
    }

    /// The finished GLB file.
    pub fn finish(mut self, scene_name: &str) -> Vec<u8> {
        self.bin.resize(self.bin.len().next_multiple_of(4), 0);
        let all_nodes: Vec<usize> = (0..self.nodes.len()).collect();
        let mut document = json!({
            "asset": { "version": "2.0", "generator": "penumbra-scenegen" },
            "extensionsUsed": ["KHR_lights_punctual"],
            "extensions": { "KHR_lights_punctual": { "lights": self.lights } },
            "scene": 0,
            "scenes": [{ "name": scene_name, "nodes": all_nodes }],
            "nodes": self.nodes,
            "meshes": self.meshes,
            "materials": self.materials,
            "cameras": self.cameras,
            "accessors": self.accessors,
            "bufferViews": self.buffer_views,
            "buffers": [{ "byteLength": self.bin.len() }],
        });
        // Only scenes with textures name them, so the others keep their bytes.
        for (key, list) in [
            ("images", self.images),
            ("samplers", self.samplers),
            ("textures", self.textures),
        ] {
            if !list.is_empty() {
                document[key] = Value::Array(list);
            }
        }
        let mut json = serde_json::to_vec(&document).unwrap_or_default();
        // GLB pads the JSON chunk with spaces and the BIN chunk with zeros.
        json.resize(json.len().next_multiple_of(4), b' ');
        let total = 12 + 8 + json.len() + 8 + self.bin.len();
        let mut out = Vec::with_capacity(total);
        out.extend_from_slice(b"glTF");
        out.extend_from_slice(&2u32.to_le_bytes());
        out.extend_from_slice(&(total as u32).to_le_bytes());
        out.extend_from_slice(&(json.len() as u32).to_le_bytes());
        out.extend_from_slice(b"JSON");
        out.extend_from_slice(&json);
        out.extend_from_slice(&(self.bin.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&self.bin);
        out
    }
}
