//! Window surfaces and swapchains, for the interactive viewer and for hosts
//! that present the renderer's image.
//!
//! - [`required_instance_extensions`] / [`DeviceOptions::with_presentation`]:
//!   what the instance and device need for a window of a given display
//!   (X11, Wayland, ...), via `ash-window`.
//! - [`Surface`]: a `VkSurfaceKHR` made from raw window and display handles.
//! - [`Swapchain`]: format and present-mode choice, (re)creation on resize or
//!   out-of-date, acquisition and presentation.
//!
//! Synchronization of one frame (the frame graph derives every barrier):
//! 1. [`Swapchain::acquire`] takes an *acquire* binary semaphore from a small
//!    ring (reused only after the submission that waited on it has finished,
//!    which the caller reports with [`Swapchain::submitted`]) and returns the
//!    image with that semaphore and the image's own *present* semaphore.
//! 2. The frame imports the image with `ResourceState::swapchain_acquired()`
//!    (stage `COLOR_ATTACHMENT_OUTPUT`, layout `UNDEFINED`) and final state
//!    `Access::Present`; its submission waits on the acquire semaphore at
//!    `COLOR_ATTACHMENT_OUTPUT` (so the graph's first barrier chains with the
//!    wait) and signals the present semaphore.
//! 3. [`Swapchain::present`] queues the present waiting on that semaphore.
//!
//! Present semaphores are per swapchain image: an image is only handed out
//! again after the presentation engine is done with its previous present,
//! so its semaphore is free by then.

use crate::error::{DeviceError, Result, VkResultExt};
use crate::gpu::{DeviceOptions, Gpu};
use ash::vk;
use raw_window_handle::{RawDisplayHandle, RawWindowHandle};
use std::ffi::CStr;

/// The instance extensions a surface on `display` needs (`VK_KHR_surface`
/// plus the platform's, e.g. `VK_KHR_xlib_surface`).
pub fn required_instance_extensions(display: RawDisplayHandle) -> Result<Vec<&'static CStr>> {
    let names = ash_window::enumerate_required_extensions(display)
        .vk("enumerate_required_extensions", "window display")?;
    // SAFETY: ash-window returns pointers to the `NAME` constants of ash's
    // extension modules, which are 'static, NUL-terminated strings.
    Ok(names
        .iter()
        .map(|&p| unsafe { CStr::from_ptr::<'static>(p) })
        .collect())
}

impl DeviceOptions {
    /// These options plus what presenting to windows of `display` needs:
    /// the surface instance extensions and `VK_KHR_swapchain`.
    pub fn with_presentation(mut self, display: RawDisplayHandle) -> Result<Self> {
        for ext in required_instance_extensions(display)? {
            if !self.instance_extensions.contains(&ext) {
                self.instance_extensions.push(ext);
            }
        }
        if !self.device_extensions.contains(&ash::khr::swapchain::NAME) {
            self.device_extensions.push(ash::khr::swapchain::NAME);
        }
        Ok(self)
    }
}

/// A window surface (`VkSurfaceKHR`), destroyed on drop.
pub struct Surface {
    gpu: Gpu,
    loader: ash::khr::surface::Instance,
    raw: vk::SurfaceKHR,
}

impl std::fmt::Debug for Surface {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Surface").field("raw", &self.raw).finish()
    }
}

impl Surface {
    /// Creates a surface for a window and checks that the context's queue
    /// can present to it.
    ///
    /// # Safety
    /// The handles must name a live window and display that outlive the
    /// surface (and any [`Swapchain`] made from it); the context must have
    /// been created with [`DeviceOptions::with_presentation`] for that display.
    pub unsafe fn new(
        gpu: &Gpu,
        display: RawDisplayHandle,
        window: RawWindowHandle,
    ) -> Result<Self> {
        // SAFETY: the caller guarantees (this function's # Safety) that `display` and `window`
        // name a live display and window that outlive the surface, and that the instance has the
        // surface extensions for that display (`with_presentation`).
        let raw = unsafe {
            ash_window::create_surface(gpu.entry(), gpu.instance(), display, window, None)
        }
        .vk("vkCreate*SurfaceKHR", "window")?;
        let loader = ash::khr::surface::Instance::new(gpu.entry(), gpu.instance());
        let surface = Self {
            gpu: gpu.clone(),
            loader,
            raw,
        };
        // SAFETY: `raw` was just created on this context's instance, and the physical device and
        // queue family are this context's.
        let supported = unsafe {
            surface.loader.get_physical_device_surface_support(
                gpu.physical_device(),
                gpu.queue_family(),
                raw,
            )
        }
        .vk("vkGetPhysicalDeviceSurfaceSupportKHR", "window")?;
        if !supported {
            return Err(DeviceError::Surface(format!(
                "queue family {} of {} cannot present to this window",
                gpu.queue_family(),
                gpu.info().name
            )));
        }
        Ok(surface)
    }

    /// The Vulkan handle.
    pub fn raw(&self) -> vk::SurfaceKHR {
        self.raw
    }

    /// The surface's current capabilities (extent limits, usage, image counts).
    pub fn capabilities(&self) -> Result<vk::SurfaceCapabilitiesKHR> {
        // SAFETY: `self.raw` is alive until `Drop` and belongs to the instance of `self.gpu`'s
        // physical device.
        unsafe {
            self.loader
                .get_physical_device_surface_capabilities(self.gpu.physical_device(), self.raw)
        }
        .vk("vkGetPhysicalDeviceSurfaceCapabilitiesKHR", "window")
    }

    /// Formats the surface supports.
    pub fn formats(&self) -> Result<Vec<vk::SurfaceFormatKHR>> {
        // SAFETY: `self.raw` is alive until `Drop` and belongs to the instance of `self.gpu`'s
        // physical device.
        unsafe {
            self.loader
                .get_physical_device_surface_formats(self.gpu.physical_device(), self.raw)
        }
        .vk("vkGetPhysicalDeviceSurfaceFormatsKHR", "window")
    }

    /// Present modes the surface supports.
    pub fn present_modes(&self) -> Result<Vec<vk::PresentModeKHR>> {
        // SAFETY: `self.raw` is alive until `Drop` and belongs to the instance of `self.gpu`'s
        // physical device.
        unsafe {
            self.loader
                .get_physical_device_surface_present_modes(self.gpu.physical_device(), self.raw)
        }
        .vk("vkGetPhysicalDeviceSurfacePresentModesKHR", "window")
    }
}

impl Drop for Surface {
    fn drop(&mut self) {
        // SAFETY: nothing else holds the surface: a `Swapchain` owns its `Surface` as its last
        // field, so its swapchain is destroyed before this runs; `self.gpu` keeps the instance
        // alive.
        unsafe { self.loader.destroy_surface(self.raw, None) };
    }
}

/// The surface format to use: 8-bit BGRA or RGBA, sRGB-encoding formats first
/// (the renderer writes linear values), with the sRGB non-linear colour space.
pub fn choose_format(available: &[vk::SurfaceFormatKHR]) -> Option<vk::SurfaceFormatKHR> {
    let preferred = [
        vk::Format::B8G8R8A8_SRGB,
        vk::Format::R8G8B8A8_SRGB,
        vk::Format::B8G8R8A8_UNORM,
        vk::Format::R8G8B8A8_UNORM,
    ];
    preferred
        .iter()
        .find_map(|&f| {
            available
                .iter()
                .copied()
                .find(|a| a.format == f && a.color_space == vk::ColorSpaceKHR::SRGB_NONLINEAR)
        })
        .or_else(|| available.first().copied())
}

/// The present mode: `FIFO` (always available) with vsync; without it the
/// first of `IMMEDIATE`, `MAILBOX`, `FIFO_RELAXED` the surface supports.
pub fn choose_present_mode(available: &[vk::PresentModeKHR], vsync: bool) -> vk::PresentModeKHR {
    if vsync {
        return vk::PresentModeKHR::FIFO;
    }
    [
        vk::PresentModeKHR::IMMEDIATE,
        vk::PresentModeKHR::MAILBOX,
        vk::PresentModeKHR::FIFO_RELAXED,
    ]
    .into_iter()
    .find(|m| available.contains(m))
    .unwrap_or(vk::PresentModeKHR::FIFO)
}

/// One acquired swapchain image and the semaphores of its frame.
#[derive(Debug, Clone, Copy)]
pub struct SwapchainFrame {
    /// Index of the image in the swapchain.
    pub index: u32,
    /// The image (owned by the swapchain).
    pub image: vk::Image,
    /// Its format.
    pub format: vk::Format,
    /// Its size.
    pub extent: vk::Extent2D,
    /// Signalled when the image may be written: the frame's submission waits
    /// on it at `COLOR_ATTACHMENT_OUTPUT`.
    pub acquired: vk::Semaphore,
    /// The frame's submission signals it; the present waits on it.
    pub present: vk::Semaphore,
    /// The swapchain no longer matches the surface exactly (recreate soon).
    pub suboptimal: bool,
    slot: usize,
}

struct AcquireSemaphore {
    raw: vk::Semaphore,
    /// Timeline value of the submission that last waited on it (0: none).
    last_wait: u64,
}

/// A swapchain on a [`Surface`], with its semaphores.
pub struct Swapchain {
    gpu: Gpu,
    loader: ash::khr::swapchain::Device,
    raw: vk::SwapchainKHR,
    images: Vec<vk::Image>,
    format: vk::SurfaceFormatKHR,
    extent: vk::Extent2D,
    present_mode: vk::PresentModeKHR,
    usage: vk::ImageUsageFlags,
    vsync: bool,
    acquire: Vec<AcquireSemaphore>,
    next_acquire: usize,
    present: Vec<vk::Semaphore>,
    // Last: destroyed after the swapchain.
    surface: Surface,
}

impl std::fmt::Debug for Swapchain {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Swapchain")
            .field("format", &self.format.format)
            .field("extent", &self.extent)
            .field("present_mode", &self.present_mode)
            .field("images", &self.images.len())
            .finish()
    }
}

fn semaphore(gpu: &Gpu, name: &str) -> Result<vk::Semaphore> {
    // SAFETY: `gpu`'s device is alive while `gpu` is; a default create info makes a binary
    // semaphore.
    let s = unsafe {
        gpu.device()
            .create_semaphore(&vk::SemaphoreCreateInfo::default(), None)
    }
    .vk("vkCreateSemaphore", name)?;
    gpu.set_name(s, name);
    Ok(s)
}

impl Swapchain {
    /// Creates a swapchain of `extent` (the surface's own extent wins where
    /// it dictates one) with vsync (`FIFO`) or without. `usage` adds to
    /// `COLOR_ATTACHMENT` (e.g. `TRANSFER_SRC` for screenshots) where the
    /// surface supports it.
    pub fn new(
        gpu: &Gpu,
        surface: Surface,
        extent: vk::Extent2D,
        vsync: bool,
        usage: vk::ImageUsageFlags,
    ) -> Result<Self> {
        if !gpu.has_device_extension(ash::khr::swapchain::NAME) {
            return Err(DeviceError::MissingExtension {
                name: "VK_KHR_swapchain".into(),
                on: format!(
                    "the device (create it with DeviceOptions::with_presentation): {}",
                    gpu.info().name
                ),
            });
        }
        let loader = ash::khr::swapchain::Device::new(gpu.instance(), gpu.device());
        let mut swapchain = Self {
            gpu: gpu.clone(),
            loader,
            raw: vk::SwapchainKHR::null(),
            images: Vec::new(),
            format: vk::SurfaceFormatKHR::default(),
            extent: vk::Extent2D::default(),
            present_mode: vk::PresentModeKHR::FIFO,
            usage: vk::ImageUsageFlags::COLOR_ATTACHMENT | usage,
            vsync,
            acquire: Vec::new(),
            next_acquire: 0,
            present: Vec::new(),
            surface,
        };
        swapchain.recreate(extent, vsync)?;
        Ok(swapchain)
    }

    /// Rebuilds the swapchain for a new window size or vsync choice (also
    /// after [`Self::acquire`] or [`Self::present`] reported it out of date).
    /// Waits until the queue is idle first. A zero extent (a minimized
    /// window) leaves no swapchain: [`Self::acquire`] returns `None` until
    /// the next recreate with a real size.
    pub fn recreate(&mut self, extent: vk::Extent2D, vsync: bool) -> Result<()> {
        self.gpu.wait_idle()?;
        self.gpu
            // SAFETY: the queue, locked by `with_queue`, is ours to use; waiting takes no other
            // handle.
            .with_queue(|q| unsafe { self.gpu.device().queue_wait_idle(q) })
            .vk("vkQueueWaitIdle", "swapchain recreation")?;
        self.vsync = vsync;
        let caps = self.surface.capabilities()?;
        let extent = if caps.current_extent.width != u32::MAX {
            caps.current_extent
        } else {
            vk::Extent2D {
                width: extent
                    .width
                    .clamp(caps.min_image_extent.width, caps.max_image_extent.width),
                height: extent
                    .height
                    .clamp(caps.min_image_extent.height, caps.max_image_extent.height),
            }
        };
        self.destroy_present_semaphores();
        if extent.width == 0 || extent.height == 0 {
            self.destroy_swapchain();
            self.extent = extent;
            return Ok(());
        }
        let format = choose_format(&self.surface.formats()?)
            .ok_or_else(|| DeviceError::Surface("the surface offers no format".into()))?;
        let present_mode = choose_present_mode(&self.surface.present_modes()?, vsync);
        if !caps
            .supported_usage_flags
            .contains(vk::ImageUsageFlags::COLOR_ATTACHMENT)
        {
            return Err(DeviceError::Surface(
                "swapchain images cannot be colour attachments".into(),
            ));
        }
        let usage = self.usage & caps.supported_usage_flags;
        let mut count = caps.min_image_count + 1;
        if caps.max_image_count > 0 {
            count = count.min(caps.max_image_count);
        }
        let alpha = [
            vk::CompositeAlphaFlagsKHR::OPAQUE,
            vk::CompositeAlphaFlagsKHR::INHERIT,
            vk::CompositeAlphaFlagsKHR::PRE_MULTIPLIED,
            vk::CompositeAlphaFlagsKHR::POST_MULTIPLIED,
        ]
        .into_iter()
        .find(|a| caps.supported_composite_alpha.contains(*a))
        .unwrap_or(vk::CompositeAlphaFlagsKHR::OPAQUE);
        let old = self.raw;
        let create = vk::SwapchainCreateInfoKHR::default()
            .surface(self.surface.raw())
            .min_image_count(count)
            .image_format(format.format)
            .image_color_space(format.color_space)
            .image_extent(extent)
            .image_array_layers(1)
            .image_usage(usage)
            .image_sharing_mode(vk::SharingMode::EXCLUSIVE)
            .pre_transform(caps.current_transform)
            .composite_alpha(alpha)
            .present_mode(present_mode)
            .clipped(true)
            .old_swapchain(old);
        // SAFETY: the surface is alive (owned by `self`), `old` is our current swapchain or null,
        // and the create info stays within the capabilities just queried (count, extent, usage,
        // composite alpha) with a format and present mode the surface offers; the queue is idle,
        // so nothing uses `old` any more.
        let raw = unsafe { self.loader.create_swapchain(&create, None) }
            .vk("vkCreateSwapchainKHR", "window")?;
        self.destroy_swapchain();
        self.raw = raw;
        // SAFETY: `raw` was just created by this loader.
        self.images = unsafe { self.loader.get_swapchain_images(raw) }
            .vk("vkGetSwapchainImagesKHR", "window")?;
        for (i, &image) in self.images.iter().enumerate() {
            self.gpu.set_name(image, &format!("swapchain image {i}"));
        }
        self.format = format;
        self.extent = extent;
        self.present_mode = present_mode;
        for i in 0..self.images.len() {
            let s = semaphore(&self.gpu, &format!("swapchain present {i}"))?;
            self.present.push(s);
        }
        // One acquire semaphore per image plus one: an acquire never has to
        // wait for a semaphore the GPU may still be about to wait on.
        while self.acquire.len() < self.images.len() + 1 {
            let s = semaphore(
                &self.gpu,
                &format!("swapchain acquire {}", self.acquire.len()),
            )?;
            self.acquire.push(AcquireSemaphore {
                raw: s,
                last_wait: 0,
            });
        }
        tracing::info!(
            "swapchain: {}x{} {:?} {:?}, {} images",
            extent.width,
            extent.height,
            format.format,
            present_mode,
            self.images.len()
        );
        Ok(())
    }

    fn destroy_present_semaphores(&mut self) {
        for s in self.present.drain(..) {
            // SAFETY: every caller waits for the queue to go idle first (`recreate`, `Drop`), so
            // no submission or present still waits on these semaphores; each is destroyed once, as
            // it is drained.
            unsafe { self.gpu.device().destroy_semaphore(s, None) };
        }
    }

    fn destroy_swapchain(&mut self) {
        if self.raw != vk::SwapchainKHR::null() {
            // SAFETY: `self.raw` was created by this loader and the queue is idle (both callers
            // wait first), so no acquired image is in use; a retired swapchain may be destroyed
            // once its replacement exists.
            unsafe { self.loader.destroy_swapchain(self.raw, None) };
            self.raw = vk::SwapchainKHR::null();
            self.images.clear();
        }
    }

    /// Acquires the next image. `None` when the swapchain is out of date or
    /// has no images (zero extent): call [`Self::recreate`] and try again.
    /// The caller must submit a frame that waits on `acquired` and signals
    /// `present`, report it with [`Self::submitted`], then [`Self::present`].
    pub fn acquire(&mut self, timeout_ns: u64) -> Result<Option<SwapchainFrame>> {
        if self.raw == vk::SwapchainKHR::null() {
            return Ok(None);
        }
        let slot = self.next_acquire;
        let last_wait = self.acquire[slot].last_wait;
        if last_wait > 0 {
            self.gpu.wait(last_wait)?;
        }
        let semaphore = self.acquire[slot].raw;
        // SAFETY: the swapchain is non-null and alive; `semaphore` has no pending operation: the
        // submission that last waited on it (`last_wait`) has finished, and `acquire`'s contract
        // (every acquired frame is submitted waiting on `acquired`) means it is unsignaled again.
        let result = unsafe {
            self.loader
                .acquire_next_image(self.raw, timeout_ns, semaphore, vk::Fence::null())
        };
        let (index, suboptimal) = match result {
            Ok(r) => r,
            Err(vk::Result::ERROR_OUT_OF_DATE_KHR) => return Ok(None),
            Err(e) => return Err(e).vk("vkAcquireNextImageKHR", "window"),
        };
        self.next_acquire = (slot + 1) % self.acquire.len();
        Ok(Some(SwapchainFrame {
            index,
            image: self.images[index as usize],
            format: self.format.format,
            extent: self.extent,
            acquired: semaphore,
            present: self.present[index as usize],
            suboptimal,
            slot,
        }))
    }

    /// Records that the submission with timeline value `timeline_value`
    /// waits on `frame.acquired`, so the semaphore is reused only after it.
    pub fn submitted(&mut self, frame: &SwapchainFrame, timeline_value: u64) {
        if let Some(a) = self.acquire.get_mut(frame.slot) {
            a.last_wait = timeline_value;
        }
    }

    /// Presents `frame` after its submission (waiting on `frame.present`).
    /// Returns `true` when the swapchain should be recreated (out of date or
    /// suboptimal).
    pub fn present(&mut self, frame: SwapchainFrame) -> Result<bool> {
        let waits = [frame.present];
        let swapchains = [self.raw];
        let indices = [frame.index];
        let info = vk::PresentInfoKHR::default()
            .wait_semaphores(&waits)
            .swapchains(&swapchains)
            .image_indices(&indices);
        let result = self
            .gpu
            // SAFETY: the queue is locked by `with_queue`; `info` borrows local arrays alive for
            // the call; `frame` came from `acquire` on this swapchain (its private slot says so),
            // so `frame.index` is an acquired image and `frame.present` the semaphore its
            // submission signals.
            .with_queue(|q| unsafe { self.loader.queue_present(q, &info) });
        match result {
            Ok(suboptimal) => Ok(suboptimal || frame.suboptimal),
            Err(vk::Result::ERROR_OUT_OF_DATE_KHR) => Ok(true),
            Err(e) => Err(e).vk("vkQueuePresentKHR", "window"),
        }
    }

    /// The images' format.
    pub fn format(&self) -> vk::Format {
        self.format.format
    }

    /// The images' size (zero while the window is minimized).
    pub fn extent(&self) -> vk::Extent2D {
        self.extent
    }

    /// The present mode in use.
    pub fn present_mode(&self) -> vk::PresentModeKHR {
        self.present_mode
    }

    /// Whether vsync was asked for.
    pub fn vsync(&self) -> bool {
        self.vsync
    }

    /// Number of images.
    pub fn image_count(&self) -> usize {
        self.images.len()
    }

    /// The usage the images were created with.
    pub fn usage(&self) -> vk::ImageUsageFlags {
        self.usage
    }
}

impl Drop for Swapchain {
    fn drop(&mut self) {
        let _ = self.gpu.wait_idle();
        let _ = self
            .gpu
            // SAFETY: the queue, locked by `with_queue`, is ours to use; waiting takes no other
            // handle.
            .with_queue(|q| unsafe { self.gpu.device().queue_wait_idle(q) });
        self.destroy_present_semaphores();
        for a in self.acquire.drain(..) {
            // SAFETY: the queue is idle (just above), so no submission waits on the acquire
            // semaphores; each is destroyed once, as it is drained.
            unsafe { self.gpu.device().destroy_semaphore(a.raw, None) };
        }
        self.destroy_swapchain();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn format_preference() {
        let f = |format| vk::SurfaceFormatKHR {
            format,
            color_space: vk::ColorSpaceKHR::SRGB_NONLINEAR,
        };
        let got = choose_format(&[f(vk::Format::B8G8R8A8_UNORM), f(vk::Format::B8G8R8A8_SRGB)]);
        assert_eq!(got.map(|g| g.format), Some(vk::Format::B8G8R8A8_SRGB));
        let got = choose_format(&[f(vk::Format::A2B10G10R10_UNORM_PACK32)]);
        assert_eq!(
            got.map(|g| g.format),
            Some(vk::Format::A2B10G10R10_UNORM_PACK32)
        );
        assert!(choose_format(&[]).is_none());
    }

    #[test]
    fn present_mode_choice() {
        use vk::PresentModeKHR as M;
        assert_eq!(choose_present_mode(&[M::FIFO, M::IMMEDIATE], true), M::FIFO);
        assert_eq!(
            choose_present_mode(&[M::FIFO, M::MAILBOX], false),
            M::MAILBOX
        );
        assert_eq!(
            choose_present_mode(&[M::MAILBOX, M::IMMEDIATE, M::FIFO], false),
            M::IMMEDIATE
        );
        assert_eq!(choose_present_mode(&[M::FIFO], false), M::FIFO);
    }
}
