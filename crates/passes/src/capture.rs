//! Frame captures: copies of frame images into host-visible buffers, read
//! after the frame finished. The display image for PNGs and goldens; the
//! depth, normals, shadow mask and ambient visibility for the ground-truth
//! comparisons of the benchmark.

use glam::{Mat4, Vec3, Vec4};
use penumbra_device::ash::vk;
use penumbra_device::{format_aspect, format_texel_size, DeviceError};
use penumbra_frame::{Access, Graph, Handle};

/// An image of the frame that can be read back.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum CaptureTarget {
    /// The tonemapped sRGB RGBA8 image.
    Display,
    /// G-buffer depth (f32, 0 near .. 1 far).
    Depth,
    /// G-buffer world normal (RGBA16F).
    Normal,
    /// Shadow mask: one visibility per light (RGBA8 layers, light i at layer i/4, channel i%4).
    ShadowMask,
    /// Ambient visibility (1 − occlusion).
    AmbientVisibility,
    /// SSDO's irradiance (the environment through open directions plus the
    /// bounce), which replaces the ambient term; only frames that run SSDO.
    SsdoIrradiance,
    /// The G-buffer's motion vectors ([`crate::gbuffer::MOTION_FORMAT`]);
    /// only frames that accumulate over frames write them.
    Motion,
}

/// Copies all layers of mip 0 of `image` into `buffer` (tightly packed,
/// layer after layer). A side effect: it always runs.
pub(crate) fn copy_to_host(
    g: &mut Graph<'_>,
    target: CaptureTarget,
    image: Handle<penumbra_frame::Image>,
    buffer: Handle<penumbra_frame::Buffer>,
) {
    let Some(desc) = g.image_desc(image).copied() else {
        return;
    };
    // The copy writes every texel of every layer: refuse a buffer it would
    // overrun instead of writing past its end.
    let needed = format_texel_size(desc.format).map(|t| {
        u64::from(t)
            * u64::from(desc.extent.width)
            * u64::from(desc.extent.height)
            * u64::from(desc.array_layers)
    });
    let available = g.buffer_desc(buffer).map_or(0, |b| b.size);
    let mut pass = g.add_pass(format!("capture.{target:?}").to_lowercase());
    pass.read(image, Access::TransferSrc);
    let buffer = pass.write(buffer, Access::TransferDst);
    pass.side_effect();
    pass.record(move |ctx| {
        let name = format!("capture {target:?}");
        let Some(needed) = needed else {
            return Err(DeviceError::InvalidDescription {
                name,
                reason: format!("no readback support for format {:?}", desc.format),
            }
            .into());
        };
        if available < needed {
            return Err(DeviceError::SizeMismatch {
                name,
                expected: needed,
                actual: available,
            }
            .into());
        }
        let region = vk::BufferImageCopy {
            image_subresource: vk::ImageSubresourceLayers {
                aspect_mask: format_aspect(desc.format),
                mip_level: 0,
                base_array_layer: 0,
                layer_count: desc.array_layers,
            },
            image_extent: vk::Extent3D {
                width: desc.extent.width,
                height: desc.extent.height,
                depth: 1,
            },
            ..Default::default()
        };
        let layout = ctx.layout(image)?;
        // SAFETY: `ctx.cmd` is the frame's command buffer, recording while the
        // executor runs this pass; the executor recorded this pass's barriers
        // first, so `image` is in `layout` (TRANSFER_SRC) and `buffer` ready
        // for transfer writes; both are the pass's declared resources, alive
        // until the frame finishes, and the buffer holds the `needed` bytes
        // the region covers (checked above).
        unsafe {
            ctx.device.cmd_copy_image_to_buffer(
                ctx.cmd,
                ctx.image(image)?,
                layout,
                ctx.buffer(buffer)?,
                &[region],
            )
        };
        Ok(())
    });
}

/// Bytes a capture of `desc` needs.
pub(crate) fn capture_bytes(format: vk::Format, width: u32, height: u32, layers: u32) -> u64 {
    u64::from(format_texel_size(format).unwrap_or(4))
        * u64::from(width)
        * u64::from(height)
        * u64::from(layers)
}

/// A display image read back to the CPU.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Capture {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// sRGB-encoded RGBA8 pixels, rows top to bottom.
    pub rgba: Vec<u8>,
}

/// Everything captured from one frame.
#[derive(Debug, Clone, Default)]
pub struct FrameCapture {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// The camera's world → clip matrix of the frame.
    pub view_proj: Mat4,
    /// Display RGBA8 (sRGB).
    pub display: Option<Vec<u8>>,
    /// Depth per pixel.
    pub depth: Option<Vec<f32>>,
    /// World normal per pixel.
    pub normal: Option<Vec<Vec3>>,
    /// Per light, visibility per pixel (0..1).
    pub shadow_visibility: Option<Vec<Vec<f32>>>,
    /// Ambient visibility per pixel (0..1).
    pub ambient_visibility: Option<Vec<f32>>,
    /// SSDO's irradiance per pixel (renderer units, before albedo).
    pub ssdo_irradiance: Option<Vec<Vec3>>,
    /// Motion vector per pixel: uv in the previous frame minus uv now (xy),
    /// view-space z then (z), 1 where only the camera moved the point and
    /// 2 where its mesh moved too (w; 0: background).
    pub motion: Option<Vec<Vec4>>,
}

impl FrameCapture {
    /// The display image as a [`Capture`].
    pub fn display_capture(&self) -> Option<Capture> {
        self.display.clone().map(|rgba| Capture {
            width: self.width,
            height: self.height,
            rgba,
        })
    }

    /// World position of pixel `(x, y)`'s surface, `None` for background.
    pub fn world_position(&self, x: u32, y: u32) -> Option<Vec3> {
        let depth = self.depth.as_ref()?;
        let d = *depth.get((y * self.width + x) as usize)?;
        if d >= 1.0 {
            return None;
        }
        let ndc = Vec4::new(
            (x as f32 + 0.5) / self.width as f32 * 2.0 - 1.0,
            (y as f32 + 0.5) / self.height as f32 * 2.0 - 1.0,
            d,
            1.0,
        );
        let world = self.view_proj.inverse() * ndc;
        Some(world.truncate() / world.w)
    }

    /// Where world point `p` lands in this frame: the four pixels around it
    /// (indices into the per-pixel data) with their bilinear weights, when
    /// all four see surfaces within `reach` of `p` (the same surface, not a
    /// silhouette); `None` off the image or behind the camera. For
    /// following a surface point from frame to frame.
    pub fn texels_around(&self, p: Vec3, reach: f32) -> Option<[(usize, f32); 4]> {
        let clip = self.view_proj * p.extend(1.0);
        if clip.w <= 0.0 {
            return None;
        }
        let (w, h) = (self.width, self.height);
        let x = (clip.x / clip.w * 0.5 + 0.5) * w as f32 - 0.5;
        let y = (clip.y / clip.w * 0.5 + 0.5) * h as f32 - 0.5;
        if !(x >= 0.0 && y >= 0.0 && x < (w - 1) as f32 && y < (h - 1) as f32) {
            return None;
        }
        let (x0, y0) = (x.floor() as u32, y.floor() as u32);
        let (fx, fy) = (x.fract(), y.fract());
        let mut out = [(0, 0.0); 4];
        for (k, (dx, dy)) in [(0, 0), (1, 0), (0, 1), (1, 1)].into_iter().enumerate() {
            let q = self.world_position(x0 + dx, y0 + dy)?;
            if q.distance(p) > reach {
                return None;
            }
            let wx = if dx == 0 { 1.0 - fx } else { fx };
            let wy = if dy == 0 { 1.0 - fy } else { fy };
            out[k] = (((y0 + dy) * w + x0 + dx) as usize, wx * wy);
        }
        Some(out)
    }
}

/// IEEE half to f32 (normals are stored as RGBA16F).
pub(crate) fn f16_to_f32(bits: u16) -> f32 {
    let sign = if bits & 0x8000 != 0 { -1.0 } else { 1.0 };
    let exponent = i32::from((bits >> 10) & 0x1f);
    let mantissa = f32::from(bits & 0x3ff);
    match exponent {
        0 => sign * mantissa * 2f32.powi(-24),
        31 => {
            if mantissa == 0.0 {
                sign * f32::INFINITY
            } else {
                f32::NAN
            }
        }
        e => sign * (1.0 + mantissa / 1024.0) * 2f32.powi(e - 15),
    }
}

/// The rgb of every texel of an RGBA16F image.
fn decode_rgba16f_rgb(bytes: &[u8]) -> Vec<Vec3> {
    decode_rgba16f(bytes)
        .into_iter()
        .map(Vec4::truncate)
        .collect()
}

fn decode_rgba16f(bytes: &[u8]) -> Vec<Vec4> {
    let half = |c: &[u8], i: usize| f16_to_f32(u16::from_le_bytes([c[2 * i], c[2 * i + 1]]));
    bytes
        .chunks_exact(8)
        .map(|c| Vec4::new(half(c, 0), half(c, 1), half(c, 2), half(c, 3)))
        .collect()
}

/// Decodes a raw capture buffer into `out`.
pub(crate) fn decode(
    target: CaptureTarget,
    bytes: &[u8],
    (w, h): (u32, u32),
    out: &mut FrameCapture,
) {
    let pixels = (w * h) as usize;
    match target {
        CaptureTarget::Display => out.display = Some(bytes.to_vec()),
        CaptureTarget::Depth => {
            out.depth = Some(
                bytes
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect(),
            );
        }
        CaptureTarget::Normal => out.normal = Some(decode_rgba16f_rgb(bytes)),
        CaptureTarget::SsdoIrradiance => out.ssdo_irradiance = Some(decode_rgba16f_rgb(bytes)),
        CaptureTarget::Motion => out.motion = Some(decode_rgba16f(bytes)),
        CaptureTarget::ShadowMask => {
            let layers = bytes.len() / (pixels * 4).max(1);
            let mut lights = Vec::with_capacity(layers * 4);
            for layer in 0..layers {
                for channel in 0..4 {
                    let base = layer * pixels * 4;
                    lights.push(
                        (0..pixels)
                            .map(|p| f32::from(bytes[base + p * 4 + channel]) / 255.0)
                            .collect(),
                    );
                }
            }
            out.shadow_visibility = Some(lights);
        }
        CaptureTarget::AmbientVisibility => {
            // One value per pixel in the red channel of an RGBA16F or R16F image.
            let stride = bytes.len() / pixels.max(1);
            out.ambient_visibility = Some(
                (0..pixels)
                    .map(|p| {
                        f16_to_f32(u16::from_le_bytes([
                            bytes[p * stride],
                            bytes[p * stride + 1],
                        ]))
                    })
                    .collect(),
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use penumbra_device::{Buffer, DeviceOptions, Gpu, Image, ImageInfo, Memory};
    use penumbra_frame::execute::{Executor, ExecutorOptions, FrameError};
    use penumbra_frame::{BufferDesc, ImageDesc, ImportedBuffer, ImportedImage, ResourceState};

    #[test]
    fn half_floats() {
        assert_eq!(f16_to_f32(0x3c00), 1.0);
        assert_eq!(f16_to_f32(0xbc00), -1.0);
        assert_eq!(f16_to_f32(0x3800), 0.5);
        assert_eq!(f16_to_f32(0x0000), 0.0);
        assert!((f16_to_f32(0x3555) - 0.333_25).abs() < 1e-4);
    }

    /// A capture graph of the 8×8 RGBA8 `image` into the imported `buffer`.
    fn capture_into(image: &Image, buffer: &Buffer) -> Graph<'static> {
        let mut g = Graph::new();
        let desc = ImageDesc::d2(vk::Format::R8G8B8A8_UNORM, 8, 8);
        let image = g.import_image(
            "captured",
            desc,
            ImportedImage {
                raw: image.raw(),
                initial: ResourceState::Undefined,
                final_state: None,
            },
        );
        let buffer = g.import_buffer(
            "host",
            BufferDesc::new(buffer.size()),
            ImportedBuffer {
                raw: buffer.raw(),
                initial: ResourceState::Undefined,
                final_state: Some(ResourceState::Access(Access::HostRead)),
            },
        );
        copy_to_host(&mut g, CaptureTarget::Display, image, buffer);
        g
    }

    #[test]
    fn a_capture_into_a_too_small_buffer_is_refused() {
        let gpu = Gpu::new(&DeviceOptions::validated()).expect("a Vulkan 1.3 device");
        let info = ImageInfo::d2(
            vk::Format::R8G8B8A8_UNORM,
            8,
            8,
            vk::ImageUsageFlags::TRANSFER_SRC | vk::ImageUsageFlags::SAMPLED,
        );
        let image = Image::new(&gpu, "captured", info).unwrap();
        let host = |bytes| {
            let usage = vk::BufferUsageFlags::TRANSFER_DST;
            Buffer::new(&gpu, "host", bytes, usage, Memory::GpuToCpu).unwrap()
        };
        let mut executor = Executor::new(&gpu, ExecutorOptions::default()).unwrap();
        let small = host(8 * 8 * 4 - 4);
        match executor.execute(capture_into(&image, &small)) {
            Err(FrameError::Pass { pass, source }) => {
                assert_eq!(pass, "capture.display");
                let e = source.downcast_ref::<DeviceError>();
                assert!(
                    matches!(
                        e,
                        Some(DeviceError::SizeMismatch {
                            expected: 256,
                            actual: 252,
                            ..
                        })
                    ),
                    "{e:?}"
                );
            }
            Err(e) => panic!("wrong error: {e}"),
            Ok(_) => panic!("a capture overran its buffer"),
        }
        // The right size records, runs and stays validation-clean.
        let fits = host(8 * 8 * 4);
        let submission = executor.execute(capture_into(&image, &fits)).unwrap();
        executor.wait(submission).unwrap();
        let messages = gpu.validation_log().messages();
        assert!(messages.is_empty(), "{messages:#?}");
    }
}
