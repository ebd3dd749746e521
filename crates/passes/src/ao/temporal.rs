//! Temporal accumulation of the ambient visibility (issue 19,
//! shaders/ao_temporal.glsl): with [`super::AoSettings::temporal`] the AO
//! estimate of each frame, whose sampling pattern moves every frame
//! (`ao_time_offset` in shaders/ao_common.glsl), is blended into a history
//! kept across frames, so that a few samples per frame add up to many.
//!
//! The history is two sets of images at the AO's working resolution, read
//! and written in turn: the accumulated value (the AO value format), the
//! surface it belongs to (world normal, view-space z and the number of
//! frames accumulated, RGBA16F) and, for SSDO, the accumulated irradiance. Each pixel follows the camera's motion
//! into the previous frame and keeps the history only where the same
//! surface was seen there; a clamp to this frame's neighbourhood bounds
//! what the test cannot see. The history starts afresh when the working
//! size, the value format or the AO settings change, after
//! [`AoHistory::invalidate`] (the renderer's reset, a failed frame), and
//! per pixel wherever the surface test fails (disocclusions, camera cuts).

use super::{compute_pass, AoPush, AoSettings, AoValue};
use crate::frame_inputs::FrameInputs;
use crate::history::{HistoryImage, PingPong};
use crate::pipelines::{PipelineSet, ShaderVariant};
use crate::PassesError;
use penumbra_device::ash::vk;
use penumbra_device::{Gpu, Image, ImageInfo};
use penumbra_frame::{Graph, Handle};

/// Most frames the running mean averages; beyond them each frame weighs
/// 1 / this (an exponential average), so the history keeps following
/// slow changes.
pub const MAX_FRAMES: u32 = 16;

/// Format of the history surface: oct-encoded world normal, view-space z,
/// frames accumulated.
pub(crate) const SURFACE_FORMAT: vk::Format = vk::Format::R16G16B16A16_SFLOAT;

/// The temporal pass's variant for `value`, accumulating SSDO's
/// irradiance too when `irradiance`.
pub fn variant(value: AoValue, irradiance: bool) -> ShaderVariant {
    let mut defines = value.defines().to_vec();
    if irradiance {
        defines.push(("HAS_IRRADIANCE", "1"));
    }
    ShaderVariant::new("ao_temporal.glsl", &defines)
}

/// What the history was accumulated with: a change starts it afresh.
#[derive(Debug, Clone, PartialEq)]
struct HistoryKey {
    size: (u32, u32),
    value: AoValue,
    settings: AoSettings,
}

/// The history's images, in this order (irradiance for SSDO only).
const IMAGE_NAMES: [&str; 3] = ["value", "surface", "irradiance"];

/// The accumulated ambient visibility kept across frames.
#[derive(Default)]
pub struct AoHistory {
    images: PingPong,
    key: Option<HistoryKey>,
}

/// The history images of one frame, imported into its graph.
#[derive(Debug, Clone, Copy)]
pub struct TemporalFrame {
    /// The history to read, when there is one.
    history: Option<HistoryHandles>,
    /// Where this frame's accumulated value, surface and irradiance go.
    out: HistoryHandles,
}

/// One set of history images in a frame graph.
#[derive(Debug, Clone, Copy)]
struct HistoryHandles {
    value: Handle<penumbra_frame::Image>,
    surface: Handle<penumbra_frame::Image>,
    irradiance: Option<Handle<penumbra_frame::Image>>,
}

impl HistoryHandles {
    fn of(images: &[Handle<penumbra_frame::Image>]) -> Self {
        Self {
            value: images[0],
            surface: images[1],
            irradiance: images.get(2).copied(),
        }
    }
}

impl AoHistory {
    /// Makes the history `size` pixels for `value` and `settings`,
    /// replacing images of another size or format (the old ones go to
    /// `retired`), and forgets it when anything changed. Call once per
    /// frame that accumulates, before [`Self::import`].
    pub fn ensure(
        &mut self,
        gpu: &Gpu,
        size: (u32, u32),
        value: AoValue,
        settings: &AoSettings,
        retired: &mut Vec<Image>,
    ) -> Result<(), PassesError> {
        let key = HistoryKey {
            size,
            value,
            settings: settings.clone(),
        };
        // The accumulated value is the frame's AO (without the blur),
        // which captures copy out.
        let usage = vk::ImageUsageFlags::STORAGE
            | vk::ImageUsageFlags::SAMPLED
            | vk::ImageUsageFlags::TRANSFER_SRC;
        let formats = [value.format(), SURFACE_FORMAT, super::IRRADIANCE_FORMAT];
        let count = if settings.method == super::AoMethod::Ssdo {
            3
        } else {
            2
        };
        let images: Vec<HistoryImage<'_>> = IMAGE_NAMES
            .iter()
            .zip(formats)
            .take(count)
            .map(|(&name, format)| HistoryImage {
                name,
                info: ImageInfo::d2(format, size.0, size.1, usage),
            })
            .collect();
        let same = self.key.as_ref() == Some(&key);
        self.images
            .ensure(gpu, "ao.history", &images, same, retired)?;
        self.key = Some(key);
        Ok(())
    }

    /// The sampling pattern's frame index for this frame (0 for the first
    /// frame of a history), to be put in the frame's uniforms.
    pub fn frame_index(&self) -> u32 {
        self.images.frame_index()
    }

    /// Imports this frame's history images; `None` before [`Self::ensure`].
    /// The frame then counts as accumulated: call [`Self::invalidate`] if
    /// it fails.
    pub fn import(&mut self, g: &mut Graph<'_>) -> Option<TemporalFrame> {
        let frame = self.images.import(g, "ao.history", &IMAGE_NAMES)?;
        Some(TemporalFrame {
            history: frame.history.as_deref().map(HistoryHandles::of),
            out: HistoryHandles::of(&frame.out),
        })
    }

    /// Forgets the history: the next frame starts afresh.
    pub fn invalidate(&mut self) {
        self.images.invalidate();
    }

    /// Forgets the history and its images' layouts (after a failed frame).
    pub fn invalidate_layouts(&mut self) {
        self.images.invalidate_layouts();
    }
}

/// Adds the temporal pass: blends `current` (this frame's estimate at the
/// working resolution `size`, over the working surface `surface`, with
/// SSDO's irradiance where there is one) into the history of `temporal`,
/// following the G-buffer's `motion` vectors where there are some;
/// returns the accumulated value and irradiance, which the history keeps
/// for the next frame.
#[allow(clippy::too_many_arguments)]
pub fn accumulate<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    motion: Option<Handle<penumbra_frame::Image>>,
    surface: Handle<penumbra_frame::Image>,
    size: (u32, u32),
    current: (
        Handle<penumbra_frame::Image>,
        Option<Handle<penumbra_frame::Image>>,
    ),
    temporal: TemporalFrame,
    value: AoValue,
    settings: &AoSettings,
    pipelines: &'a PipelineSet,
) -> (
    Handle<penumbra_frame::Image>,
    Option<Handle<penumbra_frame::Image>>,
) {
    let nearest = frame.samplers.nearest.raw();
    let linear = frame.samplers.linear.raw();
    let (current_value, current_irradiance) = current;
    // Without a history the pass reads this frame's images in its place
    // (the shader ignores them): a never-written image has no layout to read.
    let history = temporal.history.unwrap_or(HistoryHandles {
        value: current_value,
        surface,
        irradiance: current_irradiance,
    });
    let push = AoPush {
        samples: MAX_FRAMES,
        aux: u32::from(temporal.history.is_some()) | (u32::from(motion.is_some()) << 1),
        aux_f: settings.samples as f32,
        ..AoPush::new(size, settings)
    };
    // Without motion vectors the camera's motion alone moves the history
    // (and the surface stands in for the binding, unread).
    let mut sampled = vec![
        (1, surface, nearest),
        (2, motion.unwrap_or(surface), nearest),
        (3, current_value, nearest),
        (4, history.value, linear),
        (5, history.surface, nearest),
    ];
    let mut outputs = vec![(6, temporal.out.value), (7, temporal.out.surface)];
    let irradiance = match (
        current_irradiance,
        history.irradiance,
        temporal.out.irradiance,
    ) {
        (Some(now), Some(before), Some(out)) => {
            sampled.extend([(8, now, nearest), (9, before, linear)]);
            outputs.push((10, out));
            true
        }
        _ => false,
    };
    let out = compute_pass(
        g,
        frame,
        pipelines,
        "ao.temporal",
        variant(value, irradiance),
        &sampled,
        &outputs,
        push,
    );
    (out[0], irradiance.then(|| out[2]))
}
