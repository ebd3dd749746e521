//! The all-views accuracy sweep of issue 16: every built-in scene × camera ×
//! light with the default filter and bias, against the reference, with
//! limits that hold per view, never pooled (see `penumbra_tests::accuracy`):
//!
//! - hard shadows: at most 0.5 % of a light's lit receivers misclassified;
//! - PCSS: mean absolute error at most 0.01 against the light's physical
//!   truth, and the same within 8 texels of a cube-face edge;
//! - AO: signed error at most 0.03 over pixels whose exact visibility is
//!   below 0.9, and no 8-pixel border band worse than the interior by more
//!   than 0.01.
//!
//! `plaza` (256 lamps) is swept too, its lights judged like any other.
//!
//! A few views do not meet a limit yet. Each is listed in [`KNOWN_GAPS`]
//! with the level it measures today (plus a margin for another machine's
//! rounding) as its ceiling, so the gap can only shrink; the test says when
//! one closes, so that its entry goes. Images of every view (rendered |
//! exact | signed difference) are written to `target/accuracy`.

use penumbra_tests::accuracy::{sweep_scene, ViewReport, MIN_OCCLUDED, MIN_RECEIVERS};

/// Hard shadows: the largest misclassified fraction of lit receivers.
const HARD_LIMIT: f64 = 0.005;
/// PCSS: the largest mean absolute error.
const PCSS_LIMIT: f64 = 0.01;
/// AO: the largest mean signed error where the truth is below 0.9.
const AO_SIGNED_LIMIT: f64 = 0.03;
/// AO: how much worse than the interior a border band may be.
const AO_BAND_LIMIT: f64 = 0.01;

/// What a limit is about.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Metric {
    /// Hard shadows of a light.
    Hard,
    /// PCSS of a light (its worst of all pixels and face-edge pixels).
    Pcss,
    /// AO's signed error.
    AoSigned,
    /// AO's worst border band, less the interior.
    AoBand,
}

/// A view that does not meet a limit yet (issue 16 is open for it).
struct Gap {
    scene: &'static str,
    camera: usize,
    /// The light's name, "AO", or "*": every light of the view (a scene
    /// whose lights all share one cause).
    subject: &'static str,
    metric: Metric,
    /// Today's level plus a margin for another machine's rounding.
    ceiling: f64,
}

/// Measured 2026-12-17 (`cargo test -p penumbra-tests --test
/// accuracy_sweep -- --nocapture`), ceilings about 15 % above; the
/// directional lights' entries 2026-12-18, with the cascades fitted to the
/// visible depth range (the default since; before, over the whole view
/// depth, bench's overview missed the hard limit at 0.55 % and street's
/// low sun measured 1.09 % / 1.23 % hard and 0.0134 / 0.0132 PCSS):
/// - the grazing 12° sun of `street` (facades seen edge-on by the light)
///   misses the hard-shadow limit; so do the nearest lamps' pools in
///   `street` (some 8 pixels along a kerb's side, a face smaller than a
///   texel at grazing light, since the automatic bias's normal offset
///   shrinks there); the low sun's PCSS penumbrae are still too wide
///   from street level;
/// - screen-space AO still under-occludes at contacts and behind thin
///   occluders (what no visible surface shows: the underside of a ball, a
///   shelf board seen edge-on), and in the border bands of `room`, where
///   the occluders of a wall seen edge-on lie behind the camera.
const KNOWN_GAPS: &[Gap] = &[
    gap("street", 0, "low sun", Metric::Hard, 0.006),
    gap("street", 1, "low sun", Metric::Hard, 0.01),
    gap("street", 0, "low sun", Metric::Pcss, 0.012),
    // 0.0099 here, at the limit: kept for machines that round differently.
    gap("street", 1, "low sun", Metric::Pcss, 0.0115),
    gap("crevices", 0, "AO", Metric::AoSigned, 0.08),
    gap("crevices", 1, "AO", Metric::AoSigned, 0.05),
    gap("bench", 0, "AO", Metric::AoSigned, 0.15),
    gap("bench", 1, "AO", Metric::AoSigned, 0.19),
    gap("demo", 0, "AO", Metric::AoSigned, 0.056),
    gap("room", 0, "AO", Metric::AoSigned, 0.13),
    gap("room", 1, "AO", Metric::AoSigned, 0.1),
    gap("street", 0, "AO", Metric::AoSigned, 0.28),
    gap("street", 1, "AO", Metric::AoSigned, 0.27),
    gap("crevices", 1, "AO", Metric::AoBand, 0.042),
    gap("room", 0, "AO", Metric::AoBand, 0.21),
    gap("room", 1, "AO", Metric::AoBand, 0.2),
    // `plaza`'s 256 lamps each light a few hundred to 2,400 pixels of a
    // 320x180 view, so their tiles are small (sized by that footprint) and
    // the thin shadows of the posts are a few pixels wide: edge pixels are
    // a large share of each light's receivers (worst lamp per camera).
    gap("plaza", 0, "*", Metric::Hard, 0.017),
    gap("plaza", 0, "*", Metric::Pcss, 0.022),
    gap("plaza", 1, "*", Metric::Hard, 0.021),
    gap("plaza", 1, "*", Metric::Pcss, 0.015),
    gap("plaza", 0, "AO", Metric::AoSigned, 0.21),
    gap("plaza", 1, "AO", Metric::AoSigned, 0.165),
    // `foliage`'s leaf shadows are mostly edge: hundreds of leaves a few
    // texels across, each cut out of its card at the texture's resolution,
    // so the misclassified pixels lie scattered along leaf outlines, both
    // ways (target/accuracy/foliage-*-hard.png), not in any region.
    gap("foliage", 0, "sun", Metric::Hard, 0.026),
    gap("foliage", 1, "sun", Metric::Hard, 0.0285),
    gap("foliage", 0, "sun", Metric::Pcss, 0.025),
    gap("foliage", 1, "sun", Metric::Pcss, 0.0228),
];

const fn gap(
    scene: &'static str,
    camera: usize,
    subject: &'static str,
    metric: Metric,
    ceiling: f64,
) -> Gap {
    Gap {
        scene,
        camera,
        subject,
        metric,
        ceiling,
    }
}

/// The known gap of a view's subject: its own entry, else its scene's
/// entry for every light (`*`, whose `bool` is true: not closed by one light).
fn ceiling(scene: &str, camera: usize, subject: &str, metric: Metric) -> Option<(f64, bool)> {
    let of = |name: &str| {
        KNOWN_GAPS.iter().find(|g| {
            g.scene == scene && g.camera == camera && g.subject == name && g.metric == metric
        })
    };
    of(subject)
        .map(|g| (g.ceiling, false))
        .or_else(|| (subject != "AO").then(|| of("*").map(|g| (g.ceiling, true)))?)
}

/// Judges one value: `Err` when it exceeds its limit (or its known gap's
/// ceiling); a note when a known gap has closed.
fn judge(
    view: &ViewReport,
    subject: &str,
    metric: Metric,
    value: f64,
    limit: f64,
    failures: &mut Vec<String>,
) {
    let name = format!(
        "{} camera {} `{subject}` {metric:?}",
        view.scene, view.camera
    );
    match ceiling(&view.scene, view.camera, subject, metric) {
        Some((c, _)) if value > c => failures.push(format!(
            "{name}: {value:.4} is above its known gap's ceiling {c:.4} (limit {limit})"
        )),
        Some((_, false)) if value <= limit => eprintln!(
            "note: {name}: {value:.4} now meets the limit {limit}: remove its KNOWN_GAPS entry"
        ),
        Some(_) => {}
        None if value > limit => failures.push(format!("{name}: {value:.4} > {limit}")),
        None => {}
    }
}

fn check_scene(name: &str) {
    let views: Vec<ViewReport> = sweep_scene(name);
    let mut failures = Vec::new();
    for v in &views {
        for line in v.lines() {
            eprintln!("{line}");
        }
        for l in v.lights.iter().filter(|l| l.receivers >= MIN_RECEIVERS) {
            let hard = l.hard_fraction();
            judge(v, &l.name, Metric::Hard, hard, HARD_LIMIT, &mut failures);
            let pcss = l
                .pcss_face_edges
                .map_or(l.pcss_mae, |(e, _)| e.max(l.pcss_mae));
            judge(v, &l.name, Metric::Pcss, pcss, PCSS_LIMIT, &mut failures);
        }
        if v.ao.occluded_pixels >= MIN_OCCLUDED {
            let signed = v.ao.occluded_signed;
            judge(
                v,
                "AO",
                Metric::AoSigned,
                signed,
                AO_SIGNED_LIMIT,
                &mut failures,
            );
        }
        let worst_band = v.ao.worst_band();
        judge(
            v,
            "AO",
            Metric::AoBand,
            worst_band,
            AO_BAND_LIMIT,
            &mut failures,
        );
    }
    assert!(
        failures.is_empty(),
        "{name}: {} view limit(s) not met:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn bench() {
    check_scene("bench");
}

#[test]
fn demo() {
    check_scene("demo");
}

#[test]
fn crevices() {
    check_scene("crevices");
}

#[test]
fn room() {
    check_scene("room");
}

#[test]
fn street() {
    check_scene("street");
}

/// 256 local lights, each judged where it reaches enough of a view.
#[test]
fn plaza() {
    check_scene("plaza");
}

/// Alpha-tested leaves: their cut-outs in the image and in the shadows
/// against the reference's cut-out rays.
#[test]
fn foliage() {
    check_scene("foliage");
}
