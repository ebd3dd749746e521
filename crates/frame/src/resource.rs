//! Resource descriptions, typed versioned handles, subresource ranges and
//! the states imported resources start and end in.

use std::fmt;
use std::hash::{Hash, Hasher};
use std::marker::PhantomData;

use ash::vk;

use crate::access::{is_write_access, Access};

/// Index of a resource in its graph (and in [`crate::CompiledGraph::resources`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ResourceId(pub u32);

impl ResourceId {
    /// The id as an index into the plan's resource list.
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

/// Marker type for image handles.
#[derive(Debug)]
pub enum Image {}

/// Marker type for buffer handles.
#[derive(Debug)]
pub enum Buffer {}

/// Whether a resource is an image or a buffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ResourceKind {
    /// An image.
    Image,
    /// A buffer.
    Buffer,
}

mod sealed {
    pub trait Sealed {}
    impl Sealed for super::Image {}
    impl Sealed for super::Buffer {}
}

/// Implemented by the marker types [`Image`] and [`Buffer`]; lets one generic
/// pass method serve both while keeping handles typed.
pub trait ResourceType: sealed::Sealed {
    /// The kind of resource the marker stands for.
    const KIND: ResourceKind;
}

impl ResourceType for Image {
    const KIND: ResourceKind = ResourceKind::Image;
}

impl ResourceType for Buffer {
    const KIND: ResourceKind = ResourceKind::Buffer;
}

/// A typed, versioned reference to a graph resource.
///
/// Every write returns a handle with the next version; using an older
/// version afterwards is [`crate::GraphError::StaleHandle`].
pub struct Handle<T> {
    id: ResourceId,
    version: u32,
    // `fn() -> T` keeps the handle Send/Sync/Copy regardless of the marker.
    _marker: PhantomData<fn() -> T>,
}

impl<T> Handle<T> {
    pub(crate) fn new(id: ResourceId, version: u32) -> Self {
        Handle {
            id,
            version,
            _marker: PhantomData,
        }
    }

    /// The resource this handle refers to.
    pub fn id(&self) -> ResourceId {
        self.id
    }

    /// The version (number of writing passes before it) this handle names.
    pub fn version(&self) -> u32 {
        self.version
    }
}

impl<T> Clone for Handle<T> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<T> Copy for Handle<T> {}

impl<T> PartialEq for Handle<T> {
    fn eq(&self, other: &Self) -> bool {
        self.id == other.id && self.version == other.version
    }
}

impl<T> Eq for Handle<T> {}

impl<T> Hash for Handle<T> {
    fn hash<H: Hasher>(&self, state: &mut H) {
        self.id.hash(state);
        self.version.hash(state);
    }
}

impl<T> fmt::Debug for Handle<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Handle(#{} v{})", self.id.0, self.version)
    }
}

/// A rectangle of mip levels × array layers of an image.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct SubresourceRange {
    /// First mip level.
    pub base_mip: u32,
    /// Number of mip levels (at least 1).
    pub mip_count: u32,
    /// First array layer.
    pub base_layer: u32,
    /// Number of array layers (at least 1).
    pub layer_count: u32,
}

impl SubresourceRange {
    /// A range from its four fields.
    pub fn new(base_mip: u32, mip_count: u32, base_layer: u32, layer_count: u32) -> Self {
        SubresourceRange {
            base_mip,
            mip_count,
            base_layer,
            layer_count,
        }
    }

    /// Mip 0 of one array layer (a cascade, a cube face, an atlas layer).
    pub fn layer(layer: u32) -> Self {
        Self::new(0, 1, layer, 1)
    }

    /// One mip level of layer 0.
    pub fn mip(mip: u32) -> Self {
        Self::new(mip, 1, 0, 1)
    }

    /// Whether the two ranges share at least one subresource.
    pub fn overlaps(&self, other: &SubresourceRange) -> bool {
        let mips = self.base_mip < other.base_mip.saturating_add(other.mip_count)
            && other.base_mip < self.base_mip.saturating_add(self.mip_count);
        let layers = self.base_layer < other.base_layer.saturating_add(other.layer_count)
            && other.base_layer < self.base_layer.saturating_add(self.layer_count);
        mips && layers
    }

    /// Whether the range is non-empty and inside an image of `mips` × `layers`.
    pub fn fits(&self, mips: u32, layers: u32) -> bool {
        self.mip_count > 0
            && self.layer_count > 0
            && self
                .base_mip
                .checked_add(self.mip_count)
                .is_some_and(|e| e <= mips)
            && self
                .base_layer
                .checked_add(self.layer_count)
                .is_some_and(|e| e <= layers)
    }

    /// The vk range for the given aspect mask.
    pub fn to_vk(&self, aspect_mask: vk::ImageAspectFlags) -> vk::ImageSubresourceRange {
        vk::ImageSubresourceRange {
            aspect_mask,
            base_mip_level: self.base_mip,
            level_count: self.mip_count,
            base_array_layer: self.base_layer,
            layer_count: self.layer_count,
        }
    }
}

impl fmt::Display for SubresourceRange {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "mips {}..{} layers {}..{}",
            self.base_mip,
            // u64: an invalid range is displayed in its own error message.
            u64::from(self.base_mip) + u64::from(self.mip_count),
            self.base_layer,
            u64::from(self.base_layer) + u64::from(self.layer_count)
        )
    }
}

/// Most subresources (mips × layers) one image may have.
pub const MAX_SUBRESOURCES: u64 = 1 << 16;

/// What an image is, without its usage (usage is derived from the accesses
/// of the passes that survive culling).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ImageDesc {
    /// Texel format.
    pub format: vk::Format,
    /// Size of mip 0.
    pub extent: vk::Extent2D,
    /// Number of mip levels.
    pub mip_levels: u32,
    /// Number of array layers (6 per cube).
    pub array_layers: u32,
    /// Sample count (one bit).
    pub samples: vk::SampleCountFlags,
    /// Create flags, e.g. `CUBE_COMPATIBLE`.
    pub flags: vk::ImageCreateFlags,
}

impl ImageDesc {
    /// A single-sampled 2D image with one mip and one layer.
    pub fn d2(format: vk::Format, width: u32, height: u32) -> Self {
        ImageDesc {
            format,
            extent: vk::Extent2D { width, height },
            mip_levels: 1,
            array_layers: 1,
            samples: vk::SampleCountFlags::TYPE_1,
            flags: vk::ImageCreateFlags::empty(),
        }
    }

    /// A cube-compatible image of six `size` × `size` layers.
    pub fn cube(format: vk::Format, size: u32) -> Self {
        ImageDesc {
            array_layers: 6,
            flags: vk::ImageCreateFlags::CUBE_COMPATIBLE,
            ..Self::d2(format, size, size)
        }
    }

    /// The same description with `mips` mip levels.
    pub fn with_mips(self, mips: u32) -> Self {
        ImageDesc {
            mip_levels: mips,
            ..self
        }
    }

    /// The same description with `layers` array layers.
    pub fn with_layers(self, layers: u32) -> Self {
        ImageDesc {
            array_layers: layers,
            ..self
        }
    }

    /// The same description with `samples` samples.
    pub fn with_samples(self, samples: vk::SampleCountFlags) -> Self {
        ImageDesc { samples, ..self }
    }

    /// The same description with extra create flags.
    pub fn with_flags(self, flags: vk::ImageCreateFlags) -> Self {
        ImageDesc {
            flags: self.flags | flags,
            ..self
        }
    }

    /// Every mip and layer.
    pub fn full_range(&self) -> SubresourceRange {
        SubresourceRange::new(0, self.mip_levels, 0, self.array_layers)
    }

    /// Why the description is unusable, if it is.
    // `%` rather than `is_multiple_of`: the workspace MSRV is 1.80.
    #[allow(clippy::manual_is_multiple_of)]
    pub fn validate(&self) -> Result<(), String> {
        let vk::Extent2D { width, height } = self.extent;
        if self.format == vk::Format::UNDEFINED {
            return Err("format is UNDEFINED".into());
        }
        if width == 0 || height == 0 {
            return Err(format!("extent {width}x{height} has a zero side"));
        }
        if self.mip_levels == 0 || self.array_layers == 0 {
            return Err("mip_levels and array_layers must be at least 1".into());
        }
        // State is tracked per subresource; no real image comes near this.
        if u64::from(self.mip_levels) * u64::from(self.array_layers) > MAX_SUBRESOURCES {
            return Err(format!(
                "{} mips x {} layers exceeds the graph's {MAX_SUBRESOURCES} subresources",
                self.mip_levels, self.array_layers
            ));
        }
        let max_mips = 32 - width.max(height).leading_zeros();
        if self.mip_levels > max_mips {
            return Err(format!(
                "{} mip levels, but {width}x{height} has at most {max_mips}",
                self.mip_levels
            ));
        }
        let samples = self.samples.as_raw();
        if samples == 0 || !samples.is_power_of_two() || samples > 64 {
            return Err(format!(
                "sample count {:?} is not one valid count",
                self.samples
            ));
        }
        if samples > 1 && self.mip_levels > 1 {
            return Err("multisampled images have exactly one mip level".into());
        }
        if self.flags.contains(vk::ImageCreateFlags::CUBE_COMPATIBLE)
            && (width != height || self.array_layers % 6 != 0)
        {
            return Err("cube-compatible images need square layers, a multiple of 6".into());
        }
        Ok(())
    }
}

/// What a buffer is, without its usage.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct BufferDesc {
    /// Size in bytes (non-zero).
    pub size: u64,
}

impl BufferDesc {
    /// A buffer of `size` bytes.
    pub fn new(size: u64) -> Self {
        BufferDesc { size }
    }
}

/// The description of either kind of resource.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ResourceDesc {
    /// An image.
    Image(ImageDesc),
    /// A buffer.
    Buffer(BufferDesc),
}

impl ResourceDesc {
    /// The kind of resource.
    pub fn kind(&self) -> ResourceKind {
        match self {
            ResourceDesc::Image(_) => ResourceKind::Image,
            ResourceDesc::Buffer(_) => ResourceKind::Buffer,
        }
    }

    /// The image description, for images.
    pub fn image(&self) -> Option<&ImageDesc> {
        match self {
            ResourceDesc::Image(d) => Some(d),
            ResourceDesc::Buffer(_) => None,
        }
    }

    /// The buffer description, for buffers.
    pub fn buffer(&self) -> Option<&BufferDesc> {
        match self {
            ResourceDesc::Buffer(d) => Some(d),
            ResourceDesc::Image(_) => None,
        }
    }

    /// (mip levels, array layers); buffers are one subresource.
    pub(crate) fn dims(&self) -> (u32, u32) {
        match self {
            ResourceDesc::Image(d) => (d.mip_levels, d.array_layers),
            ResourceDesc::Buffer(_) => (1, 1),
        }
    }

    /// Format for layout lookups (`UNDEFINED` for buffers).
    pub(crate) fn format(&self) -> vk::Format {
        match self {
            ResourceDesc::Image(d) => d.format,
            ResourceDesc::Buffer(_) => vk::Format::UNDEFINED,
        }
    }
}

/// The state an imported resource is in before the graph runs, or must be
/// left in after it. For buffers the layout is ignored.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ResourceState {
    /// Nothing to wait for and contents not needed (old layout `UNDEFINED`).
    Undefined,
    /// Last (or next) used as this access.
    Access(Access),
    /// Explicit stage, access and layout, for cases the table does not name.
    Raw {
        /// Stages of the last (or next) use.
        stage: vk::PipelineStageFlags2,
        /// Access mask of the last (or next) use.
        access: vk::AccessFlags2,
        /// Image layout.
        layout: vk::ImageLayout,
    },
}

impl From<Access> for ResourceState {
    fn from(access: Access) -> Self {
        ResourceState::Access(access)
    }
}

impl ResourceState {
    /// A swapchain image just acquired: contents discarded, and the first
    /// barrier must chain with an acquire semaphore waited on at
    /// `COLOR_ATTACHMENT_OUTPUT` (the Khronos swapchain example).
    pub fn swapchain_acquired() -> Self {
        ResourceState::Raw {
            stage: vk::PipelineStageFlags2::COLOR_ATTACHMENT_OUTPUT,
            access: vk::AccessFlags2::NONE,
            layout: vk::ImageLayout::UNDEFINED,
        }
    }

    /// (stage, access, layout, writes) for a resource of `format`.
    pub(crate) fn resolve(
        &self,
        format: vk::Format,
    ) -> (
        vk::PipelineStageFlags2,
        vk::AccessFlags2,
        vk::ImageLayout,
        bool,
    ) {
        match *self {
            ResourceState::Undefined => (
                vk::PipelineStageFlags2::NONE,
                vk::AccessFlags2::NONE,
                vk::ImageLayout::UNDEFINED,
                false,
            ),
            ResourceState::Access(a) => {
                let i = a.info(format);
                (i.stage, i.access, i.layout, i.writes)
            }
            ResourceState::Raw {
                stage,
                access,
                layout,
            } => (stage, access, layout, is_write_access(access)),
        }
    }
}

/// An application-owned image the graph uses but does not create.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ImportedImage {
    /// The image.
    pub raw: vk::Image,
    /// Its state before the graph runs.
    pub initial: ResourceState,
    /// The state to leave it in after the last pass, if any.
    pub final_state: Option<ResourceState>,
}

/// An application-owned buffer the graph uses but does not create.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ImportedBuffer {
    /// The buffer.
    pub raw: vk::Buffer,
    /// Its state before the graph runs.
    pub initial: ResourceState,
    /// The state to leave it in after the last pass, if any.
    pub final_state: Option<ResourceState>,
}

/// The raw object behind an imported resource.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImportedRaw {
    /// An imported image.
    Image(vk::Image),
    /// An imported buffer.
    Buffer(vk::Buffer),
}

/// Import details kept in the plan.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Import {
    /// The raw Vulkan object.
    pub raw: ImportedRaw,
    /// State before the graph.
    pub initial: ResourceState,
    /// State after the graph, if declared.
    pub final_state: Option<ResourceState>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn range_overlap() {
        let l1 = SubresourceRange::layer(1);
        let l2 = SubresourceRange::layer(2);
        assert!(!l1.overlaps(&l2));
        assert!(l1.overlaps(&SubresourceRange::new(0, 1, 0, 6)));
        assert!(!SubresourceRange::mip(0).overlaps(&SubresourceRange::mip(1)));
    }

    #[test]
    fn desc_validation() {
        let d = ImageDesc::d2(vk::Format::R8_UNORM, 256, 128);
        assert!(d.validate().is_ok());
        assert!(d.with_mips(9).validate().is_ok());
        assert!(d.with_mips(10).validate().is_err());
        assert!(ImageDesc::d2(vk::Format::R8_UNORM, 0, 4)
            .validate()
            .is_err());
        assert!(ImageDesc::d2(vk::Format::UNDEFINED, 4, 4)
            .validate()
            .is_err());
        assert!(ImageDesc::cube(vk::Format::R8_UNORM, 64).validate().is_ok());
        assert!(ImageDesc::cube(vk::Format::R8_UNORM, 64)
            .with_layers(4)
            .validate()
            .is_err());
        assert!(d
            .with_samples(vk::SampleCountFlags::from_raw(3))
            .validate()
            .is_err());
        assert!(d
            .with_samples(vk::SampleCountFlags::TYPE_4)
            .with_mips(2)
            .validate()
            .is_err());
    }
}
