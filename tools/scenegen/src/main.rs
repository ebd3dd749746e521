//! `penumbra-scenegen`: writes the project's own scenes (`.glb`) and
//! environment maps (`sky.hdr`, `studio.hdr`) into `assets/`. Output is
//! byte-identical from run to run, so the files in the repository can be
//! checked against a fresh generation.
//!
//! Usage: `cargo run -p penumbra-scenegen [-- [--out DIR] [NAME...]]`, where
//! NAME is one of `bench room street crevices demo plaza foliage forest gallery sky studio`
//! (default: all).

// Every unsafe block says why it is sound (issue 15); keep it that way.
#![warn(clippy::undocumented_unsafe_blocks)]

mod glb;
mod scenes;
mod sculpts;
mod shapes;
mod sky;
mod trees;

use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::Parser;

/// Everything this tool writes, by name.
const OUTPUTS: &[&str] = &[
    "bench", "room", "street", "crevices", "demo", "plaza", "foliage", "forest", "gallery", "sky",
    "studio",
];

#[derive(Parser)]
#[command(about = "Writes Penumbra's generated scenes and environment maps")]
struct Args {
    /// Output directory (default: the workspace's assets/).
    #[arg(long)]
    out: Option<PathBuf>,
    /// What to write: bench, room, street, crevices, demo, plaza, foliage, forest, gallery, sky, studio
    /// (default: all).
    names: Vec<String>,
}

fn generate(name: &str) -> anyhow::Result<(String, Vec<u8>)> {
    let bytes = match name {
        "bench" => scenes::bench(),
        "room" => scenes::room(),
        "street" => scenes::street(),
        "crevices" => scenes::crevices(),
        "demo" => scenes::demo(),
        "plaza" => scenes::plaza(),
        "foliage" => scenes::foliage()?,
        "forest" => scenes::forest()?,
        "gallery" => scenes::gallery(),
        "sky" => {
            let toward_sun = -scenes::sun_travel(scenes::MAIN_SUN.0, scenes::MAIN_SUN.1);
            return Ok(("sky.hdr".to_owned(), sky::sky_hdr(toward_sun.to_array())?));
        }
        "studio" => {
            // The light 40 degrees up, towards azimuth 120 (-X, +Z side).
            let (e, a) = (40f32.to_radians(), 120f32.to_radians());
            let light = [e.cos() * a.cos(), e.sin(), e.cos() * a.sin()];
            return Ok(("studio.hdr".to_owned(), sky::studio_hdr(light)?));
        }
        other => bail!("unknown output {other:?}; known: {}", OUTPUTS.join(", ")),
    };
    Ok((format!("{name}.glb"), bytes))
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let out = args
        .out
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets")));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let names: Vec<&str> = if args.names.is_empty() {
        OUTPUTS.to_vec()
    } else {
        args.names.iter().map(String::as_str).collect()
    };
    for name in names {
        let (file, bytes) = generate(name)?;
        let path = out.join(&file);
        std::fs::write(&path, &bytes).with_context(|| format!("writing {}", path.display()))?;
        println!("{} ({} bytes)", path.display(), bytes.len());
    }
    Ok(())
}
