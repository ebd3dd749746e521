//! Shadow depth passes: one graph pass per shadow view, each drawing the
//! casters that survive culling into its atlas tile (shaders/shadow_depth.glsl).
//! Each tile clears and draws only its own render area, so tiles never
//! disturb each other, and in a persistent atlas ([`super::cache`]) the
//! tiles not rendered this frame keep their contents.

use super::cache::Scroll;
use crate::cluster_cull::{DrawLists, ViewLists, CLASS_MASKED};
use crate::frame_inputs::FrameInputs;
use crate::gbuffer::attachment;
use crate::gpu_scene::{GpuScene, VertexInputs};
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
    /// Set by the cache when the persistent atlas holds this view shifted
    /// by whole texels: the shared part is copied and only the rest drawn.
    /// `None`: the tile is drawn whole.
    pub scroll: Option<Scroll>,
}

impl TileRender {
    /// The rectangles this frame draws: the whole tile, or a scroll's strips.
    pub fn areas(&self) -> Vec<[u32; 4]> {
        match &self.scroll {
            Some(scroll) => scroll.strips(self.rect),
            None => vec![self.rect],
        }
    }

    /// World to clip space of the texels of `area` (inside [`Self::rect`])
    /// alone: the view's matrix with the area's part of clip space
    /// stretched to the whole, so that frustum culling against it keeps
    /// only what can reach the area.
    pub fn area_view_proj(&self, area: [u32; 4]) -> Mat4 {
        let [x, y, w, h] = self.rect;
        let clip = |start: u32, length: u32, origin: u32, size: u32| {
            let lo = 2.0 * (start - origin) as f32 / size as f32 - 1.0;
            let hi = 2.0 * (start + length - origin) as f32 / size as f32 - 1.0;
            (2.0 / (hi - lo), -(hi + lo) / (hi - lo))
        };
        let (sx, tx) = clip(area[0], area[2], x, w);
        let (sy, ty) = clip(area[1], area[3], y, h);
        Mat4::from_cols(
            glam::Vec4::new(sx, 0.0, 0.0, 0.0),
            glam::Vec4::new(0.0, sy, 0.0, 0.0),
            glam::Vec4::Z,
            glam::Vec4::new(tx, ty, 0.0, 1.0),
        ) * self.view_proj
    }

    /// One culling frustum per area drawn this frame, in [`Self::areas`]
    /// order.
    pub fn cull_views(&self) -> Vec<Mat4> {
        self.areas()
            .into_iter()
            .map(|area| self.area_view_proj(area))
            .collect()
    }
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

/// The alpha-masked caster variant: a fragment stage that cuts out what
/// the G-buffer cuts out. `indirect`: materials from the device path's
/// table; otherwise pushed, with the texture (if `textured`) as set 0.
pub fn masked_variant(textured: bool, indirect: bool) -> ShaderVariant {
    let mut defines = vec![("ALPHA_MASK", "1")];
    if indirect {
        defines.push(("INDIRECT", "1"));
    } else if textured {
        defines.push(("HAS_TEXTURE", "1"));
    }
    ShaderVariant::new("shadow_depth.glsl", &defines)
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

/// The CPU path's layout for masked casters: set 0 the material's texture
/// (the G-buffer's texture sets bind here), and the view-projection,
/// factor and cutoff as push constants (`MaskedPush`).
pub fn masked_layout(gpu: &Gpu) -> Result<Arc<PipelineLayout>, PassesError> {
    let texture = [crate::pipelines::binding(
        0,
        vk::DescriptorType::COMBINED_IMAGE_SAMPLER,
        vk::ShaderStageFlags::FRAGMENT,
    )];
    Ok(Arc::new(PipelineLayout::new(
        gpu,
        "shadow_depth.masked.layout",
        &[&texture],
        std::mem::size_of::<MaskedPush>() as u32,
    )?))
}

/// The CPU path's push constants for masked casters.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct MaskedPush {
    view_proj: [f32; 16],
    base_color: [f32; 4],
    alpha_cutoff: f32,
    pad: [f32; 3],
}

/// Builds the depth-only pipeline: depth clamp (casters in front of the
/// near plane still occlude), dynamic depth bias, both faces drawn; and
/// the CPU path's masked casters.
pub fn build_pipelines(
    set: &mut PipelineSet,
    layout: &Arc<PipelineLayout>,
    masked: &Arc<PipelineLayout>,
) -> Result<(), PassesError> {
    set.add_depth_only(variant(), layout, |vs| depth_desc(vs, None, false))?;
    set.add_graphics(floor_variant(), layout, |vs, fs| {
        depth_desc(vs, Some(fs), false)
    })?;
    for textured in [false, true] {
        set.add_graphics(masked_variant(textured, false), masked, |vs, fs| {
            depth_desc(vs, Some(fs), true)
        })?;
    }
    Ok(())
}

/// Builds the device path's masked-caster pipeline with `layout`, the
/// G-buffer's device-path layout (its material table and textures).
pub fn build_indirect_pipelines(
    set: &mut PipelineSet,
    layout: &Arc<PipelineLayout>,
) -> Result<(), PassesError> {
    set.add_graphics(masked_variant(true, true), layout, |vs, fs| {
        depth_desc(vs, Some(fs), true)
    })
}

/// A depth pipeline's description; `masked` casters also read their uv
/// and vertex colour.
fn depth_desc<'a>(vs: &'a [u32], fs: Option<&'a [u32]>, masked: bool) -> GraphicsDesc<'a> {
    let inputs = if masked {
        VertexInputs::PositionsUvColor
    } else {
        VertexInputs::Positions
    };
    let (vertex_bindings, vertex_attributes) = inputs.describe();
    GraphicsDesc {
        vertex: vs,
        fragment: fs,
        vertex_bindings,
        vertex_attributes,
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
    Persistent {
        /// The imported atlas.
        atlas: Handle<Image>,
        /// Whether it is cleared whole first, so that the texels between
        /// tiles hold a defined depth (for a view of the whole atlas; the
        /// lookups read inside tiles only).
        clear: bool,
    },
}

/// The device-culled draws of the tiles: the frame's lists, and each
/// tile area's share of them, in tile order (a scrolling tile has one per
/// strip, see [`TileRender::cull_views`]).
#[derive(Clone)]
pub struct TileLists<'a> {
    /// The frame's draw lists.
    pub lists: DrawLists,
    /// One per area drawn, in tile and [`TileRender::areas`] order.
    pub views: Vec<ViewLists>,
    /// The material table masked casters read.
    pub materials: &'a crate::gbuffer::BindlessMaterials,
    /// The table's buffer, imported into the frame.
    pub records: Handle<penumbra_frame::Buffer>,
}

/// Adds one pass per tile and returns the atlas. With `floors`, each tile
/// pass is followed by its floor: the same draws into the same tile of a
/// second, transient atlas with an empty fragment stage (benchmark only).
/// With `device`, the tiles draw the device-culled lists (one indirect draw
/// per pipeline), else each of its `draws`.
#[allow(clippy::too_many_arguments)]
pub fn render_atlas<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    scene: &'a GpuScene,
    pipelines: &'a PipelineSet,
    target: AtlasTarget,
    tiles: Vec<TileRender>,
    floors: Option<u32>,
    device: Option<TileLists<'a>>,
) -> Handle<Image> {
    let transient = |g: &mut Graph<'a>, name: &str, size: u32| {
        g.create_image(name, ImageDesc::d2(ATLAS_FORMAT, size, size))
    };
    let (mut atlas, discard) = match target {
        AtlasTarget::Transient(size) => (transient(g, "shadow.atlas", size), true),
        AtlasTarget::Persistent {
            atlas,
            clear: false,
        } => (atlas, false),
        AtlasTarget::Persistent { atlas, clear: true } => (clear_pass(g, atlas), false),
    };
    atlas = scroll_passes(g, atlas, &tiles);
    let mut floor_atlas = floors.map(|size| transient(g, "shadow.floor-atlas", size));
    let mut next_view = 0;
    for (i, tile) in tiles.into_iter().enumerate() {
        // One share of the device lists per area drawn.
        let areas = tile.areas().len();
        let lists: Vec<Option<DeviceDraws<'a>>> = (next_view..next_view + areas)
            .map(|v| {
                let d = device.as_ref()?;
                d.views.get(v).map(|&view| DeviceDraws {
                    lists: d.lists,
                    view,
                    materials: d.materials,
                    records: d.records,
                })
            })
            .collect();
        next_view += areas;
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
                lists.clone(),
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
            lists,
        );
    }
    if let Some(floor) = floor_atlas {
        g.mark_output(floor);
    }
    atlas
}

/// The atlas as a depth attachment cleared to the far depth.
pub(crate) fn far_depth_attachment(
    view: vk::ImageView,
    layout: vk::ImageLayout,
) -> vk::RenderingAttachmentInfo<'static> {
    let far = vk::ClearDepthStencilValue {
        depth: 1.0,
        stencil: 0,
    };
    attachment(view, layout, vk::ClearValue { depth_stencil: far })
}

/// Begins depth-only rendering into `area` of `target` (a declared depth
/// attachment write of the recording pass), cleared to the far depth, with
/// the viewport on `viewport` (which holds `area`), the scissor on `area`
/// and the hardware bias (constant, slope) set: the start of every
/// depth-only pass (the tiles or their strips, the G-buffer's floor).
pub(crate) fn begin_depth_rendering(
    ctx: &penumbra_frame::PassContext<'_>,
    target: Handle<Image>,
    viewport: vk::Rect2D,
    area: vk::Rect2D,
    (constant, slope): (f32, f32),
) -> Result<(), PassesError> {
    let depth = far_depth_attachment(ctx.image_view(target, None)?, ctx.layout(target)?);
    // SAFETY: `ctx.cmd` is the frame's command buffer, recording while the executor runs the
    // calling pass, and the executor's barriers put `target`, a declared write of that pass, in
    // `ctx.layout(target)`; callers pass an `area` inside the image (a tile's rectangle handed
    // out by the allocator or a strip of it, or the whole image); `depth` outlives the call; the
    // viewport and scissor are set before any draw; every depth-only pipeline has depth bias as
    // dynamic state, set here before any draw; no other rendering is active in the command buffer.
    unsafe {
        ctx.device.cmd_begin_rendering(
            ctx.cmd,
            &vk::RenderingInfo::default()
                .render_area(area)
                .layer_count(1)
                .depth_attachment(&depth),
        );
        crate::gbuffer::set_viewport(ctx.device, ctx.cmd, viewport);
        ctx.device.cmd_set_scissor(ctx.cmd, 0, &[area]);
        ctx.device.cmd_set_depth_bias(ctx.cmd, constant, 0.0, slope);
    }
    Ok(())
}

/// Clears the whole atlas to the far depth.
fn clear_pass(g: &mut Graph<'_>, atlas: Handle<Image>) -> Handle<Image> {
    let mut pass = g.add_pass("shadow.atlas.clear");
    let target = pass.write(atlas, Access::TransferDst);
    pass.record(move |ctx| {
        let far = vk::ClearDepthStencilValue {
            depth: 1.0,
            stencil: 0,
        };
        let range = vk::ImageSubresourceRange {
            aspect_mask: vk::ImageAspectFlags::DEPTH,
            base_mip_level: 0,
            level_count: 1,
            base_array_layer: 0,
            layer_count: 1,
        };
        // A transfer clear, not a render pass's load op: lavapipe fills
        // memory for it instead of rasterizing the whole atlas.
        // SAFETY: `ctx.cmd` is the frame's command buffer, recording while the executor runs this
        // pass, and the executor's barriers put the atlas, this pass's declared transfer write,
        // in `ctx.layout(target)` (TRANSFER_DST_OPTIMAL); the range is the atlas's one mip and
        // layer, depth aspect (a D32 format); no rendering is active in the command buffer.
        unsafe {
            ctx.device.cmd_clear_depth_stencil_image(
                ctx.cmd,
                ctx.image(target)?,
                ctx.layout(target)?,
                &far,
                &[range],
            );
        }
        Ok(())
    });
    target
}

/// Moves the shared part of every scrolling tile to its new place: one pass
/// copies each part into a transient image of its own, a second copies it
/// back where the tile now wants it (a copy within one image may not
/// overlap itself). The strips the parts leave are drawn by the tiles' own
/// passes after. Image-to-image copies: lavapipe reads a depth image into a
/// buffer about ten times slower than it copies between images.
fn scroll_passes(g: &mut Graph<'_>, atlas: Handle<Image>, tiles: &[TileRender]) -> Handle<Image> {
    let copies: Vec<_> = tiles
        .iter()
        .filter_map(|t| t.scroll.map(|s| s.copy(t.rect)))
        .filter(|c| c.extent[0] > 0 && c.extent[1] > 0)
        .collect();
    if copies.is_empty() {
        return atlas;
    }
    let scratch: Vec<Handle<Image>> = copies
        .iter()
        .map(|c| {
            g.create_image(
                "shadow.atlas.scrolled",
                ImageDesc::d2(ATLAS_FORMAT, c.extent[0], c.extent[1]),
            )
        })
        .collect();
    let region = |c: &super::cache::TexelCopy, src: [u32; 2], dst: [u32; 2]| {
        let layers = vk::ImageSubresourceLayers {
            aspect_mask: vk::ImageAspectFlags::DEPTH,
            mip_level: 0,
            base_array_layer: 0,
            layer_count: 1,
        };
        let offset = |[x, y]: [u32; 2]| vk::Offset3D {
            x: x as i32,
            y: y as i32,
            z: 0,
        };
        vk::ImageCopy {
            src_subresource: layers,
            src_offset: offset(src),
            dst_subresource: layers,
            dst_offset: offset(dst),
            extent: vk::Extent3D {
                width: c.extent[0],
                height: c.extent[1],
                depth: 1,
            },
        }
    };
    let saves: Vec<_> = copies.iter().map(|c| region(c, c.src, [0, 0])).collect();
    let restores: Vec<_> = copies.iter().map(|c| region(c, [0, 0], c.dst)).collect();

    let mut pass = g.add_pass("shadow.atlas.scroll.save");
    pass.read(atlas, Access::TransferSrc);
    let saved: Vec<_> = scratch
        .iter()
        .map(|&s| pass.write(s, Access::TransferDst))
        .collect();
    let into = saved.clone();
    pass.record(move |ctx| {
        for (part, region) in into.iter().zip(&saves) {
            // SAFETY: `ctx.cmd` is recording this pass; the barriers put the atlas, read here as
            // a transfer source, in `ctx.layout(atlas)` and `part`, written here, in
            // `ctx.layout(part)`; the region lies inside the atlas (a held tile's rectangle) and
            // fills `part` (created at its extent); both are D32 depth; no rendering is active.
            unsafe {
                ctx.device.cmd_copy_image(
                    ctx.cmd,
                    ctx.image(atlas)?,
                    ctx.layout(atlas)?,
                    ctx.image(*part)?,
                    ctx.layout(*part)?,
                    std::slice::from_ref(region),
                );
            }
        }
        Ok(())
    });

    let mut pass = g.add_pass("shadow.atlas.scroll.restore");
    for &part in &saved {
        pass.read(part, Access::TransferSrc);
    }
    let target = pass.write(atlas, Access::TransferDst);
    pass.record(move |ctx| {
        for (part, region) in saved.iter().zip(&restores) {
            // SAFETY: as for the save, with `part` the source and the atlas, in
            // `ctx.layout(target)`, the destination; the region lies inside its tile's new
            // rectangle.
            unsafe {
                ctx.device.cmd_copy_image(
                    ctx.cmd,
                    ctx.image(*part)?,
                    ctx.layout(*part)?,
                    ctx.image(target)?,
                    ctx.layout(target)?,
                    std::slice::from_ref(region),
                );
            }
        }
        Ok(())
    });
    target
}

/// One tile's share of the device-culled draws.
#[derive(Clone)]
struct DeviceDraws<'a> {
    lists: DrawLists,
    view: ViewLists,
    materials: &'a crate::gbuffer::BindlessMaterials,
    records: Handle<penumbra_frame::Buffer>,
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
    lists: Vec<Option<DeviceDraws<'a>>>,
) -> Handle<Image> {
    let mut pass = g.add_pass(name);
    if let Some(device) = lists.iter().flatten().next() {
        device.lists.read_in(&mut pass);
        pass.read(device.records, Access::FragmentStorageRead);
        pass.read(frame.uniforms, Access::VertexUniformBuffer);
    }
    let frame_sets = FrameSets {
        arena: frame.arena,
        uniforms: frame.uniforms,
        material_sets: frame.material_sets,
    };
    let access = if discard {
        Access::DepthAttachmentWrite
    } else {
        Access::DepthAttachmentReadWrite
    };
    let target = pass.write(atlas, access);
    pass.read(frame.positions, Access::VertexBuffer);
    pass.read(frame.attributes, Access::VertexBuffer);
    pass.read(frame.indices, Access::IndexBuffer);
    pass.record(move |ctx| {
        for (area, lists) in tile.areas().into_iter().zip(&lists) {
            let (viewport, scissor) = (rect2d(tile.rect), rect2d(area));
            begin_depth_rendering(ctx, target, viewport, scissor, tile.depth_bias)?;
            let casters = Casters {
                tile: &tile,
                area,
                lists,
            };
            draw_casters(ctx, casters, &variant, scene, pipelines, frame_sets)?;
            // SAFETY: the rendering begun above is still active in `ctx.cmd`, and nothing in
            // between ended it.
            unsafe { ctx.device.cmd_end_rendering(ctx.cmd) };
        }
        Ok(())
    });
    target
}

/// The sets a tile's masked casters bind.
#[derive(Clone, Copy)]
struct FrameSets<'a> {
    arena: &'a std::cell::RefCell<penumbra_device::DescriptorArena>,
    uniforms: Handle<penumbra_frame::Buffer>,
    material_sets: &'a [Option<vk::DescriptorSet>],
}

/// `[x, y, width, height]` as a Vulkan rectangle.
fn rect2d([x, y, w, h]: [u32; 4]) -> vk::Rect2D {
    vk::Rect2D {
        offset: vk::Offset2D {
            x: x as i32,
            y: y as i32,
        },
        extent: vk::Extent2D {
            width: w,
            height: h,
        },
    }
}

/// The casters of one area of a tile.
struct Casters<'t, 'a> {
    tile: &'t TileRender,
    /// The area drawn, inside the tile's rectangle.
    area: [u32; 4],
    /// The area's device-culled lists; `None`: the tile's CPU-culled draws.
    lists: &'t Option<DeviceDraws<'a>>,
}

/// Draws the casters of an area of a tile in the rendering begun by the
/// caller: the device-culled lists, or the tile's draws that can reach the
/// area.
fn draw_casters(
    ctx: &penumbra_frame::PassContext<'_>,
    casters: Casters<'_, '_>,
    variant: &ShaderVariant,
    scene: &GpuScene,
    pipelines: &PipelineSet,
    sets: FrameSets<'_>,
) -> Result<(), PassesError> {
    let Casters { tile, area, lists } = casters;
    let FrameSets {
        arena,
        uniforms,
        material_sets,
    } = sets;
    // Only the real pass cuts masked casters out; the floor draws every
    // caster with its empty fragment stage.
    let cut_out = *variant == self::variant();
    let d = ctx.device;
    let cmd = ctx.cmd;
    let pipeline = pipelines.get(variant)?;
    pipeline.bind(d, cmd);
    pipeline.push_constants(d, cmd, bytemuck::bytes_of(&tile.view_proj));
    scene.bind_geometry(d, cmd, true);
    match &lists {
        // Shadow views keep two lists: opaque and masked casters.
        Some(device) => {
            device.lists.draw(ctx, &device.view, 0)?;
            if cut_out && device.view.lists[CLASS_MASKED].1 > 0 {
                let masked = pipelines.get(&masked_variant(true, true))?;
                let set = crate::gbuffer::frame_set(
                    ctx,
                    arena,
                    &device.materials.layout,
                    uniforms,
                    Some(device.records),
                    None,
                )?;
                masked.bind(d, cmd);
                masked.bind_sets(d, cmd, &[set, device.materials.textures]);
                masked.push_constants(d, cmd, bytemuck::bytes_of(&tile.view_proj));
            }
            device.lists.draw(ctx, &device.view, CLASS_MASKED)?;
        }
        None => {
            let is_masked = |draw: &crate::gpu_scene::Draw| {
                cut_out && scene.materials[draw.material].alpha_cutoff.is_some()
            };
            // A strip of a scrolled tile keeps the draws that reach it.
            let strip = (area != tile.rect).then(|| tile.area_view_proj(area));
            let draws: Vec<&crate::gpu_scene::Draw> = tile
                .draws
                .iter()
                .filter_map(|&index| scene.draws.get(index))
                .filter(|d| {
                    strip.is_none_or(|m| super::views::aabb_in_view(&m, d.bounds.min, d.bounds.max))
                })
                .collect();
            for draw in draws.iter().filter(|d| !is_masked(d)) {
                scene.draw(d, cmd, draw);
            }
            // Then the masked casters, binding each material's
            // pipeline, texture and constants where it changes.
            let mut bound = None;
            for draw in draws.iter().filter(|d| is_masked(d)) {
                if bound != Some(draw.material) {
                    let material = &scene.materials[draw.material];
                    let texture = material_sets.get(draw.material).copied().flatten();
                    let masked = pipelines.get(&masked_variant(texture.is_some(), false))?;
                    masked.bind(d, cmd);
                    if let Some(texture) = texture {
                        masked.bind_sets(d, cmd, &[texture]);
                    }
                    let push = MaskedPush {
                        view_proj: tile.view_proj.to_cols_array(),
                        base_color: material.base_color.to_array(),
                        alpha_cutoff: material.alpha_cutoff.unwrap_or(0.0),
                        pad: [0.0; 3],
                    };
                    masked.push_constants(d, cmd, bytemuck::bytes_of(&push));
                    bound = Some(draw.material);
                }
                scene.draw(d, cmd, draw);
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{Vec3, Vec4};

    /// The area's matrix maps the area's texels onto the whole of clip
    /// space, and leaves depth alone: what lies outside the area is outside
    /// its frustum.
    #[test]
    fn an_area_frustum_covers_exactly_its_texels() {
        let tile = TileRender {
            name: "t".into(),
            view_proj: Mat4::from_scale(Vec3::new(0.1, 0.1, 0.01)),
            rect: [100, 200, 64, 32],
            draws: vec![],
            depth_bias: (0.0, 0.0),
            scroll: None,
        };
        assert_eq!(tile.area_view_proj(tile.rect), tile.view_proj);
        // Texels x 100..103 and y 230..232 of the tile.
        let area = [100, 230, 3, 2];
        let m = tile.area_view_proj(area);
        // The tile's clip x of texel edge 100 + k is 2k/64 - 1 (and y likewise).
        let texel_edge = |tx: u32, ty: u32| {
            let cx = 2.0 * (tx - 100) as f32 / 64.0 - 1.0;
            let cy = 2.0 * (ty - 200) as f32 / 32.0 - 1.0;
            // The world point the tile's matrix takes there (depth 0.5).
            tile.view_proj.inverse() * Vec4::new(cx, cy, 0.5, 1.0)
        };
        let lo = m * texel_edge(100, 230);
        let hi = m * texel_edge(103, 232);
        for (got, want) in [
            (lo, Vec4::new(-1.0, -1.0, 0.5, 1.0)),
            (hi, Vec4::new(1.0, 1.0, 0.5, 1.0)),
        ] {
            assert!((got - want).abs().max_element() < 1e-5, "{got} != {want}");
        }
    }
}
