//! The project's own scenes, compiled in with `include_bytes!` so the program
//! finds them from any working directory. `tools/scenegen` writes them into
//! `assets/`; a test checks these copies match a fresh generation.

macro_rules! asset {
    ($file:literal) => {
        include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/", $file))
    };
}

/// Names accepted by [`Scene::builtin`](super::Scene::builtin).
pub const BUILTIN_SCENES: &[&str] = &[
    "bench", "room", "street", "crevices", "demo", "plaza", "foliage", "forest", "gallery",
];

/// The GLB bytes of a built-in scene, or `None` for an unknown name.
pub fn builtin_scene_bytes(name: &str) -> Option<&'static [u8]> {
    let bytes: &'static [u8] = match name {
        "bench" => asset!("bench.glb"),
        "room" => asset!("room.glb"),
        "street" => asset!("street.glb"),
        "crevices" => asset!("crevices.glb"),
        "demo" => asset!("demo.glb"),
        "plaza" => asset!("plaza.glb"),
        "foliage" => asset!("foliage.glb"),
        "forest" => asset!("forest.glb"),
        "gallery" => asset!("gallery.glb"),
        _ => return None,
    };
    Some(bytes)
}

/// The built-in sky environment map: an equirectangular Radiance HDR image
/// (`assets/sky.hdr`, layout documented in `assets/README.md`), to be decoded
/// by the consumer (e.g. with the `image` crate's `hdr` feature).
pub fn builtin_sky_hdr() -> &'static [u8] {
    asset!("sky.hdr")
}
