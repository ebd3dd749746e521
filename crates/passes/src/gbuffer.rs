//! G-buffer pass: depth (D32), world normal and base colour of the visible
//! surfaces, from the scene's meshes (shaders/gbuffer.glsl).

use crate::frame_inputs::FrameInputs;
use crate::gpu_scene::{Draw, GpuScene, ATTRIBUTE_STRIDE, POSITION_STRIDE};
use crate::pipelines::{binding, PipelineSet, ShaderVariant};
use crate::shadow::views::aabb_in_view;
use crate::PassesError;
use penumbra_device::ash::vk;
use penumbra_device::pipeline::GraphicsDesc;
use penumbra_device::{DescriptorWriter, Gpu, PipelineLayout};
use penumbra_frame::{Access, Graph, Handle, Image, ImageDesc};
use std::sync::Arc;

/// Depth format of the G-buffer.
pub const DEPTH_FORMAT: vk::Format = vk::Format::D32_SFLOAT;
/// Format of the world-space normal (xyz) and view-space z (w; 0 where no
/// surface is), which the AO passes read together in one fetch. Half floats
/// hold z to 0.05% of the distance, well inside the AO tests' tolerances
/// (0.2% and up).
pub const NORMAL_FORMAT: vk::Format = vk::Format::R16G16B16A16_SFLOAT;
/// Base colour format (stored sRGB-encoded for precision in dark tones).
pub const BASE_COLOR_FORMAT: vk::Format = vk::Format::R8G8B8A8_SRGB;

/// The G-buffer images, as written by [`gbuffer`].
#[derive(Debug, Clone, Copy)]
pub struct GBuffer {
    /// Hardware depth, 0 near .. 1 far (1: background).
    pub depth: Handle<Image>,
    /// World-space unit normal, facing the camera.
    pub normal: Handle<Image>,
    /// Linear base colour (sRGB-encoded storage).
    pub base_color: Handle<Image>,
    /// What the pass draws.
    pub stats: GeometryStats,
}

/// The G-buffer's draws in one frame: clusters outside the camera's
/// frustum are skipped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct GeometryStats {
    /// Clusters in the scene.
    pub clusters: usize,
    /// Clusters drawn (one draw each).
    pub draws: usize,
    /// Triangles drawn.
    pub triangles: u64,
}

/// The G-buffer pipelines: untextured and textured.
pub fn pipeline_variants() -> [ShaderVariant; 2] {
    [
        ShaderVariant::new("gbuffer.glsl", &[]),
        ShaderVariant::new("gbuffer.glsl", &[("HAS_TEXTURE", "1")]),
    ]
}

/// Builds the graphics pipeline description of one G-buffer variant.
pub fn pipeline_desc<'a>(vertex: &'a [u32], fragment: &'a [u32]) -> GraphicsDesc<'a> {
    GraphicsDesc {
        vertex,
        fragment: Some(fragment),
        vertex_bindings: vec![
            vk::VertexInputBindingDescription {
                binding: 0,
                stride: POSITION_STRIDE,
                input_rate: vk::VertexInputRate::VERTEX,
            },
            vk::VertexInputBindingDescription {
                binding: 1,
                stride: ATTRIBUTE_STRIDE,
                input_rate: vk::VertexInputRate::VERTEX,
            },
        ],
        vertex_attributes: vec![
            vk::VertexInputAttributeDescription {
                location: 0,
                binding: 0,
                format: vk::Format::R32G32B32_SFLOAT,
                offset: 0,
            },
            vk::VertexInputAttributeDescription {
                location: 1,
                binding: 1,
                format: vk::Format::R32G32B32_SFLOAT,
                offset: 0,
            },
            vk::VertexInputAttributeDescription {
                location: 2,
                binding: 1,
                format: vk::Format::R32G32_SFLOAT,
                offset: 12,
            },
            vk::VertexInputAttributeDescription {
                location: 3,
                binding: 1,
                format: vk::Format::R8G8B8A8_UNORM,
                offset: 20,
            },
        ],
        color_formats: vec![NORMAL_FORMAT, BASE_COLOR_FORMAT],
        depth_format: Some(DEPTH_FORMAT),
        depth_test: true,
        depth_write: true,
        depth_compare: vk::CompareOp::LESS,
        depth_clamp: false,
        depth_bias: false,
        // Scenes may contain open or single-sided geometry: draw both sides.
        cull_mode: vk::CullModeFlags::NONE,
        front_face: vk::FrontFace::COUNTER_CLOCKWISE,
    }
}

/// The pipeline layout: set 0 the frame uniforms, set 1 the material
/// texture (bound only by the textured variant); the base colour factor is
/// a push constant.
pub fn layout(gpu: &Gpu) -> Result<Arc<PipelineLayout>, PassesError> {
    let stages = vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT;
    let frame = [binding(0, vk::DescriptorType::UNIFORM_BUFFER, stages)];
    let texture = [binding(
        0,
        vk::DescriptorType::COMBINED_IMAGE_SAMPLER,
        vk::ShaderStageFlags::FRAGMENT,
    )];
    Ok(Arc::new(PipelineLayout::new(
        gpu,
        "gbuffer.layout",
        &[&frame, &texture],
        16,
    )?))
}

/// Builds both G-buffer variants.
pub fn build_pipelines(
    set: &mut PipelineSet,
    layout: &Arc<PipelineLayout>,
) -> Result<(), PassesError> {
    for variant in pipeline_variants() {
        set.add_graphics(variant, layout, pipeline_desc)?;
    }
    Ok(())
}

/// Adds the G-buffer pass.
pub fn gbuffer<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    scene: &'a GpuScene,
    pipelines: &'a PipelineSet,
) -> GBuffer {
    let (w, h) = frame.size;
    let depth = g.create_image("gbuffer.depth", ImageDesc::d2(DEPTH_FORMAT, w, h));
    let normal = g.create_image("gbuffer.normal", ImageDesc::d2(NORMAL_FORMAT, w, h));
    let base_color = g.create_image("gbuffer.base_color", ImageDesc::d2(BASE_COLOR_FORMAT, w, h));
    let mut pass = g.add_pass("gbuffer");
    let depth = pass.write(depth, Access::DepthAttachmentWrite);
    let normal = pass.write(normal, Access::ColorAttachmentWrite);
    let base_color = pass.write(base_color, Access::ColorAttachmentWrite);
    pass.read(frame.uniforms, Access::VertexUniformBuffer);
    pass.read(frame.positions, Access::VertexBuffer);
    pass.read(frame.attributes, Access::VertexBuffer);
    pass.read(frame.indices, Access::IndexBuffer);
    let uniforms = frame.uniforms;
    let arena = frame.arena;
    let material_sets = frame.material_sets;
    // Clusters outside the camera's frustum are not drawn.
    let visible: Vec<&'a Draw> = scene
        .draws
        .iter()
        .filter(|d| aabb_in_view(&frame.view_proj, d.bounds.min, d.bounds.max))
        .collect();
    let stats = GeometryStats {
        clusters: scene.draws.len(),
        draws: visible.len(),
        triangles: visible.iter().map(|d| u64::from(d.index_count / 3)).sum(),
    };
    pass.record(move |ctx| {
        let d = ctx.device;
        let cmd = ctx.cmd;
        let plain = pipelines.get(&pipeline_variants()[0])?;
        let textured = pipelines.get(&pipeline_variants()[1])?;
        let set = arena
            .borrow_mut()
            .allocate(plain.layout().set_layouts()[0])?;
        DescriptorWriter::new()
            .buffer(
                0,
                vk::DescriptorType::UNIFORM_BUFFER,
                ctx.buffer(uniforms)?,
                0,
                vk::WHOLE_SIZE,
            )
            .write(d, set);
        let clear_color = |c: [f32; 4]| vk::ClearValue {
            color: vk::ClearColorValue { float32: c },
        };
        let colors = [
            attachment(
                ctx.image_view(normal, None)?,
                vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL,
                clear_color([0.0; 4]),
            ),
            attachment(
                ctx.image_view(base_color, None)?,
                vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL,
                clear_color([0.0; 4]),
            ),
        ];
        let depth_attachment = attachment(
            ctx.image_view(depth, None)?,
            vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL,
            vk::ClearValue {
                depth_stencil: vk::ClearDepthStencilValue {
                    depth: 1.0,
                    stencil: 0,
                },
            },
        );
        let area = full_area(w, h);
        // SAFETY: `cmd` is the frame's command buffer, recording while the executor runs this
        // pass, and the executor's barriers put the three attachments, declared writes of this
        // pass, in the attachment layouts named; their views live until the frame finishes; the
        // rendering info borrows `colors` and `depth_attachment`, locals alive for the call, and
        // `area` is the attachments' full extent. No rendering is active yet in this command
        // buffer.
        unsafe {
            d.cmd_begin_rendering(
                cmd,
                &vk::RenderingInfo::default()
                    .render_area(area)
                    .layer_count(1)
                    .color_attachments(&colors)
                    .depth_attachment(&depth_attachment),
            );
            set_viewport(d, cmd, area);
        }
        scene.bind_geometry(d, cmd, true);
        // Pipeline, sets and colour change only where the material does (a
        // mesh's clusters are consecutive): one bind per run, not per draw.
        let mut bound: Option<usize> = None;
        for &draw in &visible {
            if bound != Some(draw.material) {
                let material = &scene.materials[draw.material];
                let pipeline = match material_sets.get(draw.material).copied().flatten() {
                    Some(texture_set) => {
                        textured.bind(d, cmd);
                        textured.bind_sets(d, cmd, &[set, texture_set]);
                        textured
                    }
                    None => {
                        plain.bind(d, cmd);
                        plain.bind_sets(d, cmd, &[set]);
                        plain
                    }
                };
                let color = material.base_color.to_array();
                pipeline.push_constants(d, cmd, bytemuck::bytes_of(&color));
                bound = Some(draw.material);
            }
            scene.draw(d, cmd, draw);
        }
        // SAFETY: the rendering begun above is still active in `cmd`, and nothing in between ended
        // it.
        unsafe { d.cmd_end_rendering(cmd) };
        Ok(())
    });
    GBuffer {
        depth,
        normal,
        base_color,
        stats,
    }
}

/// A cleared, stored attachment.
pub(crate) fn attachment(
    view: vk::ImageView,
    layout: vk::ImageLayout,
    clear: vk::ClearValue,
) -> vk::RenderingAttachmentInfo<'static> {
    vk::RenderingAttachmentInfo::default()
        .image_view(view)
        .image_layout(layout)
        .load_op(vk::AttachmentLoadOp::CLEAR)
        .store_op(vk::AttachmentStoreOp::STORE)
        .clear_value(clear)
}

/// Records one full-screen triangle into `target` (cleared to zero, `w`×`h`)
/// with `pipeline`, its descriptor `set` and `push` constants (may be empty):
/// the body of every full-screen pass.
pub(crate) fn draw_fullscreen(
    d: &penumbra_device::ash::Device,
    cmd: vk::CommandBuffer,
    target: vk::ImageView,
    (w, h): (u32, u32),
    pipeline: &penumbra_device::Pipeline,
    set: vk::DescriptorSet,
    push: &[u8],
) {
    let clear = vk::ClearValue {
        color: vk::ClearColorValue { float32: [0.0; 4] },
    };
    let colors = [attachment(
        target,
        vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL,
        clear,
    )];
    let area = full_area(w, h);
    // SAFETY: every caller passes the recording command buffer of the pass it records (the
    // executor's) and a view of a declared colour-attachment write in COLOR_ATTACHMENT_OPTIMAL,
    // sized `w`×`h`; `colors` outlives the call; no rendering is active in `cmd` (each pass begins
    // and ends its own).
    unsafe {
        d.cmd_begin_rendering(
            cmd,
            &vk::RenderingInfo::default()
                .render_area(area)
                .layer_count(1)
                .color_attachments(&colors),
        );
        set_viewport(d, cmd, area);
    }
    pipeline.bind(d, cmd);
    pipeline.bind_sets(d, cmd, &[set]);
    if !push.is_empty() {
        pipeline.push_constants(d, cmd, push);
    }
    // SAFETY: the rendering begun above is active, the pipeline (full-screen, no vertex input) and
    // its set are bound, so the draw of 3 vertices reads nothing else; then the rendering ends in
    // the same command buffer.
    unsafe {
        d.cmd_draw(cmd, 3, 1, 0, 0);
        d.cmd_end_rendering(cmd);
    }
}

/// The whole `w`×`h` target.
pub(crate) fn full_area(w: u32, h: u32) -> vk::Rect2D {
    vk::Rect2D {
        offset: vk::Offset2D::default(),
        extent: vk::Extent2D {
            width: w,
            height: h,
        },
    }
}

/// Sets the viewport and scissor to `area`.
///
/// # Safety
/// `cmd` must be recording.
pub(crate) unsafe fn set_viewport(
    d: &penumbra_device::ash::Device,
    cmd: vk::CommandBuffer,
    area: vk::Rect2D,
) {
    let viewport = vk::Viewport {
        x: area.offset.x as f32,
        y: area.offset.y as f32,
        width: area.extent.width as f32,
        height: area.extent.height as f32,
        min_depth: 0.0,
        max_depth: 1.0,
    };
    // SAFETY: the caller guarantees (this function's # Safety) that `cmd` is recording; `viewport`
    // and `area` are locals alive for the calls, and every pipeline here has one viewport and one
    // scissor as dynamic state.
    unsafe {
        d.cmd_set_viewport(cmd, 0, &[viewport]);
        d.cmd_set_scissor(cmd, 0, &[area]);
    }
}
