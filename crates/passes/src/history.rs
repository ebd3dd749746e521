//! Images kept across frames for temporal accumulation (issue 19): two sets
//! of the same images, one read (the previous frame's result) and one
//! written (this frame's) in turn. The AO history ([`crate::ao::temporal`])
//! and the shadow history ([`crate::shadow::temporal`]) both keep theirs
//! here, so their resets behave alike: a new history after a change of
//! images or of what it was accumulated with, after [`PingPong::invalidate`]
//! (a reset or a frame that did not accumulate) and, with the layouts
//! forgotten too, after a failed frame.

use crate::PassesError;
use penumbra_device::{Gpu, Image, ImageInfo};
use penumbra_frame::{Access, Graph, Handle, ImageDesc, ImportedImage, ResourceState};

/// The state history images are left in, and found in, between frames.
const HISTORY_STATE: Access = Access::ComputeSampled;

/// One image of a history set: its name (within the history) and what it is.
#[derive(Debug, Clone, Copy)]
pub struct HistoryImage<'n> {
    /// Name, e.g. `value`; the graph sees `{prefix}.{name}`.
    pub name: &'n str,
    /// Format, size, layers and usage.
    pub info: ImageInfo,
}

/// Two sets of images read and written in turn, and whether the read set
/// holds a history.
#[derive(Default)]
pub struct PingPong {
    /// The two sets; a frame reads `sets[read]` and writes the other.
    sets: Option<[Vec<Image>; 2]>,
    read: usize,
    /// Whether the read set holds a finished frame's history.
    valid: bool,
    /// Per set, whether its layouts are undefined (new, or after a failed
    /// frame).
    undefined: [bool; 2],
    /// Frames accumulated since the history started, for the sampling
    /// patterns' offset in time.
    frame: u32,
}

/// A history's images in one frame's graph.
#[derive(Debug, Clone)]
pub struct HistoryFrame {
    /// The previous frame's images, in the order they were declared, when
    /// there is a history.
    pub history: Option<Vec<Handle<penumbra_frame::Image>>>,
    /// Where this frame's images go, in the same order.
    pub out: Vec<Handle<penumbra_frame::Image>>,
}

impl PingPong {
    /// Makes the sets hold `images` (named `{prefix}.{name}.{set}`),
    /// replacing images that differ (the old ones go to `retired`); the
    /// history starts afresh then and whenever `same_inputs` is false
    /// (what it was accumulated with changed). Call once per frame that
    /// accumulates, before [`Self::import`].
    pub fn ensure(
        &mut self,
        gpu: &Gpu,
        prefix: &str,
        images: &[HistoryImage<'_>],
        same_inputs: bool,
        retired: &mut Vec<Image>,
    ) -> Result<(), PassesError> {
        let fits = self.sets.as_ref().is_some_and(|sets| {
            sets[0].len() == images.len()
                && sets[0].iter().zip(images).all(|(i, d)| *i.info() == d.info)
        });
        if !fits {
            let set = |s: usize| -> Result<Vec<Image>, PassesError> {
                images
                    .iter()
                    .map(|d| {
                        Ok(Image::new(
                            gpu,
                            &format!("{prefix}.{}.{s}", d.name),
                            d.info,
                        )?)
                    })
                    .collect()
            };
            let sets = [set(0)?, set(1)?];
            if let Some(old) = self.sets.replace(sets) {
                retired.extend(old.into_iter().flatten());
            }
            self.undefined = [true; 2];
            self.valid = false;
        }
        if !same_inputs {
            self.valid = false;
        }
        if !self.valid {
            self.frame = 0;
        }
        Ok(())
    }

    /// This frame's index in the history (0 for its first frame), which
    /// moves the sampling patterns.
    pub fn frame_index(&self) -> u32 {
        if self.valid {
            self.frame
        } else {
            0
        }
    }

    /// Imports this frame's images as `{prefix}.{name}` (the history) and
    /// `{prefix}.{name}.next` (the output); `None` before [`Self::ensure`].
    /// The frame then counts as accumulated: call
    /// [`Self::invalidate_layouts`] if it fails.
    pub fn import(
        &mut self,
        g: &mut Graph<'_>,
        prefix: &str,
        names: &[&str],
    ) -> Option<HistoryFrame> {
        let sets = self.sets.as_ref()?;
        let mut import_set = |images: &[Image], suffix: &str, undefined: bool| {
            images
                .iter()
                .zip(names)
                .map(|(image, name)| {
                    let info = image.info();
                    let desc = ImageDesc::d2(info.format, info.extent.width, info.extent.height)
                        .with_layers(info.array_layers);
                    g.import_image(
                        format!("{prefix}.{name}{suffix}"),
                        desc,
                        ImportedImage {
                            raw: image.raw(),
                            initial: if undefined {
                                ResourceState::Undefined
                            } else {
                                ResourceState::Access(HISTORY_STATE)
                            },
                            final_state: Some(ResourceState::Access(HISTORY_STATE)),
                        },
                    )
                })
                .collect::<Vec<_>>()
        };
        let (read, write) = (self.read, 1 - self.read);
        // A set is read only when it holds the previous frame's history
        // (so its layout is known); the other is written whole.
        let history =
            (self.valid && !self.undefined[read]).then(|| import_set(&sets[read], "", false));
        let frame = HistoryFrame {
            history,
            out: import_set(&sets[write], ".next", self.undefined[write]),
        };
        self.undefined[write] = false;
        self.read = write;
        self.valid = true;
        self.frame = self.frame.wrapping_add(1);
        Some(frame)
    }

    /// Forgets the history: the next frame starts afresh.
    pub fn invalidate(&mut self) {
        self.valid = false;
        self.frame = 0;
    }

    /// Forgets the history and its images' layouts (after a failed frame).
    pub fn invalidate_layouts(&mut self) {
        self.invalidate();
        self.undefined = [true; 2];
    }
}
