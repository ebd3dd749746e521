//! The embedding example's `--pin` mode: the host's two frames match the
//! goldens kept beside the example, and a changed or missing golden fails
//! the run with the figures and, for the changed frame only, its actual and
//! difference images.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The size the committed goldens were blessed at.
const SIZE: &str = "128x96";

fn pin(dir: &Path, extra: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_penumbra-embed-example"))
        .args(["--validation", "--size", SIZE, "--pin"])
        .arg(dir)
        .args(extra)
        .output()
        .expect("running the embedding example")
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn pinned_frames_match_the_committed_goldens() {
    let goldens = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("goldens");
    let o = pin(&goldens, &[]);
    let out = text(&o);
    assert!(o.status.success(), "{out}");
    assert!(out.contains("2 pinned frame(s) match"), "{out}");
    // The layer reports through its default callback on the host's instance.
    assert!(!out.contains("Validation Error"), "{out}");
}

#[test]
fn a_changed_or_missing_golden_fails_with_images() {
    let dir = std::env::temp_dir().join(format!("penumbra-embed-pin-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let o = pin(&dir, &["--bless"]);
    assert!(o.status.success(), "{}", text(&o));
    let (camera, above) = (dir.join("camera.png"), dir.join("above.png"));
    assert!(camera.is_file() && above.is_file(), "{}", text(&o));

    // A lost 16x16 object in one golden, the other golden gone.
    let mut golden = image::open(&above).unwrap().to_rgba8();
    for y in 40..56 {
        for x in 56..72 {
            golden.put_pixel(x, y, image::Rgba([255, 0, 255, 255]));
        }
    }
    golden.save(&above).unwrap();
    std::fs::remove_file(&camera).unwrap();

    let o = pin(&dir, &[]);
    let out = text(&o);
    assert!(!o.status.success(), "{out}");
    assert!(out.contains("2 of 2 pinned frame(s) changed"), "{out}");
    assert!(
        out.contains("camera: no golden") && out.contains("--bless"),
        "{out}"
    );
    assert!(
        out.contains("above: ") && out.contains("visibly changed"),
        "{out}"
    );
    let failures = dir.join("failures");
    let actual = image::open(failures.join("above-actual.png")).unwrap();
    assert_eq!((actual.width(), actual.height()), (128, 96));
    let difference = image::open(failures.join("above-difference.png")).unwrap();
    assert_eq!((difference.width(), difference.height()), (128, 96));
    assert!(
        !failures.join("camera-actual.png").exists(),
        "a frame without a golden has nothing to show"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
