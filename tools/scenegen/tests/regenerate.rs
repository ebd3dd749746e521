//! The committed assets are exactly what the generator writes, and it writes
//! the same bytes every time.

use std::path::{Path, PathBuf};
use std::process::Command;

const FILES: &[&str] = &[
    "bench.glb",
    "room.glb",
    "street.glb",
    "crevices.glb",
    "demo.glb",
    "plaza.glb",
    "foliage.glb",
    "forest.glb",
    "gallery.glb",
    "sky.hdr",
    "studio.hdr",
];

fn assets() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets")
}

fn generate_into(dir: &Path) {
    std::fs::create_dir_all(dir).unwrap();
    let status = Command::new(env!("CARGO_BIN_EXE_penumbra-scenegen"))
        .arg("--out")
        .arg(dir)
        .status()
        .expect("run penumbra-scenegen");
    assert!(status.success());
}

#[test]
fn assets_match_a_fresh_generation() {
    let base = std::env::temp_dir().join(format!("penumbra-scenegen-{}", std::process::id()));
    let (first, second) = (base.join("a"), base.join("b"));
    generate_into(&first);
    generate_into(&second);
    let mut stale = Vec::new();
    for file in FILES {
        let a = std::fs::read(first.join(file)).unwrap();
        let b = std::fs::read(second.join(file)).unwrap();
        assert_eq!(a, b, "{file} differs between two runs");
        assert!(a.len() < 1 << 20, "{file} is {} bytes", a.len());
        if std::fs::read(assets().join(file)).ok().as_ref() != Some(&a) {
            stale.push(*file);
        }
    }
    std::fs::remove_dir_all(&base).ok();
    assert!(
        stale.is_empty(),
        "assets/ is stale for {stale:?}: run `cargo run -p penumbra-scenegen`"
    );
}

#[test]
fn sky_is_an_equirectangular_gradient_with_a_sun() {
    let sky = image::load_from_memory(&std::fs::read(assets().join("sky.hdr")).unwrap())
        .unwrap()
        .to_rgb32f();
    assert_eq!((sky.width(), sky.height()), (256, 128));
    let luminance = |x: u32, y: u32| {
        let p = sky.get_pixel(x, y).0;
        0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2]
    };
    // Zenith is blue, the ground darker than the sky, and the sun the brightest texel.
    let zenith = sky.get_pixel(128, 0).0;
    assert!(zenith[2] > zenith[0]);
    assert!(luminance(128, 120) < luminance(128, 40));
    let brightest = (0..256)
        .flat_map(|x| (0..128).map(move |y| (x, y)))
        .map(|(x, y)| luminance(x, y))
        .fold(0.0f32, f32::max);
    assert!(brightest > 50.0, "no sun disk (max luminance {brightest})");
}
