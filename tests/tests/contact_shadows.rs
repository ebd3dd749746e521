//! Shadows at contacts, scored against the reference tracer in the contact
//! zone (within 4 px of a caster–receiver crease, `penumbra_tests::contact`)
//! and elsewhere, with the hard filter.
//!
//! - The maps themselves (issue 16): at most [`CONTACT_ZONE_LIMIT`] of the
//!   contact zone's receivers misclassified with the default bias.
//!
//! Screen-space contact shadows (issue 20):
//! - With the map switched off (a constant bias of a whole depth unit), the
//!   march alone must put shadow where the truth has it at contacts, and
//!   almost nowhere else.
//! - The contact-gap sweep: the default bias and normal offsets of 2 and 4
//!   texels (whose shadows detach from their casters), each without and
//!   with contact shadows. With the default bias they must cut the
//!   contact-zone error by a tenth at least, and they must not shadow lit
//!   surfaces away from contacts (a march that shadows its own receiver
//!   would); the measurements are printed for the record.

use penumbra_passes::scene::Scene;
use penumbra_passes::shadow::{BiasMode, ContactShadowSettings, ShadowFilter, ShadowSettings};
use penumbra_tests::contact::{contact_reports, ContactReport};
use penumbra_tests::validated_gpu;

/// The scenes with caster–receiver contacts in view.
const SCENES: [&str; 2] = ["bench", "crevices"];

/// Hard shadows with the default bias: the largest misclassified fraction
/// of contact-zone receivers. Measured 0.5–3.1 %; extending the receiver's
/// plane past its own depth to the texel centre gave 1.3–4.0 % (bench
/// camera 0 above this limit): false shadow beside concave creases.
const CONTACT_ZONE_LIMIT: f64 = 0.035;

fn hard() -> ShadowSettings {
    ShadowSettings::with_filter(ShadowFilter::Hard)
}

fn with_contact(mut s: ShadowSettings) -> ShadowSettings {
    s.contact.enabled = true;
    s
}

fn reports(configs: &[ShadowSettings]) -> Vec<ContactReport> {
    let gpu = validated_gpu();
    SCENES
        .iter()
        .flat_map(|name| contact_reports(&gpu, &Scene::builtin(name).unwrap(), configs))
        .collect()
}

#[test]
fn hard_shadows_reach_into_creases() {
    for r in reports(&[hard()]) {
        println!("{}", r.line());
        assert!(
            r.zone_fraction(0) <= CONTACT_ZONE_LIMIT,
            "{}: {:.4} of the contact zone's receivers misclassified (limit {CONTACT_ZONE_LIMIT})",
            r.view,
            r.zone_fraction(0)
        );
    }
}

#[test]
fn the_march_alone_shadows_contacts() {
    let mut no_map = hard();
    no_map.bias.mode = BiasMode::Constant;
    no_map.bias.constant = 1.0;
    let configs = [no_map, with_contact(no_map)];
    for r in reports(&configs) {
        println!("{}", r.line());
        let (without, with) = (r.tallies[0], r.tallies[1]);
        // Without a map nothing is shadowed: every shadowed contact pixel leaks.
        assert_eq!(without.zone_leaks, r.zone_shadowed, "{}", r.view);
        let caught = without.zone_leaks - with.zone_leaks;
        // Measured: 13–31 % of the shadowed contact pixels (a 4 px zone at
        // 320×180 reaches farther than the 25 cm march), 0–5 false ones.
        assert!(
            caught * 10 >= r.zone_shadowed,
            "{}: the march caught {caught} of {} shadowed contact pixels",
            r.view,
            r.zone_shadowed
        );
        assert!(
            with.zone_false * 5 <= caught,
            "{}: {} contact pixels shadowed where the truth is lit, {caught} caught",
            r.view,
            with.zone_false
        );
    }
}

/// The bias's contact gap with cascades over the whole view depth, where
/// the texels are as coarse as the gap study was made for. Fitted to the
/// visible depth (the default) they are several times finer and the gap
/// shrinks: bench camera 0's contact-zone error is 0.0113 without contact
/// shadows (0.0149 over the whole depth), and the march no longer lowers
/// it there (0.0119 with it; issue 20).
#[test]
fn contact_gap_sweep() {
    let hard = || {
        let mut s = hard();
        s.cascades.depth_range_fit = false;
        s
    };
    let mut configs = vec![hard(), with_contact(hard())];
    for offset in [2.0, 4.0] {
        let mut offset_bias = hard();
        offset_bias.bias.mode = BiasMode::NormalOffset;
        offset_bias.bias.normal_offset = offset;
        configs.extend([offset_bias, with_contact(offset_bias)]);
    }
    let labels = [
        "auto",
        "auto+contact",
        "offset2",
        "offset2+contact",
        "offset4",
        "offset4+contact",
    ];
    println!("configurations: {}", labels.join(", "));
    for r in reports(&configs) {
        println!("{}", r.line());
        // With the default bias, contact shadows shadow what the map leaves
        // lit at contacts and light what it shadows there falsely (its
        // occluder within the march, every sample seen free). Measured: 15
        // to 40 % less contact-zone error; adding shadow alone gave 0 to 21 %.
        let (map, combined) = (r.zone_fraction(0), r.zone_fraction(1));
        assert!(
            combined <= 0.9 * map,
            "{}: contact-zone error {combined:.4} with contact shadows, {map:.4} without",
            r.view
        );
        for pair in (0..configs.len()).step_by(2) {
            let (without, with) = (r.other_fraction(pair), r.other_fraction(pair + 1));
            // Measured: at most +0.0007 (crevices camera 0).
            assert!(
                with <= without + 0.0015,
                "{} {}: contact shadows misclassify {with:.4} of the pixels away from \
                 contacts, {without:.4} without",
                r.view,
                labels[pair]
            );
        }
    }
    let default = ContactShadowSettings::default();
    assert!(!default.enabled, "contact shadows are off by default");
}
