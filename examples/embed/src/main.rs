//! Embedding Penumbra in a host application.
//!
//! The host creates its own Vulkan instance, device and queue with plain
//! ash (the renderer only needs Vulkan 1.3 with dynamic rendering,
//! synchronization2 and timeline semaphores), and its own image. It wraps
//! them with `Gpu::from_raw` (which never destroys them), creates a
//! `Renderer` for a scene, renders a few frames into its image with
//! `Renderer::render_into` — the frame graph moves the image from the state
//! the host declares to the state the host asks for — prints the per-pass
//! GPU timings, copies the image to host memory with its own commands and
//! writes a PNG. Then it drops the renderer and destroys its objects itself.
//!
//! With `--pin DIR` the host pins two of its own frames instead (frame-capture
//! regression testing with the library API): it renders the scene from its
//! first camera and from above, compares each read-back frame with its golden
//! `DIR/camera.png` and `DIR/above.png` through `penumbra_compare` (rounding
//! forgiven, then FLIP), writes `DIR/failures/NAME-actual.png` and
//! `NAME-difference.png` for a frame that changed and exits non-zero;
//! `--bless` writes the goldens. The example's own goldens are in
//! `examples/embed/goldens/` (`--pin examples/embed/goldens` with the default
//! scene, `--size 128x96` and frame count); its test runs it.
//!
//! ```sh
//! cargo run -p penumbra-embed-example -- [SCENE] [--frames N] [--size WxH] [--out PNG] [--validation]
//! cargo run -p penumbra-embed-example -- --renderer-device   # let the renderer create the device
//! cargo run -p penumbra-embed-example -- --size 128x96 --pin examples/embed/goldens [--bless]
//! ```

// Every unsafe block says why it is sound (issue 15); keep it that way.
#![warn(clippy::undocumented_unsafe_blocks)]

use anyhow::{bail, Context, Result};
use ash::vk;
use penumbra_compare::Tolerance;
use penumbra_device::{DeviceOptions, Gpu, OptionalFeatures, RawDevice};
use penumbra_frame::{Access, ResourceState};
use penumbra_passes::scene::{Camera, Scene};
use penumbra_passes::shadow::{ShadowFilter, ShadowSettings};
use penumbra_passes::{ExternalTarget, RenderSettings, Renderer};
use std::path::{Path, PathBuf};

struct Options {
    scene: String,
    frames: u32,
    size: (u32, u32),
    out: String,
    validation: bool,
    renderer_device: bool,
    /// Pin two frames against the goldens in this folder instead of writing `out`.
    pin: Option<PathBuf>,
    /// With `pin`: write the goldens instead of comparing.
    bless: bool,
}

fn parse_args() -> Result<Options> {
    let mut o = Options {
        scene: "demo".into(),
        frames: 4,
        size: (640, 360),
        out: "embed.png".into(),
        validation: false,
        renderer_device: false,
        pin: None,
        bless: false,
    };
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = |name: &str| args.next().with_context(|| format!("{name} needs a value"));
        match a.as_str() {
            "--frames" => o.frames = value("--frames")?.parse().context("--frames")?,
            "--out" => o.out = value("--out")?,
            "--size" => {
                let v = value("--size")?;
                let (w, h) = v.split_once('x').context("--size is WIDTHxHEIGHT")?;
                o.size = (w.parse()?, h.parse()?);
            }
            "--validation" => o.validation = true,
            "--renderer-device" => o.renderer_device = true,
            "--pin" => o.pin = Some(value("--pin")?.into()),
            "--bless" => o.bless = true,
            s if s.starts_with("--") => bail!("unknown option {s}"),
            s => o.scene = s.to_string(),
        }
    }
    if o.bless && o.pin.is_none() {
        bail!("--bless writes the goldens of --pin DIR: give --pin too");
    }
    Ok(o)
}

/// The host's two pinned frames: the scene's first camera, and a view from
/// above that sees the shadows on the ground from the other side.
fn pinned_cameras(scene: &Scene, first: &Camera) -> [(&'static str, Camera); 2] {
    let bounds = scene.bounds();
    let radius = (bounds.size().length() * 0.5).max(1e-3);
    let eye = bounds.center() + glam::Vec3::new(-0.6, 1.1, 0.9) * radius;
    [
        ("camera", first.clone()),
        (
            "above",
            Camera::looking_at("above", eye, bounds.center(), 0.8),
        ),
    ]
}

/// Compares each `(name, RGBA8)` frame with `dir/NAME.png` (or writes the
/// goldens when `bless`), reporting every frame before failing.
fn pin(dir: &Path, bless: bool, frames: &[(&str, Vec<u8>)], (w, h): (u32, u32)) -> Result<()> {
    let save = |path: &Path, data: &[u8], kind| {
        image::save_buffer(path, data, w, h, kind)
            .with_context(|| format!("writing {}", path.display()))
    };
    if bless {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let tolerance = Tolerance::default();
    let mut failures = Vec::new();
    for (name, rgba) in frames {
        let golden = dir.join(format!("{name}.png"));
        if bless {
            save(&golden, rgba, image::ExtendedColorType::Rgba8)?;
            println!("{name}: blessed {}", golden.display());
            continue;
        }
        let reference = match image::open(&golden) {
            Ok(image) => image.to_rgba8(),
            Err(e) => {
                println!("{name}: no golden {} ({e})", golden.display());
                failures.push(format!(
                    "{name}: no golden {}: run with --bless to write it",
                    golden.display()
                ));
                continue;
            }
        };
        if reference.dimensions() != (w, h) {
            failures.push(format!(
                "{name}: the golden {} is {}x{}, the frame {w}x{h}",
                golden.display(),
                reference.width(),
                reference.height()
            ));
            continue;
        }
        let comparison = penumbra_compare::compare(reference.as_raw(), rgba, w, h, &tolerance)?;
        println!("{name}: {}", comparison.summary());
        let Some(reason) = comparison.failure(&tolerance) else {
            continue;
        };
        let out = dir.join("failures");
        std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
        let actual = out.join(format!("{name}-actual.png"));
        let difference = out.join(format!("{name}-difference.png"));
        save(&actual, rgba, image::ExtendedColorType::Rgba8)?;
        save(
            &difference,
            &comparison.difference_image(),
            image::ExtendedColorType::Rgb8,
        )?;
        failures.push(format!(
            "{name}: {reason}; actual {}, difference {}",
            actual.display(),
            difference.display()
        ));
    }
    if !failures.is_empty() {
        bail!(
            "{} of {} pinned frame(s) changed:\n{}",
            failures.len(),
            frames.len(),
            failures.join("\n")
        );
    }
    if !bless {
        println!(
            "{} pinned frame(s) match their goldens in {}",
            frames.len(),
            dir.display()
        );
    }
    Ok(())
}

/// The host's own Vulkan objects.
struct Host {
    /// The loader (kept alive as long as the instance).
    entry: ash::Entry,
    instance: ash::Instance,
    physical: vk::PhysicalDevice,
    device: ash::Device,
    family: u32,
    queue: vk::Queue,
}

impl Host {
    fn new(validation: bool) -> Result<Self> {
        // SAFETY: loading the system's Vulkan loader runs its initialisers, which support being
        // loaded into a process like this; `entry` is kept in `Host` as long as the instance.
        let entry = unsafe { ash::Entry::load() }.context("loading libvulkan")?;
        let app = vk::ApplicationInfo::default()
            .application_name(c"penumbra embedding example")
            .api_version(vk::API_VERSION_1_3);
        let layers = [c"VK_LAYER_KHRONOS_validation".as_ptr()];
        let mut create = vk::InstanceCreateInfo::default().application_info(&app);
        if validation {
            create = create.enabled_layer_names(&layers);
        }
        let instance =
            // SAFETY: `create` borrows `app` and `layers` (a 'static C string), locals alive for
            // the call; the layer is only asked for with `--validation`, whose users have it
            // installed (creation fails cleanly otherwise).
            unsafe { entry.create_instance(&create, None) }.context("vkCreateInstance")?;
        // The first Vulkan 1.3 device with a graphics+compute queue.
        let mut choice = None;
        // SAFETY: `instance` was just created and is alive until the end of `main`.
        for p in unsafe { instance.enumerate_physical_devices() }? {
            // SAFETY: `p` was just enumerated from the live `instance`; the call only reads.
            let props = unsafe { instance.get_physical_device_properties(p) };
            if props.api_version < vk::API_VERSION_1_3 {
                continue;
            }
            // SAFETY: `p` was just enumerated from the live `instance`; the call only reads.
            let families = unsafe { instance.get_physical_device_queue_family_properties(p) };
            if let Some(i) = families.iter().position(|f| {
                f.queue_flags
                    .contains(vk::QueueFlags::GRAPHICS | vk::QueueFlags::COMPUTE)
            }) {
                choice = Some((p, i as u32));
                break;
            }
        }
        let Some((physical, family)) = choice else {
            // SAFETY: the instance was created above and nothing was made from it.
            unsafe { instance.destroy_instance(None) };
            bail!("no Vulkan 1.3 device with a graphics queue");
        };
        let priorities = [1.0];
        let queues = [vk::DeviceQueueCreateInfo::default()
            .queue_family_index(family)
            .queue_priorities(&priorities)];
        // What the renderer requires, plus maintenance4 (recommended).
        let mut v12 = vk::PhysicalDeviceVulkan12Features::default().timeline_semaphore(true);
        let mut v13 = vk::PhysicalDeviceVulkan13Features::default()
            .dynamic_rendering(true)
            .synchronization2(true)
            .maintenance4(true);
        let create = vk::DeviceCreateInfo::default()
            .queue_create_infos(&queues)
            .push_next(&mut v12)
            .push_next(&mut v13);
        let device =
            // SAFETY: `physical` is a Vulkan 1.3 device of the live instance, where timeline
            // semaphores, dynamic rendering, synchronization2 and maintenance4 are all required
            // features, so enabling them is valid; `create` borrows locals alive for the call;
            // `family` is a graphics+compute family of `physical`.
            unsafe { instance.create_device(physical, &create, None) }.context("vkCreateDevice")?;
        // SAFETY: `create` asked for one queue of `family`, so queue 0 exists.
        let queue = unsafe { device.get_device_queue(family, 0) };
        Ok(Self {
            entry,
            instance,
            physical,
            device,
            family,
            queue,
        })
    }

    fn raw(&self) -> RawDevice {
        RawDevice {
            entry: self.entry.clone(),
            instance: self.instance.clone(),
            physical_device: self.physical,
            device: self.device.clone(),
            queue_family: self.family,
            queue: self.queue,
            enabled_features: OptionalFeatures::default(),
            device_extensions: Vec::new(),
            debug_utils: false,
            capture_messages: false,
        }
    }
}

/// An image and its memory, made with raw Vulkan calls on `device`.
struct HostImage {
    image: vk::Image,
    memory: vk::DeviceMemory,
}

fn memory_type(
    instance: &ash::Instance,
    physical: vk::PhysicalDevice,
    bits: u32,
    flags: vk::MemoryPropertyFlags,
) -> Result<u32> {
    // SAFETY: `physical` belongs to the live `instance` (the host's or the renderer's own, from
    // `raw_handles`); the call only reads.
    let props = unsafe { instance.get_physical_device_memory_properties(physical) };
    (0..props.memory_type_count)
        .find(|&i| {
            bits & (1 << i) != 0
                && props.memory_types[i as usize]
                    .property_flags
                    .contains(flags)
        })
        .context("no suitable memory type")
}

fn create_image(
    instance: &ash::Instance,
    physical: vk::PhysicalDevice,
    device: &ash::Device,
    format: vk::Format,
    (w, h): (u32, u32),
) -> Result<HostImage> {
    let info = vk::ImageCreateInfo::default()
        .image_type(vk::ImageType::TYPE_2D)
        .format(format)
        .extent(vk::Extent3D {
            width: w,
            height: h,
            depth: 1,
        })
        .mip_levels(1)
        .array_layers(1)
        .samples(vk::SampleCountFlags::TYPE_1)
        .tiling(vk::ImageTiling::OPTIMAL)
        // COLOR_ATTACHMENT for the renderer, TRANSFER_SRC for our readback.
        .usage(vk::ImageUsageFlags::COLOR_ATTACHMENT | vk::ImageUsageFlags::TRANSFER_SRC);
    // SAFETY: `device` is alive until the end of `main`; `info` describes a valid 2D colour image
    // with usages lavapipe and every Vulkan 1.3 device support for RGBA8 sRGB.
    let image = unsafe { device.create_image(&info, None) }?;
    // SAFETY: `image` was just created on `device`.
    let req = unsafe { device.get_image_memory_requirements(image) };
    let alloc = vk::MemoryAllocateInfo::default()
        .allocation_size(req.size)
        .memory_type_index(memory_type(
            instance,
            physical,
            req.memory_type_bits,
            vk::MemoryPropertyFlags::DEVICE_LOCAL,
        )?);
    // SAFETY: `alloc` asks for the image's own size in a memory type its requirements allow
    // (`memory_type`).
    let memory = unsafe { device.allocate_memory(&alloc, None) }?;
    // SAFETY: `memory` was allocated for exactly this image's requirements, so offset 0 is aligned
    // and large enough; the image has no memory yet.
    unsafe { device.bind_image_memory(image, memory, 0) }?;
    Ok(HostImage { image, memory })
}

/// Copies the image (left in TRANSFER_SRC_OPTIMAL by the renderer's frame)
/// to host memory with the host's own command buffer on the shared queue.
fn read_back(
    gpu: &Gpu,
    instance: &ash::Instance,
    physical: vk::PhysicalDevice,
    device: &ash::Device,
    family: u32,
    image: vk::Image,
    (w, h): (u32, u32),
) -> Result<Vec<u8>> {
    let size = u64::from(w) * u64::from(h) * 4;
    // SAFETY: every handle here is created in this block on the live `device` and destroyed in it
    // after the fence says the GPU is done. The image is in TRANSFER_SRC_OPTIMAL and idle: the
    // renderer's last frame left it there and `main` waited for that frame (`wait`, `finish`)
    // before calling this. The copy covers `w`×`h` RGBA8 texels, the `size` bytes of `buffer`; the
    // queue is submitted to only through `gpu.with_queue`, which serialises it with the renderer.
    // The mapping covers `size` bytes of host-coherent memory that the GPU finished writing
    // (fence), and is read into a Vec before it is unmapped.
    unsafe {
        let buffer = device.create_buffer(
            &vk::BufferCreateInfo::default()
                .size(size)
                .usage(vk::BufferUsageFlags::TRANSFER_DST),
            None,
        )?;
        let req = device.get_buffer_memory_requirements(buffer);
        let memory = device.allocate_memory(
            &vk::MemoryAllocateInfo::default()
                .allocation_size(req.size)
                .memory_type_index(memory_type(
                    instance,
                    physical,
                    req.memory_type_bits,
                    vk::MemoryPropertyFlags::HOST_VISIBLE | vk::MemoryPropertyFlags::HOST_COHERENT,
                )?),
            None,
        )?;
        device.bind_buffer_memory(buffer, memory, 0)?;
        let pool = device.create_command_pool(
            &vk::CommandPoolCreateInfo::default().queue_family_index(family),
            None,
        )?;
        let cmd = device.allocate_command_buffers(
            &vk::CommandBufferAllocateInfo::default()
                .command_pool(pool)
                .command_buffer_count(1),
        )?[0];
        device.begin_command_buffer(cmd, &vk::CommandBufferBeginInfo::default())?;
        let region = vk::BufferImageCopy {
            image_subresource: vk::ImageSubresourceLayers {
                aspect_mask: vk::ImageAspectFlags::COLOR,
                mip_level: 0,
                base_array_layer: 0,
                layer_count: 1,
            },
            image_extent: vk::Extent3D {
                width: w,
                height: h,
                depth: 1,
            },
            ..Default::default()
        };
        device.cmd_copy_image_to_buffer(
            cmd,
            image,
            vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
            buffer,
            &[region],
        );
        let to_host = [vk::BufferMemoryBarrier2::default()
            .src_stage_mask(vk::PipelineStageFlags2::COPY)
            .src_access_mask(vk::AccessFlags2::TRANSFER_WRITE)
            .dst_stage_mask(vk::PipelineStageFlags2::HOST)
            .dst_access_mask(vk::AccessFlags2::HOST_READ)
            .buffer(buffer)
            .size(vk::WHOLE_SIZE)];
        device.cmd_pipeline_barrier2(
            cmd,
            &vk::DependencyInfo::default().buffer_memory_barriers(&to_host),
        );
        device.end_command_buffer(cmd)?;
        let fence = device.create_fence(&vk::FenceCreateInfo::default(), None)?;
        let cmds = [cmd];
        let submit = vk::SubmitInfo::default().command_buffers(&cmds);
        // The renderer may submit to this queue too: lock it while we do.
        gpu.with_queue(|q| device.queue_submit(q, &[submit], fence))?;
        device.wait_for_fences(&[fence], true, u64::MAX)?;
        let ptr = device.map_memory(memory, 0, size, vk::MemoryMapFlags::empty())? as *const u8;
        let pixels = std::slice::from_raw_parts(ptr, size as usize).to_vec();
        device.unmap_memory(memory);
        device.destroy_fence(fence, None);
        device.destroy_command_pool(pool, None);
        device.destroy_buffer(buffer, None);
        device.free_memory(memory, None);
        Ok(pixels)
    }
}

fn main() -> Result<()> {
    let o = parse_args()?;
    let scene =
        Scene::from_name_or_path(&o.scene).with_context(|| format!("loading `{}`", o.scene))?;
    let camera = scene
        .cameras
        .first()
        .cloned()
        .unwrap_or_else(|| Camera::framing(&scene.bounds()));
    let settings = RenderSettings {
        width: o.size.0,
        height: o.size.1,
        shadows: ShadowSettings::with_filter(ShadowFilter::Poisson { taps: 16 }),
        ..RenderSettings::default()
    };
    let format = vk::Format::R8G8B8A8_SRGB;

    // Either the host's own device, or one the renderer creates.
    let host = if o.renderer_device {
        None
    } else {
        Some(Host::new(o.validation)?)
    };
    let gpu = match &host {
        // SAFETY: the host's objects outlive `gpu` and everything made from it (they are destroyed
        // at the end of main, after the renderer), they are valid and created as `RawDevice` asks
        // (Vulkan 1.3 with dynamic rendering, synchronization2 and timeline semaphores, a
        // graphics+compute family), and the host uses the queue only through `gpu.with_queue`.
        Some(h) => unsafe { Gpu::from_raw(h.raw()) }?,
        None => Gpu::new(&DeviceOptions {
            validation: Some(o.validation),
            ..DeviceOptions::default()
        })?,
    };
    println!(
        "device: {} ({}), renderer owns it: {}",
        gpu.info().name,
        gpu.info().driver_info,
        gpu.owns_device()
    );
    // The host's image is made with raw calls on whichever device is used.
    let raw = gpu.raw_handles();
    let target_image = create_image(
        &raw.instance,
        raw.physical_device,
        &raw.device,
        format,
        o.size,
    )?;

    let mut renderer = Renderer::new(&gpu, &scene)?;
    let target = ExternalTarget::new(
        target_image.image,
        format,
        vk::Extent2D {
            width: o.size.0,
            height: o.size.1,
        },
    )
    .with_final_state(ResourceState::Access(Access::TransferSrc));
    let frames = o.frames.max(1);
    // Renders `frames` frames from `camera` into the host image and reads the
    // last one back with the host's own commands.
    let render_and_read = |renderer: &mut Renderer, camera: &Camera| -> Result<Vec<u8>> {
        let mut last = None;
        for _ in 0..frames {
            last = Some(renderer.render_into(camera, &settings, &target)?);
        }
        if let Some(s) = last {
            renderer.executor().wait(s)?;
        }
        read_back(
            &gpu,
            &raw.instance,
            raw.physical_device,
            &raw.device,
            raw.queue_family,
            target_image.image,
            o.size,
        )
    };
    let pinned = match &o.pin {
        Some(dir) => {
            let mut captured = Vec::new();
            for (name, camera) in pinned_cameras(&scene, &camera) {
                captured.push((name, render_and_read(&mut renderer, &camera)?));
            }
            renderer.finish()?;
            Some(pin(dir, o.bless, &captured, o.size))
        }
        None => {
            let pixels = render_and_read(&mut renderer, &camera)?;
            renderer.finish()?;
            let profile = renderer.executor().profile();
            println!("per-pass GPU time, median of {frames} frame(s):");
            for pass in profile.summary() {
                match pass.gpu_ms_median {
                    Some(ms) => println!("  {:<28} {ms:8.3} ms", pass.name),
                    None => println!("  {:<28}      n/a", pass.name),
                }
            }
            if let Some(total) = profile.gpu_frame_ms_median() {
                println!("  {:<28} {total:8.3} ms", "frame");
            }
            image::save_buffer(
                &o.out,
                &pixels,
                o.size.0,
                o.size.1,
                image::ExtendedColorType::Rgba8,
            )
            .with_context(|| format!("writing {}", o.out))?;
            println!("wrote {} ({}x{})", o.out, o.size.0, o.size.1);
            None
        }
    };

    drop(renderer);
    // SAFETY: the renderer is dropped and its last frame finished (`wait` above), so nothing uses
    // the host image any more; image and memory are destroyed once, image first.
    unsafe {
        raw.device.destroy_image(target_image.image, None);
        raw.device.free_memory(target_image.memory, None);
    }
    drop(gpu);
    if let Some(h) = host {
        // The renderer is gone; the host still owns (and now destroys) its objects.
        // SAFETY: `gpu` and everything made from it are gone, the queue is idle after the wait,
        // and the device goes before the instance it came from.
        unsafe {
            h.device.device_wait_idle()?;
            h.device.destroy_device(None);
            h.instance.destroy_instance(None);
        }
    }
    // A changed frame fails only after the host has destroyed its objects.
    pinned.unwrap_or(Ok(()))
}
