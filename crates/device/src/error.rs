//! The one error type of the device layer.

use ash::vk;

/// Everything that can go wrong in the device layer. Each variant names the
/// object, file or feature concerned so a user can act on the message.
#[derive(Debug, thiserror::Error)]
pub enum DeviceError {
    /// The Vulkan loader (libvulkan.so.1) could not be loaded.
    #[error("cannot load the Vulkan loader: {0} (install libvulkan1, e.g. `apt-get install libvulkan1 mesa-vulkan-drivers`)")]
    Loader(String),
    /// A Vulkan call failed.
    #[error("{call} failed for {object}: {result}")]
    Vulkan {
        /// The Vulkan entry point that failed.
        call: &'static str,
        /// The object it was called for (a debug name, or a description).
        object: String,
        /// The result code.
        result: vk::Result,
    },
    /// Validation was requested but the Khronos layer is not installed.
    #[error("validation requested but VK_LAYER_KHRONOS_validation is not installed (apt-get install vulkan-validationlayers)")]
    ValidationLayerMissing,
    /// No physical device offers Vulkan 1.3 with the required features.
    #[error("no suitable Vulkan 1.3 device (dynamic rendering, synchronization2, timeline semaphores, a graphics+compute queue); found: {found}")]
    NoSuitableDevice {
        /// The devices that were examined and why each was rejected.
        found: String,
    },
    /// The device override (API option or `PENUMBRA_DEVICE`) matched no device.
    #[error("device selection `{wanted}` matches no suitable device; available: {available}")]
    DeviceNotFound {
        /// The requested index or name fragment.
        wanted: String,
        /// The suitable devices.
        available: String,
    },
    /// A device feature something needs is not enabled.
    #[error("{feature} is not available on {on}")]
    MissingFeature {
        /// The feature.
        feature: &'static str,
        /// The device, and what needed it.
        on: String,
    },
    /// An extension the caller asked for is not available.
    #[error("extension {name} is not available on {on}")]
    MissingExtension {
        /// The extension.
        name: String,
        /// Where it was looked for (the instance, a device).
        on: String,
    },
    /// A window surface or swapchain problem (creation, no usable format,
    /// presentation not supported by the queue).
    #[error("surface: {0}")]
    Surface(String),
    /// gpu-allocator refused an allocation.
    #[error("memory allocation for `{name}` ({bytes} bytes) failed: {source}")]
    Allocation {
        /// Debug name of the resource.
        name: String,
        /// Requested size.
        bytes: u64,
        /// The allocator's error.
        #[source]
        source: gpu_allocator::AllocationError,
    },
    /// A resource description is impossible (zero size, too large, unsupported format...).
    #[error("invalid description for `{name}`: {reason}")]
    InvalidDescription {
        /// Debug name of the resource.
        name: String,
        /// What is wrong with it.
        reason: String,
    },
    /// Data passed to an upload or readback does not match the resource.
    #[error("size mismatch for `{name}`: expected {expected} bytes, got {actual}")]
    SizeMismatch {
        /// Debug name of the resource.
        name: String,
        /// Bytes the resource holds.
        expected: u64,
        /// Bytes supplied or requested.
        actual: u64,
    },
    /// A resource cannot be bound into a memory block at the requested
    /// offset: binding it would break a rule of `vkBind*Memory`.
    #[error("cannot bind `{name}` into memory block `{block}`: {problem}")]
    Bind {
        /// Debug name of the resource.
        name: String,
        /// Debug name of the memory block.
        block: String,
        /// The rule the binding would break.
        #[source]
        problem: BindProblem,
    },
    /// A shader source file is not known to the shader library.
    #[error("shader source `{file}` not found (included from `{from}`)")]
    ShaderNotFound {
        /// The requested file.
        file: String,
        /// The file that asked for it, or "<root>".
        from: String,
    },
    /// glslang rejected a shader.
    #[error("shader compile failed: {file} [{stage}] defines [{defines}]:\n{message}")]
    ShaderCompile {
        /// The root source file.
        file: String,
        /// The shader stage.
        stage: String,
        /// The variant's defines, `NAME=VALUE` separated by spaces.
        defines: String,
        /// glslang's message, with file:line locations.
        message: String,
    },
    /// An I/O error on a cache file or output.
    #[error("I/O error on {path}: {source}")]
    Io {
        /// The file concerned.
        path: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
}

/// Why a resource cannot be bound into a [`crate::MemoryBlock`] at an offset.
/// Each case is a precondition of `vkBindBufferMemory`/`vkBindImageMemory`
/// whose violation would let the resource reach memory it does not own.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BindProblem {
    /// The resource already has memory (its own, a block's or its owner's).
    #[error("it is already bound to memory")]
    AlreadyBound,
    /// The block's memory was released.
    #[error("the memory block was released")]
    BlockReleased,
    /// The offset breaks the resource's alignment requirement.
    #[error("offset {offset} (byte {absolute} of its device memory) is not a multiple of the required alignment {alignment}")]
    Misaligned {
        /// Offset inside the block.
        offset: u64,
        /// The same offset inside the `VkDeviceMemory` the block lives in.
        absolute: u64,
        /// The resource's required alignment.
        alignment: u64,
    },
    /// The resource would extend past the end of the block.
    #[error("{size} bytes at offset {offset} do not fit in the block's {block_size} bytes")]
    OutOfRange {
        /// Offset inside the block.
        offset: u64,
        /// Bytes the resource requires.
        size: u64,
        /// Bytes in the block.
        block_size: u64,
    },
    /// The block may live in a memory type the resource does not accept.
    #[error("the block's memory types {block_types:#b} are not all among the resource's {resource_types:#b}")]
    MemoryType {
        /// Memory types the block was allocated from.
        block_types: u32,
        /// Memory types the resource accepts.
        resource_types: u32,
    },
}

/// Result alias of the device layer.
pub type Result<T, E = DeviceError> = std::result::Result<T, E>;

/// Adds the failing call and object to a raw `vk::Result`.
pub(crate) trait VkResultExt<T> {
    /// Converts a Vulkan error into [`DeviceError::Vulkan`].
    fn vk(self, call: &'static str, object: impl Into<String>) -> Result<T>;
}

impl<T> VkResultExt<T> for std::result::Result<T, vk::Result> {
    fn vk(self, call: &'static str, object: impl Into<String>) -> Result<T> {
        self.map_err(|result| DeviceError::Vulkan {
            call,
            object: object.into(),
            result,
        })
    }
}
