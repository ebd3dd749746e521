//! Image comparison that tolerates rounding and catches local losses: the
//! check behind Penumbra's own goldens, for anyone who pins frames.
//!
//! Another CPU, driver or LLVM version renders the same frame a code value or
//! two apart in places (measured: at most 1/255 per channel between two
//! machines, and between AVX2 and SSE4.1 code on one). FLIP's power curve
//! turns such a shift over a large flat area into a large mean error, while a
//! mean alone bounds a small local loss only loosely. So [`compare`] works in
//! two steps:
//!
//! 1. **Rounding is ignored:** every pixel whose channels all lie within
//!    [`Tolerance::rounding`] code values of the reference is taken as equal
//!    to it before FLIP sees it. A global ±1 or ±2 shift vanishes.
//! 2. **What remains is judged by FLIP twice:** by its mean over the image,
//!    and by how many changed pixels reach a visible error level (a lost
//!    contact shadow or a missing 16×16 object is a few hundred such pixels,
//!    while a shadow test that flips on another machine's rounding is a
//!    handful of isolated ones).
//!
//! ```
//! use penumbra_compare::{compare, Tolerance};
//! let golden = vec![128u8; 16 * 16 * 4];
//! let shifted: Vec<u8> = golden.iter().map(|c| c + 1).collect();
//! let tolerance = Tolerance::default();
//! assert!(compare(&golden, &shifted, 16, 16, &tolerance).unwrap().passes(&tolerance));
//! ```

use thiserror::Error;

/// Images that cannot be compared.
#[derive(Debug, Error, PartialEq)]
pub enum CompareError {
    /// A buffer's length is not `width * height * 4`.
    #[error("the {which} image has {len} bytes, not {width}x{height} RGBA8 ({expected})")]
    Size {
        /// `reference` or `test`.
        which: &'static str,
        /// The buffer's length.
        len: usize,
        /// The width given.
        width: u32,
        /// The height given.
        height: u32,
        /// `width * height * 4`.
        expected: usize,
    },
}

/// What a comparison forgives and what it does not.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerance {
    /// A pixel whose every channel is within this many code values of the
    /// golden counts as equal to it (rounding on another machine).
    pub rounding: u8,
    /// The largest mean FLIP error allowed once rounding is ignored.
    pub mean_flip: f32,
    /// The FLIP error from which a pixel counts as visibly wrong.
    pub visible_flip: f32,
    /// How many pixels may change visibly: isolated pixels whose shadow
    /// test or coverage flips with rounding (a 16×16 loss is 256).
    pub visible_pixels: usize,
}

impl Default for Tolerance {
    /// Two code values of rounding (measured between machines: one); a mean
    /// FLIP of 0.001 (a pcss16x16 mask against pcss32x32 is 0.0022); a
    /// visibly changed pixel is FLIP 0.1 or more (three code values
    /// everywhere reach it in dark areas), and at most 24 of them.
    fn default() -> Self {
        Tolerance {
            rounding: 2,
            mean_flip: 0.001,
            visible_flip: 0.1,
            visible_pixels: 24,
        }
    }
}

/// The figures of one comparison.
#[derive(Clone, Debug)]
pub struct Comparison {
    /// Width of the compared images.
    pub width: u32,
    /// Height of the compared images.
    pub height: u32,
    /// Largest per-channel difference anywhere (alpha ignored), in code values.
    pub max_difference: u8,
    /// Pixels with a channel beyond the rounding tolerance.
    pub beyond_rounding: usize,
    /// Mean FLIP error after rounding is ignored.
    pub mean_flip: f32,
    /// Pixels beyond rounding whose FLIP error reaches the visible level.
    pub visible_pixels: usize,
    /// Largest FLIP error of any pixel after rounding is ignored.
    pub max_flip: f32,
    /// The FLIP error map after rounding is ignored, one value per pixel.
    pub flip_map: Vec<f32>,
}

impl Comparison {
    /// Why the comparison fails `tolerance`, or `None` when it passes.
    pub fn failure(&self, tolerance: &Tolerance) -> Option<String> {
        let mut reasons = Vec::new();
        if self.mean_flip > tolerance.mean_flip {
            reasons.push(format!(
                "mean FLIP {:.5} > {}",
                self.mean_flip, tolerance.mean_flip
            ));
        }
        if self.visible_pixels > tolerance.visible_pixels {
            reasons.push(format!(
                "{} pixels visibly changed (FLIP >= {}; at most {} allowed)",
                self.visible_pixels, tolerance.visible_flip, tolerance.visible_pixels
            ));
        }
        (!reasons.is_empty()).then(|| reasons.join(", "))
    }

    /// Whether the comparison passes `tolerance`.
    pub fn passes(&self, tolerance: &Tolerance) -> bool {
        self.failure(tolerance).is_none()
    }

    /// One line of figures for logs and failure messages.
    pub fn summary(&self) -> String {
        format!(
            "max channel difference {}, {} pixels beyond rounding, mean FLIP {:.5}, {} visibly changed pixels, max FLIP {:.3}",
            self.max_difference,
            self.beyond_rounding,
            self.mean_flip,
            self.visible_pixels,
            self.max_flip
        )
    }

    /// The FLIP map as a colour-mapped RGB8 image (magma: black is no error).
    pub fn difference_image(&self) -> Vec<u8> {
        let lut = nv_flip::magma_lut();
        nv_flip::FlipImageFloat::with_data(self.width, self.height, &self.flip_map)
            .apply_color_lut(&lut)
            .to_vec()
    }
}

fn rgb(rgba: &[u8]) -> Vec<u8> {
    rgba.chunks_exact(4)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect()
}

/// FLIP error map between two RGB8 images of one size.
fn flip_map(reference_rgb: &[u8], test_rgb: &[u8], width: u32, height: u32) -> Vec<f32> {
    let reference = nv_flip::FlipImageRgb8::with_data(width, height, reference_rgb);
    let test = nv_flip::FlipImageRgb8::with_data(width, height, test_rgb);
    nv_flip::flip(reference, test, nv_flip::DEFAULT_PIXELS_PER_DEGREE).to_vec()
}

/// Compares two RGBA8 images of one size (alpha ignored) under `tolerance`'s
/// rounding; [`Comparison::failure`] then judges the figures.
pub fn compare(
    reference: &[u8],
    test: &[u8],
    width: u32,
    height: u32,
    tolerance: &Tolerance,
) -> Result<Comparison, CompareError> {
    let pixels = width as usize * height as usize;
    for (which, image) in [("reference", reference), ("test", test)] {
        if image.len() != pixels * 4 {
            return Err(CompareError::Size {
                which,
                len: image.len(),
                width,
                height,
                expected: pixels * 4,
            });
        }
    }
    let golden = rgb(reference);
    let mut forgiven = rgb(test);
    let mut max_difference = 0u8;
    let mut changed = vec![false; pixels];
    for ((g, t), changed) in golden
        .chunks_exact(3)
        .zip(forgiven.chunks_exact_mut(3))
        .zip(&mut changed)
    {
        let difference = g.iter().zip(t.iter()).map(|(a, b)| a.abs_diff(*b)).max();
        let difference = difference.unwrap_or(0);
        max_difference = max_difference.max(difference);
        if difference <= tolerance.rounding {
            t.copy_from_slice(g);
        } else {
            *changed = true;
        }
    }
    let beyond_rounding = changed.iter().filter(|&&c| c).count();
    let flip_map = if beyond_rounding == 0 {
        vec![0.0; pixels]
    } else {
        flip_map(&golden, &forgiven, width, height)
    };
    let mean_flip = flip_map.iter().sum::<f32>() / pixels as f32;
    // FLIP's spatial filter spreads one changed pixel's error over its
    // neighbours; only pixels that changed themselves are counted.
    let visible_pixels = flip_map
        .iter()
        .zip(&changed)
        .filter(|&(&e, &c)| c && e >= tolerance.visible_flip)
        .count();
    let max_flip = flip_map.iter().copied().fold(0.0, f32::max);
    Ok(Comparison {
        width,
        height,
        max_difference,
        beyond_rounding,
        mean_flip,
        visible_pixels,
        max_flip,
        flip_map,
    })
}

/// Mean FLIP error between two RGBA8 images of one size (alpha ignored),
/// with no rounding forgiven: for comparisons of two renders on one machine.
/// Also returns the error map as a colour-mapped RGB8 image.
pub fn flip_error(
    reference: &[u8],
    test: &[u8],
    width: u32,
    height: u32,
) -> Result<(f32, Vec<u8>), CompareError> {
    let tolerance = Tolerance {
        rounding: 0,
        ..Tolerance::default()
    };
    let comparison = compare(reference, test, width, height, &tolerance)?;
    Ok((comparison.mean_flip, comparison.difference_image()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 64×64 grey ramp with a dark 16×16 square in it.
    fn scene() -> Vec<u8> {
        let mut image = Vec::new();
        for y in 0..64u32 {
            for x in 0..64u32 {
                let square = (24..40).contains(&x) && (24..40).contains(&y);
                let v = if square { 30 } else { 100 + x as u8 };
                image.extend_from_slice(&[v, v, v, 255]);
            }
        }
        image
    }

    #[test]
    fn rounding_passes_and_a_lost_square_fails() {
        let tolerance = Tolerance::default();
        let golden = scene();
        let shifted: Vec<u8> = golden.iter().map(|c| c.saturating_add(2)).collect();
        let same = compare(&golden, &shifted, 64, 64, &tolerance).unwrap();
        assert!(same.passes(&tolerance), "{}", same.summary());
        assert_eq!((same.max_difference, same.beyond_rounding), (2, 0));
        let mut lost = golden.clone();
        for y in 24..40usize {
            for x in 24..40usize {
                let v = 100 + x as u8;
                lost[(y * 64 + x) * 4..][..3].copy_from_slice(&[v, v, v]);
            }
        }
        let comparison = compare(&golden, &lost, 64, 64, &tolerance).unwrap();
        assert_eq!(comparison.beyond_rounding, 256);
        let reason = comparison.failure(&tolerance).expect("a lost square fails");
        assert!(reason.contains("visibly changed"), "{reason}");
        assert_eq!(comparison.difference_image().len(), 64 * 64 * 3);
    }

    #[test]
    fn a_wrong_size_is_an_error() {
        let golden = scene();
        let error = compare(&golden, &golden[4..], 64, 64, &Tolerance::default()).unwrap_err();
        assert!(
            matches!(error, CompareError::Size { which: "test", .. }),
            "{error}"
        );
    }
}
