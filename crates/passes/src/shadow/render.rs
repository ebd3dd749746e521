//! Shadow depth passes: one graph pass per shadow view, each drawing the
//! casters that survive culling into its atlas tile (shaders/shadow_depth.glsl).
//! Each tile clears and draws only its own render area, so tiles never
//! disturb each other, and in a persistent atlas ([`super::cache`]) the
//! tiles not rendered this frame keep their contents.

use crate::frame_inputs::FrameInputs;
use crate::gbuffer::attachment;
use crate::gpu_scene::{GpuScene, POSITION_STRIDE};
use crate::pipelines::{PipelineSet, ShaderVariant};
use crate::PassesError;
use glam::Mat4;
use penumbra_device::ash::vk;
use penumbra_device::pipeline::GraphicsDesc;
use penumbra_device::{Gpu, PipelineLayout};
use penumbra_frame::{Access, Graph, Handle, Image, ImageDesc};
use std::sync::Arc;

/// Format of the shadow atlas.
pub const ATLAS_FORMAT: vk::Format = vk::Format::D32_SFLOAT;

/// One shadow view to render: its matrix, its tile's inner rectangle and
/// the scene draws that can cast into it.
#[derive(Debug, Clone)]
pub struct TileRender {
    /// Pass name, e.g. `shadow.sun.cascade0`.
    pub name: String,
    /// World to clip space of the shadow view.
    pub view_proj: Mat4,
    /// Inner rectangle of the tile in texels: x, y, width, height.
    pub rect: [u32; 4],
    /// Indices into [`GpuScene::draws`].
    pub draws: Vec<usize>,
    /// Hardware depth bias (constant factor, slope factor); zero for none.
    pub depth_bias: (f32, f32),
}

/// The depth-only shader variant.
pub fn variant() -> ShaderVariant {
    ShaderVariant::new("shadow_depth.glsl", &[])
}

/// The floor variant: the same depth-only draw with an empty fragment stage
/// (the benchmark's reference cost).
pub fn floor_variant() -> ShaderVariant {
    ShaderVariant::new("shadow_depth.glsl", &[("EMPTY_FRAGMENT", "1")])
}

/// The layout: the view-projection matrix as a push constant.
pub fn layout(gpu: &Gpu) -> Result<Arc<PipelineLayout>, PassesError> {
    Ok(Arc::new(PipelineLayout::new(
        gpu,
        "shadow_depth.layout",
        &[],
        64,
    )?))
}

/// Builds the depth-only pipeline: depth clamp (casters in front of the
/// near plane still occlude), dynamic depth bias, both faces drawn.
pub fn build_pipelines(
    set: &mut PipelineSet,
    layout: &Arc<PipelineLayout>,
) -> Result<(), PassesError> {
    set.add_depth_only(variant(), layout, |vs| depth_desc(vs, None))?;
    set.add_graphics(floor_variant(), layout, |vs, fs| depth_desc(vs, Some(fs)))
}

fn depth_desc<'a>(vs: &'a [u32], fs: Option<&'a [u32]>) -> GraphicsDesc<'a> {
    GraphicsDesc {
        vertex: vs,
        fragment: fs,
        vertex_bindings: vec![vk::VertexInputBindingDescription {
            binding: 0,
            stride: POSITION_STRIDE,
            input_rate: vk::VertexInputRate::VERTEX,
        }],
        vertex_attributes: vec![vk::VertexInputAttributeDescription {
            location: 0,
            binding: 0,
            format: vk::Format::R32G32B32_SFLOAT,
            offset: 0,
        }],
        color_formats: vec![],
        depth_format: Some(ATLAS_FORMAT),
        depth_test: true,
        depth_write: true,
        depth_compare: vk::CompareOp::LESS_OR_EQUAL,
        depth_clamp: true,
        depth_bias: true,
        cull_mode: vk::CullModeFlags::NONE,
        front_face: vk::FrontFace::COUNTER_CLOCKWISE,
    }
}

/// Where the tiles are drawn.
#[derive(Debug, Clone, Copy)]
pub enum AtlasTarget {
    /// A transient atlas of this side, created for the frame: the first
    /// tile discards its earlier contents.
    Transient(u32),
    /// A persistent atlas ([`super::cache`]): every tile keeps the texels
    /// outside its own rectangle, so tiles not rendered this frame stay.
    /// A `fresh` one (new, or its contents lost) is cleared whole first, so
    /// the texels between tiles hold a defined depth.
    Persistent {
        /// The imported atlas.
        atlas: Handle<Image>,
        /// Whether its contents are undefined.
        fresh: bool,
    },
}

/// Adds one pass per tile and returns the atlas. With `floors`, each tile
/// pass is followed by its floor: the same draws into the same tile of a
/// second, transient atlas with an empty fragment stage (benchmark only).
pub fn render_atlas<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    scene: &'a GpuScene,
    pipelines: &'a PipelineSet,
    target: AtlasTarget,
    tiles: Vec<TileRender>,
    floors: Option<u32>,
) -> Handle<Image> {
    let transient = |g: &mut Graph<'a>, name: &str, size: u32| {
        g.create_image(name, ImageDesc::d2(ATLAS_FORMAT, size, size))
    };
    let (mut atlas, discard) = match target {
        AtlasTarget::Transient(size) => (transient(g, "shadow.atlas", size), true),
        AtlasTarget::Persistent {
            atlas,
            fresh: false,
        } => (atlas, false),
        AtlasTarget::Persistent { atlas, fresh: true } => (clear_pass(g, atlas), false),
    };
    let mut floor_atlas = floors.map(|size| transient(g, "shadow.floor-atlas", size));
    for (i, tile) in tiles.into_iter().enumerate() {
        if let Some(floor) = floor_atlas.as_mut() {
            let name = format!("{}.floor", tile.name);
            *floor = tile_pass(
                g,
                name,
                *floor,
                i == 0,
                floor_variant(),
                frame,
                scene,
                pipelines,
                tile.clone(),
            );
        }
        atlas = tile_pass(
            g,
            tile.name.clone(),
            atlas,
            discard && i == 0,
            variant(),
            frame,
            scene,
            pipelines,
            tile,
        );
    }
    if let Some(floor) = floor_atlas {
        g.mark_output(floor);
    }
    atlas
}

/// The atlas as a depth attachment cleared to the far depth.
fn far_depth_attachment(
    view: vk::ImageView,
    layout: vk::ImageLayout,
) -> vk::RenderingAttachmentInfo<'static> {
    let far = vk::ClearDepthStencilValue {
        depth: 1.0,
        stencil: 0,
    };
    attachment(view, layout, vk::ClearValue { depth_stencil: far })
}

/// Clears the whole atlas to the far depth.
fn clear_pass(g: &mut Graph<'_>, atlas: Handle<Image>) -> Handle<Image> {
    let mut pass = g.add_pass("shadow.atlas.clear");
    let target = pass.write(atlas, Access::DepthAttachmentWrite);
    pass.record(move |ctx| {
        let extent = ctx.extent(target)?;
        let depth = far_depth_attachment(ctx.image_view(target, None)?, ctx.layout(target)?);
        let area = vk::Rect2D {
            offset: vk::Offset2D { x: 0, y: 0 },
            extent,
        };
        // SAFETY: `ctx.cmd` is the frame's command buffer, recording while the executor runs this
        // pass, and the executor's barriers put the atlas, this pass's declared write, in
        // `ctx.layout(target)`; the render area is the whole image; `depth` outlives the call; no
        // other rendering is active in the command buffer, and the rendering ends right away.
        unsafe {
            ctx.device.cmd_begin_rendering(
                ctx.cmd,
                &vk::RenderingInfo::default()
                    .render_area(area)
                    .layer_count(1)
                    .depth_attachment(&depth),
            );
            ctx.device.cmd_end_rendering(ctx.cmd);
        }
        Ok(())
    });
    target
}

/// One tile's depth pass: it clears and draws only its own render area.
/// With `discard` (the first tile of a transient atlas) the rest of the
/// atlas need not be kept; otherwise the other tiles' texels stay.
#[allow(clippy::too_many_arguments)]
fn tile_pass<'a>(
    g: &mut Graph<'a>,
    name: String,
    atlas: Handle<Image>,
    discard: bool,
    variant: ShaderVariant,
    frame: &FrameInputs<'a>,
    scene: &'a GpuScene,
    pipelines: &'a PipelineSet,
    tile: TileRender,
) -> Handle<Image> {
    let mut pass = g.add_pass(name);
    let access = if discard {
        Access::DepthAttachmentWrite
    } else {
        Access::DepthAttachmentReadWrite
    };
    let target = pass.write(atlas, access);
    pass.read(frame.positions, Access::VertexBuffer);
    pass.read(frame.indices, Access::IndexBuffer);
    pass.record(move |ctx| {
        let d = ctx.device;
        let cmd = ctx.cmd;
        let pipeline = pipelines.get(&variant)?;
        let [x, y, w, h] = tile.rect;
        let area = vk::Rect2D {
            offset: vk::Offset2D {
                x: x as i32,
                y: y as i32,
            },
            extent: vk::Extent2D {
                width: w,
                height: h,
            },
        };
        let depth = far_depth_attachment(ctx.image_view(target, None)?, ctx.layout(target)?);
        // SAFETY: `cmd` is the frame's command buffer, recording while the executor runs this
        // pass, and the executor's barriers put the atlas, a declared write of this pass, in
        // `ctx.layout(target)`; `area` is the tile's rectangle inside the atlas (the tile
        // allocator hands out rectangles within it); `depth` outlives the call; the pipeline has
        // depth bias as dynamic state, set here before any draw; no other rendering is active in
        // `cmd`.
        unsafe {
            d.cmd_begin_rendering(
                cmd,
                &vk::RenderingInfo::default()
                    .render_area(area)
                    .layer_count(1)
                    .depth_attachment(&depth),
            );
            crate::gbuffer::set_viewport(d, cmd, area);
            d.cmd_set_depth_bias(cmd, tile.depth_bias.0, 0.0, tile.depth_bias.1);
        }
        pipeline.bind(d, cmd);
        pipeline.push_constants(d, cmd, bytemuck::bytes_of(&tile.view_proj));
        scene.bind_geometry(d, cmd, false);
        for &index in &tile.draws {
            if let Some(draw) = scene.draws.get(index) {
                scene.draw(d, cmd, draw);
            }
        }
        // SAFETY: the rendering begun above is still active in `cmd`, and nothing in between ended
        // it.
        unsafe { d.cmd_end_rendering(cmd) };
        Ok(())
    });
    target
}
