//! Feeds arbitrary bytes to the scene loader: any input must give a scene or
//! an error, never a panic, a hang or an unbounded allocation.
//!
//! External buffers and images resolve against `PENUMBRA_FUZZ_FILES` when it
//! is set (scripts/fuzz.sh points it at the side files of the seed scenes), so
//! mutations of `.gltf` seeds reach past their buffer references.

#![no_main]

use std::path::PathBuf;
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use penumbra_passes::scene::Scene;

fn side_files() -> Option<&'static PathBuf> {
    static DIR: OnceLock<Option<PathBuf>> = OnceLock::new();
    DIR.get_or_init(|| std::env::var_os("PENUMBRA_FUZZ_FILES").map(PathBuf::from))
        .as_ref()
}

fuzz_target!(|data: &[u8]| {
    let _ = match side_files() {
        Some(base) => Scene::load_from_slice_with_base(data, "fuzz.gltf", base),
        None => Scene::load_from_slice(data, "fuzz.gltf"),
    };
});
