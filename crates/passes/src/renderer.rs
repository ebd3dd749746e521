//! The Renderer facade: turns (scene, camera, settings) into a frame graph
//! each frame and runs it; captures read the display image back.

use crate::ao::environment::f32_to_f16;
use crate::ao::{self, Environment};
use crate::capture::{capture_bytes, copy_to_host, decode, Capture, CaptureTarget, FrameCapture};
pub use crate::frame_inputs::{FrameInputs, Samplers};
use crate::gbuffer::{self, gbuffer, GBuffer, GeometryStats};
use crate::gpu_scene::GpuScene;
use crate::lighting::{self, lighting, LightingInputs};
use crate::pipelines::{PipelineSet, ShaderVariant};
use crate::scene::{Camera, Light, LightKind, Scene};
use crate::settings::RenderSettings;
use crate::shadow::{self, ShadowFrame, ShadowPlanner, ShadowStats};
use crate::tonemap::{self, tonemap};
use crate::PassesError;
use glam::{Mat4, Vec4};
use penumbra_device::ash::vk;
use penumbra_device::{
    Buffer, DescriptorArena, DescriptorWriter, Gpu, Memory, PipelineLayout, Sampler,
};
use penumbra_frame::execute::{Executor, ExecutorOptions, Submission, SubmitSync};
use penumbra_frame::{
    Access, BufferDesc, Graph, Handle, Image, ImageDesc, ImportedBuffer, ResourceState,
};
use std::cell::RefCell;
use std::sync::Arc;

/// `FrameData` of shaders/common/frame.glsl (std140).
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct FrameData {
    view: Mat4,
    proj: Mat4,
    view_proj: Mat4,
    inv_view_proj: Mat4,
    camera_position: Vec4,
    viewport: Vec4,
    ambient: Vec4,
    background: Vec4,
    counts: [u32; 4],
    prev_view: Mat4,
    prev_proj: Mat4,
}

/// `GpuLight` of shaders/common/lights.glsl.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct GpuLight {
    position_range: Vec4,
    direction_kind: Vec4,
    color_intensity: Vec4,
    cone: Vec4,
}

/// The sun used for scenes that bring no light of their own, so that
/// sample models are readable: from above, behind the viewer's left.
fn default_light() -> Light {
    Light {
        name: "default sun".into(),
        kind: LightKind::Directional {
            direction: glam::Vec3::new(0.4, -1.0, -0.6).normalize(),
        },
        color: glam::Vec3::ONE,
        intensity: 3.0,
        source_radius: 0.0,
    }
}

/// The scene's lights, or a default sun (`default_light`) when it has none.
pub fn effective_lights(scene: &Scene) -> Vec<Light> {
    if scene.lights.is_empty() {
        tracing::info!("scene `{}` has no lights: using a default sun", scene.name);
        vec![default_light()]
    } else {
        scene.lights.clone()
    }
}

fn gpu_lights(lights: &[Light]) -> Vec<GpuLight> {
    lights
        .iter()
        .map(|l| {
            let (position, range, direction, kind, cone) = match l.kind {
                LightKind::Directional { direction } => {
                    (glam::Vec3::ZERO, 0.0, direction, 0.0, Vec4::ZERO)
                }
                LightKind::Spot {
                    position,
                    direction,
                    range,
                    inner_cone,
                    outer_cone,
                } => {
                    let (cos_outer, cos_inner) = (outer_cone.cos(), inner_cone.cos());
                    let scale = 1.0 / (cos_inner - cos_outer).max(1e-4);
                    (
                        position,
                        range.unwrap_or(0.0),
                        direction,
                        1.0,
                        Vec4::new(cos_outer, scale, 0.0, 0.0),
                    )
                }
                LightKind::Point { position, range } => (
                    position,
                    range.unwrap_or(0.0),
                    glam::Vec3::NEG_Y,
                    2.0,
                    Vec4::ZERO,
                ),
            };
            GpuLight {
                position_range: position.extend(range),
                direction_kind: direction.extend(kind),
                color_intensity: l.color.extend(l.intensity),
                cone: Vec4::new(cone.x, cone.y, l.source_radius, 0.0),
            }
        })
        .collect()
}

/// Where moved meshes' data goes: copies from the staging buffer into the
/// position and attribute buffers.
#[derive(Debug, Clone, Default)]
struct GeometryCopies {
    positions: Vec<vk::BufferCopy>,
    attributes: Vec<vk::BufferCopy>,
}

/// Writes the moved meshes' vertex data into `slot`'s staging buffer;
/// the copies that take it into the scene buffers, `None` when nothing moved.
fn stage_moved_meshes(
    gpu: &Gpu,
    slot: &mut SlotResources,
    slot_index: usize,
    moved: Vec<(usize, crate::gpu_scene::MeshUpload)>,
) -> Result<Option<GeometryCopies>, PassesError> {
    if moved.is_empty() {
        return Ok(None);
    }
    let mut bytes = Vec::new();
    let mut copies = GeometryCopies::default();
    for (_, upload) in &moved {
        for (data, dst_offset, list) in [
            (
                &upload.positions,
                upload.position_offset,
                &mut copies.positions,
            ),
            (
                &upload.attributes,
                upload.attribute_offset,
                &mut copies.attributes,
            ),
        ] {
            list.push(vk::BufferCopy {
                src_offset: bytes.len() as u64,
                dst_offset,
                size: data.len() as u64,
            });
            bytes.extend_from_slice(data);
        }
    }
    upload_host(
        gpu,
        &mut slot.geometry_staging,
        &format!("scene.staging (slot {slot_index})"),
        &bytes,
        vk::BufferUsageFlags::TRANSFER_SRC,
    )?;
    Ok(Some(copies))
}

/// The pass that copies moved meshes' vertices into the scene buffers
/// before this frame's passes read them; returns their new versions.
fn copy_moved_meshes<'a>(
    g: &mut Graph<'a>,
    staging: Handle<penumbra_frame::Buffer>,
    positions: Handle<penumbra_frame::Buffer>,
    attributes: Handle<penumbra_frame::Buffer>,
    copies: GeometryCopies,
) -> (
    Handle<penumbra_frame::Buffer>,
    Handle<penumbra_frame::Buffer>,
) {
    let mut pass = g.add_pass("scene.update");
    pass.read(staging, Access::TransferSrc);
    let positions = pass.write(positions, Access::TransferDst);
    let attributes = pass.write(attributes, Access::TransferDst);
    pass.record(move |ctx| {
        let src = ctx.buffer(staging)?;
        for (dst, regions) in [
            (ctx.buffer(positions)?, &copies.positions),
            (ctx.buffer(attributes)?, &copies.attributes),
        ] {
            // SAFETY: `ctx.cmd` is the frame's command buffer, recording while the executor runs
            // this pass after its barriers; the staging buffer (TRANSFER_SRC) holds every source
            // range (`stage_moved_meshes` wrote them) and each destination range is the moved
            // mesh's vertices inside the scene buffer (TRANSFER_DST, `GpuScene::move_mesh`).
            unsafe { ctx.device.cmd_copy_buffer(ctx.cmd, src, dst, regions) };
        }
        Ok(())
    });
    (positions, attributes)
}

/// This frame's top level of `rays` in `g` ([`crate::ray_scene::RayScene::top_level_pass`])
/// and what the passes that trace bind with it, where the frame traces.
fn frame_ray_bindings<'a>(
    g: &mut Graph<'a>,
    rays: (
        &'a Option<crate::ray_scene::RayScene>,
        &'a Option<crate::ray_scene::RayMaterials>,
    ),
    slot: usize,
    frame: &FrameInputs<'a>,
    traces: bool,
) -> Option<crate::ray_scene::RayBindings> {
    let (Some(scene), Some(materials)) = rays else {
        return None;
    };
    if !traces {
        return None;
    }
    let (top, structure) = scene.top_level_pass(g, slot)?;
    Some(crate::ray_scene::RayBindings {
        top,
        structure,
        meshes: materials.meshes.raw(),
        materials: materials.materials.raw(),
        textures: materials.textures,
        indices: frame.indices,
        attributes: frame.attributes,
        offset: materials.offset,
    })
}

/// A buffer the host wrote for this frame, imported into its graph.
fn import_host_written<'a>(
    g: &mut Graph<'a>,
    name: &str,
    buffer: &Buffer,
) -> Handle<penumbra_frame::Buffer> {
    g.import_buffer(
        name,
        BufferDesc::new(buffer.size()),
        ImportedBuffer {
            raw: buffer.raw(),
            initial: ResourceState::Access(Access::HostWrite),
            final_state: None,
        },
    )
}

/// What a frame's inputs are imported from.
struct FrameSources<'a> {
    slot: &'a SlotResources,
    scene: &'a GpuScene,
    /// The moved meshes' vertex copies from the slot's staging buffer.
    geometry_copies: Option<GeometryCopies>,
    light_count: u32,
    material_sets: &'a [Option<vk::DescriptorSet>],
    samplers: &'a crate::frame_inputs::Samplers,
}

/// The first phase of a frame: its uniforms, lights and the scene's
/// buffers imported into `g`, with the moved meshes' vertices copied into
/// the scene buffers before any pass reads them.
fn import_frame_inputs<'a>(
    g: &mut Graph<'a>,
    sources: FrameSources<'a>,
    size: (u32, u32),
    view_proj: Mat4,
) -> FrameInputs<'a> {
    let FrameSources {
        slot,
        scene,
        geometry_copies,
        light_count,
        material_sets,
        samplers,
    } = sources;
    let scene_buffer = |g: &mut Graph<'a>, name: &str, buffer: &Buffer, access: Access| {
        g.import_buffer(
            name,
            BufferDesc::new(buffer.size()),
            ImportedBuffer {
                raw: buffer.raw(),
                initial: ResourceState::Access(access),
                final_state: None,
            },
        )
    };
    let uniforms = import_host_written(g, "frame.uniforms", &slot.uniforms);
    let lights = import_host_written(g, "frame.lights", &slot.lights);
    let positions = scene_buffer(g, "scene.positions", &scene.positions, Access::VertexBuffer);
    let attributes = scene_buffer(
        g,
        "scene.attributes",
        &scene.attributes,
        Access::VertexBuffer,
    );
    let (positions, attributes) = match (geometry_copies, &slot.geometry_staging) {
        (Some(copies), Some(staging)) => {
            let staging = import_host_written(g, "scene.staging", staging);
            copy_moved_meshes(g, staging, positions, attributes, copies)
        }
        _ => (positions, attributes),
    };
    FrameInputs {
        size,
        uniforms,
        lights,
        light_count,
        positions,
        attributes,
        indices: scene_buffer(g, "scene.indices", &scene.indices, Access::IndexBuffer),
        arena: &slot.arena,
        material_sets,
        samplers,
        view_proj,
    }
}

/// The visible depth range of the G-buffer reduced into the slot's
/// readback, which the host reads when the frame has finished (it fits the
/// next frames' cascades).
fn reduce_visible_depth<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    gbuf: &GBuffer,
    slot: &SlotResources,
    pipelines: &'a PipelineSet,
) {
    let result = g.import_buffer(
        "shadow.depth_range",
        BufferDesc::new(slot.depth_range.size()),
        ImportedBuffer {
            raw: slot.depth_range.raw(),
            initial: ResourceState::Access(Access::HostWrite),
            final_state: Some(ResourceState::Access(Access::HostRead)),
        },
    );
    shadow::depth_range::reduce(g, frame, gbuf, result, pipelines);
}

/// The last phase of a frame before its captures: lighting (where the
/// resolve did not shade the pixels itself), its floor for the benchmark,
/// the tonemap or the debug view in its place, and the copy into an
/// external target. Returns the display image.
#[allow(clippy::too_many_arguments)]
fn display_passes<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    gbuf: &GBuffer,
    inputs: LightingInputs,
    settings: &RenderSettings,
    debug: Option<(crate::DebugView, crate::debug_view::DebugInputs)>,
    target: Option<&crate::target::ExternalTarget>,
    pipelines: &'a PipelineSet,
) -> Result<Handle<Image>, PassesError> {
    let hdr = lighting(g, frame, gbuf, inputs, pipelines);
    if settings.measure_floors {
        lighting::lighting_floor(g, frame, gbuf, pipelines);
    }
    let mut output = tonemap(g, frame, hdr, settings.exposure, pipelines);
    if let Some((view, debug_inputs)) = debug {
        // The debug view replaces the display image (the tonemap is culled).
        output = crate::debug_view::debug_view(g, frame, gbuf, view, &debug_inputs, pipelines)?;
    }
    if let Some(t) = target {
        crate::target::write_target(g, frame, output, t, pipelines);
    }
    Ok(output)
}

/// What the geometry phase of a frame reads from the renderer.
struct GeometryPhase<'a, 'h> {
    scene: &'a GpuScene,
    pipelines: &'a PipelineSet,
    bindless: Option<&'a gbuffer::BindlessMaterials>,
    slot: &'a SlotResources,
    /// The device culling of this frame; `None` when the CPU culls.
    plan: Option<&'a crate::cluster_cull::CullPlan>,
    history: &'h mut crate::cluster_cull::OcclusionHistory,
    measure_floors: bool,
    /// The moved-mesh list, when the frame writes motion vectors.
    moved: Option<Handle<penumbra_frame::Buffer>>,
}

/// The geometry phase of a frame: culling on the device where planned
/// (with occlusion culling, in two phases around the depth pyramid), the
/// G-buffer, and its floor for the benchmark. Returns the G-buffer and the
/// shadow tiles' device-culled draws.
fn geometry_passes<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    phase: GeometryPhase<'a, '_>,
) -> (GBuffer, Option<shadow::render::TileLists<'a>>) {
    let culling = phase.plan.and_then(|_| {
        phase.slot.culling.cull(
            g,
            &phase.slot.arena,
            phase.pipelines,
            phase.history,
            frame.size,
        )
    });
    let (Some(plan), Some(mut culling), Some(materials)) = (phase.plan, culling, phase.bindless)
    else {
        let gbuf = gbuffer(
            g,
            frame,
            phase.scene,
            phase.pipelines,
            gbuffer::GeometryPath::Cpu,
            None,
            phase.moved,
        );
        if phase.measure_floors {
            gbuffer::gbuffer_floor(
                g,
                frame,
                phase.scene,
                phase.pipelines,
                gbuffer::GeometryPath::Cpu,
            );
        }
        return (gbuf, None);
    };
    let records = g.import_buffer(
        "gbuffer.materials",
        BufferDesc::new(materials.records.size()),
        ImportedBuffer {
            raw: materials.records.raw(),
            initial: ResourceState::Access(Access::FragmentStorageRead),
            final_state: None,
        },
    );
    let path = |lists, view| gbuffer::GeometryPath::Device {
        lists,
        view,
        materials,
        records,
    };
    let first = path(culling.lists, plan.camera);
    let mut gbuf = gbuffer(
        g,
        frame,
        phase.scene,
        phase.pipelines,
        first,
        None,
        phase.moved,
    );
    if let (Some(second), true) = (plan.occlusion, culling.occlusion()) {
        let pyramid = crate::depth_pyramid::build(g, frame, gbuf.depth, phase.pipelines);
        let lists = culling.cull_occluded(g, pyramid, phase.pipelines);
        let more = gbuffer(
            g,
            frame,
            phase.scene,
            phase.pipelines,
            path(lists, second),
            Some(&gbuf),
            phase.moved,
        );
        gbuf = GBuffer {
            stats: GeometryStats {
                draw_calls: gbuf.stats.draw_calls + more.stats.draw_calls,
                ..gbuf.stats
            },
            ..more
        };
    }
    if phase.measure_floors {
        let all = path(culling.lists, plan.camera);
        gbuffer::gbuffer_floor(g, frame, phase.scene, phase.pipelines, all);
    }
    let tiles = shadow::render::TileLists {
        lists: culling.lists,
        views: plan.tiles.clone(),
        materials,
        records,
    };
    (gbuf, Some(tiles))
}

/// What the shadow phase of a frame reads from the renderer.
struct ShadowPhase<'a> {
    scene: &'a GpuScene,
    pipelines: &'a PipelineSet,
    poisson: &'a Buffer,
    slot: &'a SlotResources,
    subgroups: shadow::resolve::Subgroups,
    light_count: u32,
    /// The tiles' device-culled draws, when the device culls.
    tile_lists: Option<shadow::render::TileLists<'a>>,
    /// The kept moment atlas of a filterable map (`None`: a transient one,
    /// every tile's moments made this frame).
    moment_atlas: Option<Handle<Image>>,
    /// The shadow history, when the mask accumulates over frames.
    history: Option<shadow::temporal::TemporalFrame>,
    /// What traced rays read, when they are traced.
    rays: Option<crate::ray_scene::RayBindings>,
}

/// What [`Renderer::plan_frame`] decided and prepared for a frame.
struct FramePlan {
    /// The frame slot it records into.
    slot: usize,
    /// The moved meshes' vertex copies, staged in the slot.
    geometry_copies: Option<GeometryCopies>,
    /// Whether the frame reduces its visible depth range for the shadows.
    reduce_depth: bool,
    /// The camera's view-projection.
    view_proj: Mat4,
    /// The frame's shadow tiles and views, when it has shadows.
    shadows: Option<ShadowFrame>,
    /// Whether tiles are cached in the kept atlas.
    cache_tiles: bool,
    /// The device culling, when the device culls.
    culling: Option<crate::cluster_cull::CullPlan>,
}

/// What a frame's ambient-light passes read from the renderer.
struct AmbientPhase<'a, 's> {
    environment: &'a Environment,
    settings: &'s ao::AoSettings,
    pipelines: &'a PipelineSet,
    /// Whether the benchmark's AO floor runs too.
    floor: bool,
    history: Option<ao::temporal::TemporalFrame>,
    rays: Option<crate::ray_scene::RayBindings>,
}

impl<'a> AmbientPhase<'a, '_> {
    /// Adds the ambient-light passes ([`ao::ambient`]), filling the
    /// ambient part of `inputs`.
    fn record(
        self,
        g: &mut Graph<'a>,
        frame: &FrameInputs<'a>,
        gbuf: &GBuffer,
        inputs: &mut LightingInputs,
    ) {
        ao::ambient(
            g,
            frame,
            gbuf,
            self.environment,
            self.settings,
            inputs,
            self.pipelines,
            self.floor,
            self.history,
            self.rays,
        );
    }
}

/// What a frame's shadows keep from one frame to the next.
struct ShadowStores<'h> {
    atlas: &'h mut shadow::cache::PersistentAtlas,
    moments: &'h mut shadow::moments::MomentAtlas,
    history: &'h mut shadow::temporal::ShadowHistory,
}

/// The kept images a frame's shadows use, imported into its graph.
struct ShadowImports {
    /// The atlas the tiles draw into (`None`: none could be imported).
    atlas: Option<shadow::render::AtlasTarget>,
    /// The kept moment atlas of a filterable map (`None`: a transient one).
    moments: Option<Handle<Image>>,
    /// The shadow history, when the mask accumulates over frames.
    history: Option<shadow::temporal::TemporalFrame>,
}

impl ShadowStores<'_> {
    /// Imports what `shadows` uses of the stores into `g` (the kept atlas
    /// where tiles are cached, else a transient one), and records the
    /// frame's tile counts.
    fn import(
        self,
        g: &mut Graph<'_>,
        shadows: &ShadowFrame,
        settings: &RenderSettings,
        cache_tiles: bool,
    ) -> ShadowImports {
        g.counter("shadow.tiles_rendered", shadows.stats.tiles_rendered as f64);
        g.counter("shadow.tiles_reused", shadows.stats.tiles_reused as f64);
        g.counter("shadow.tiles_scrolled", shadows.stats.tiles_scrolled as f64);
        let history = settings
            .shadows
            .accumulates()
            .then(|| self.history.import(g))
            .flatten();
        let atlas = if cache_tiles {
            self.atlas.import(g)
        } else {
            Some(shadow::render::AtlasTarget::Transient(shadows.atlas_size))
        };
        let moments = (cache_tiles && settings.shadows.filter.moments().is_some())
            .then(|| self.moments.import(g))
            .flatten();
        ShadowImports {
            atlas,
            moments,
            history,
        }
    }
}

/// A frame's index in each history (0 where it does not accumulate).
#[derive(Debug, Clone, Copy)]
struct TemporalFrames {
    ao: u32,
    shadows: u32,
}

/// The shadow phase of a frame: the tiles that need drawing into `atlas`,
/// then the resolve writing `output` into `inputs` (the mask or the summed
/// direct light). Returns what the debug views read and the resolve
/// variant bound; `None` when the slot has no shadow buffers.
#[allow(clippy::too_many_arguments)]
fn shadow_passes<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    gbuf: &GBuffer,
    phase: ShadowPhase<'a>,
    shadows: ShadowFrame,
    atlas: shadow::render::AtlasTarget,
    settings: &RenderSettings,
    output: shadow::resolve::ResolveOutput,
    inputs: &mut LightingInputs,
) -> Option<(crate::debug_view::ShadowDebugInputs, ShaderVariant)> {
    let (views, lights) = (
        phase.slot.shadow_views.as_ref()?,
        phase.slot.shadow_lights.as_ref()?,
    );
    let import = |g: &mut Graph<'a>, name: &str, b: &Buffer, initial: Access| {
        g.import_buffer(
            name,
            BufferDesc::new(b.size()),
            ImportedBuffer {
                raw: b.raw(),
                initial: ResourceState::Access(initial),
                final_state: None,
            },
        )
    };
    let views = import(g, "shadow.views", views, Access::HostWrite);
    let lights = import(g, "shadow.lights", lights, Access::HostWrite);
    let counters = import(
        g,
        "shadow.counters",
        &phase.slot.shadow_counters,
        Access::HostWrite,
    );
    let poisson = import(
        g,
        "shadow.poisson",
        phase.poisson,
        Access::ComputeStorageRead,
    );
    let floors = settings.measure_floors.then_some(shadows.atlas_size);
    // Traced rays read no map: the resolve's atlas bindings get the
    // G-buffer depth, which it reads anyway.
    let atlas = if settings.shadows.filter.map_free() {
        gbuf.depth
    } else {
        shadow::render::render_atlas(
            g,
            frame,
            phase.scene,
            phase.pipelines,
            atlas,
            shadows.tiles,
            floors,
            phase.tile_lists,
        )
    };
    let moments = shadow::moments::MomentKey::of(&settings.shadows).map(|key| {
        let size = shadows.atlas_size;
        let kept = phase.moment_atlas.is_some();
        let target = phase.moment_atlas.unwrap_or_else(|| {
            g.create_image("shadow.moments", ImageDesc::d2(key.format(), size, size))
        });
        let targets = shadow::moments::MomentTargets {
            depth_atlas: atlas,
            moment_atlas: target,
            kept,
        };
        let moments = shadow::moments::moment_passes(
            g,
            frame,
            phase.pipelines,
            targets,
            &shadows.moment_tiles,
            key,
        );
        (moments, settings.shadows.moments)
    });
    let resolve_inputs = shadow::resolve::ResolveInputs {
        atlas,
        atlas_size: shadows.atlas_size,
        views,
        lights,
        poisson,
        counters,
        light_count: phase.light_count,
        filter: settings.shadows.filter,
        filter_radius: settings.shadows.filter_radius,
        bias: settings.shadows.bias.mode,
        subgroups: phase.subgroups,
        light_lists: inputs.light_lists,
        contact: settings.shadows.contact,
        moments,
        rays: phase.rays,
        traced_output: settings.records_traced_lookups(),
    };
    let variant = shadow::resolve::variant(resolve_inputs.key(), output);
    let mut traced_lookups = None;
    match output {
        shadow::resolve::ResolveOutput::Mask => {
            let (mask, traced) = shadow::resolve::resolve(
                g,
                frame,
                gbuf,
                resolve_inputs,
                phase.pipelines,
                settings.measure_floors,
            );
            traced_lookups = traced;
            inputs.shadow_mask = Some(match phase.history {
                Some(history) => shadow::temporal::accumulate(
                    g,
                    frame,
                    gbuf,
                    mask,
                    phase.light_count.div_ceil(4).max(1),
                    history,
                    phase.pipelines,
                ),
                None => mask,
            });
        }
        shadow::resolve::ResolveOutput::Direct => {
            inputs.direct_light = Some(shadow::resolve::resolve_direct(
                g,
                frame,
                gbuf,
                resolve_inputs,
                phase.pipelines,
            ));
        }
        shadow::resolve::ResolveOutput::Radiance { .. } => {
            match shadow::resolve::resolve_radiance(
                g,
                frame,
                gbuf,
                resolve_inputs,
                inputs,
                phase.pipelines,
            ) {
                Ok(radiance) => inputs.radiance = Some(radiance),
                // An ambient term it cannot shade: the lighting pass does.
                Err(_) => {
                    inputs.direct_light = Some(shadow::resolve::resolve_direct(
                        g,
                        frame,
                        gbuf,
                        resolve_inputs,
                        phase.pipelines,
                    ))
                }
            }
        }
    }
    let debug = crate::debug_view::ShadowDebugInputs {
        atlas,
        views,
        lights,
        view_count: shadows.views.len() as u32,
        traced: traced_lookups,
    };
    Some((debug, variant))
}

/// Imports caller-supplied visibility in place of what the passes computed
/// (the ground truth, for measuring the lighting alone).
fn apply_visibility_override(
    g: &mut Graph<'_>,
    o: &VisibilityOverride,
    inputs: &mut LightingInputs,
) {
    let import = |g: &mut Graph<'_>, name: &str, image: &penumbra_device::Image| {
        let info = image.info();
        let desc =
            penumbra_frame::ImageDesc::d2(info.format, info.extent.width, info.extent.height)
                .with_layers(info.array_layers);
        g.import_image(
            name,
            desc,
            penumbra_frame::ImportedImage {
                raw: image.raw(),
                initial: ResourceState::Access(Access::FragmentShaderSampled),
                final_state: None,
            },
        )
    };
    if let Some(mask) = &o.shadow_mask {
        inputs.shadow_mask = Some(import(g, "override.shadow_mask", mask));
    }
    if let Some(ambient) = &o.ambient {
        inputs.ambient_visibility = Some(import(g, "override.ambient", ambient));
    }
}

/// The images of a frame that captures can copy.
struct CaptureSources {
    display: Handle<penumbra_frame::Image>,
    depth: Handle<penumbra_frame::Image>,
    normal: Handle<penumbra_frame::Image>,
    shadow_mask: Option<Handle<penumbra_frame::Image>>,
    ambient_visibility: Option<Handle<penumbra_frame::Image>>,
    ssdo_irradiance: Option<Handle<penumbra_frame::Image>>,
    motion: Option<Handle<penumbra_frame::Image>>,
}

/// Adds a copy into `slot`'s readback buffer per requested capture the
/// frame has; returns the captures taken.
fn add_captures(
    g: &mut Graph<'_>,
    captures: &[CaptureTarget],
    sources: CaptureSources,
    slot: &SlotResources,
) -> Vec<CaptureTarget> {
    let mut targets: Vec<(CaptureTarget, Handle<penumbra_frame::Image>)> = Vec::new();
    for &target in captures {
        let image = match target {
            CaptureTarget::Display => Some(sources.display),
            CaptureTarget::Depth => Some(sources.depth),
            CaptureTarget::Normal => Some(sources.normal),
            CaptureTarget::ShadowMask => sources.shadow_mask,
            CaptureTarget::AmbientVisibility => sources.ambient_visibility,
            CaptureTarget::SsdoIrradiance => sources.ssdo_irradiance,
            CaptureTarget::Motion => sources.motion,
        };
        if let Some(image) = image {
            if !targets.iter().any(|(t, _)| *t == target) {
                targets.push((target, image));
            }
        }
    }
    let mut captured = Vec::new();
    for (target, image) in targets {
        let Some((_, buffer)) = slot.readbacks.iter().find(|(t, _)| *t == target) else {
            continue;
        };
        let host = g.import_buffer(
            format!("capture.{target:?}"),
            BufferDesc::new(buffer.size()),
            ImportedBuffer {
                raw: buffer.raw(),
                initial: ResourceState::Undefined,
                final_state: Some(ResourceState::Access(Access::HostRead)),
            },
        );
        copy_to_host(g, target, image, host);
        captured.push(target);
    }
    captured
}

/// Caller-supplied visibility (see [`Renderer::set_visibility_override`]).
struct VisibilityOverride {
    size: (u32, u32),
    shadow_mask: Option<penumbra_device::Image>,
    ambient: Option<penumbra_device::Image>,
}

struct SlotResources {
    arena: RefCell<DescriptorArena>,
    uniforms: Buffer,
    lights: Buffer,
    readbacks: Vec<(CaptureTarget, Buffer)>,
    shadow_views: Option<Buffer>,
    /// Moved meshes' vertex data, copied into the scene buffers this frame.
    geometry_staging: Option<Buffer>,
    /// The meshes moved since the previous frame, for motion vectors (a
    /// count, then [`gbuffer::MovedMesh`]es).
    moved: Option<Buffer>,
    shadow_lights: Option<Buffer>,
    /// Adaptive-filter counters: lookups that took the full kernel, all lookups.
    shadow_counters: Buffer,
    /// Depth-range reduction result (two u32) and whether this slot's last
    /// frame wrote it.
    depth_range: Buffer,
    depth_range_written: bool,
    /// Images replaced while earlier frames might still read them, dropped
    /// when this slot comes round again.
    retired: Vec<penumbra_device::Image>,
    /// Device culling's buffers.
    culling: crate::cluster_cull::CullSlot,
}

/// The moved-mesh list the G-buffer's motion variants read: a count, then
/// per mesh its vertex range and the transform from where it is now to
/// where it was at the previous frame (`moved`: mesh, transform then).
fn moved_mesh_list(scene: &GpuScene, moved: Vec<(usize, Mat4)>) -> Vec<u8> {
    let entries: Vec<gbuffer::MovedMesh> = moved
        .into_iter()
        .filter_map(|(mesh, before)| {
            let record = scene.meshes.get(mesh)?;
            Some(gbuffer::MovedMesh {
                range: [record.first_vertex, record.vertex_count(), 0, 0],
                previous_from_now: (before * record.transform.inverse()).to_cols_array(),
            })
        })
        .collect();
    let mut bytes = vec![0u8; gbuffer::MOVED_HEADER_BYTES as usize];
    bytes[..4].copy_from_slice(&(entries.len() as u32).to_le_bytes());
    bytes.extend_from_slice(bytemuck::cast_slice(&entries));
    bytes
}

/// Writes `data` into a host-visible storage buffer of `slot`, growing it when needed.
fn upload_storage(
    gpu: &Gpu,
    buffer: &mut Option<Buffer>,
    name: &str,
    data: &[u8],
) -> Result<(), PassesError> {
    upload_host(
        gpu,
        buffer,
        name,
        data,
        vk::BufferUsageFlags::STORAGE_BUFFER,
    )
}

/// Writes `data` into a host-visible buffer of `usage`, growing it when needed.
fn upload_host(
    gpu: &Gpu,
    buffer: &mut Option<Buffer>,
    name: &str,
    data: &[u8],
    usage: vk::BufferUsageFlags,
) -> Result<(), PassesError> {
    let size = data.len().max(16) as u64;
    if buffer.as_ref().is_none_or(|b| b.size() < size) {
        *buffer = Some(Buffer::new(
            gpu,
            name,
            size.next_power_of_two(),
            usage,
            Memory::CpuToGpu,
        )?);
    }
    if let Some(b) = buffer.as_mut() {
        b.write(0, data)?;
    }
    Ok(())
}

/// Cascades of each light cut from an environment map: their shadows are
/// soft (they stand for regions of the sky), so a coarser far slice does.
const ENVIRONMENT_LIGHT_CASCADES: u32 = 2;

/// Renders one scene with any camera and settings.
pub struct Renderer {
    // Field order is drop order: frame work first, then what it used.
    executor: Executor,
    slots: Vec<SlotResources>,
    material_sets: Vec<Option<vk::DescriptorSet>>,
    _material_arena: DescriptorArena,
    /// The device path's material table; `None` where the device cannot
    /// draw indirectly (the CPU path draws).
    bindless: Option<gbuffer::BindlessMaterials>,
    pipelines: PipelineSet,
    environment: Environment,
    samplers: Samplers,
    scene: GpuScene,
    lights: Vec<GpuLight>,
    scene_lights: Vec<Light>,
    /// How many of `scene_lights` (the last ones) were cut from the
    /// environment map ([`Self::set_environment_with_lights`]).
    environment_lights: usize,
    /// Per light, its share of the shadow atlas (empty: the settings' for all).
    light_budgets: Vec<shadow::LightShadowBudget>,
    shadow_planner: Option<ShadowPlanner>,
    /// The atlas kept across frames, whose unchanged tiles are not redrawn.
    shadow_atlas: shadow::cache::PersistentAtlas,
    /// The scene's acceleration structures, from the first frame that
    /// traces rays on ([`crate::ray_scene`]).
    ray_scene: Option<crate::ray_scene::RayScene>,
    /// The alpha tables and layout of the resolve variants that trace
    /// rays, where the device has ray queries.
    ray_materials: Option<crate::ray_scene::RayMaterials>,
    /// The moment atlas kept beside it for filterable maps.
    moment_atlas: shadow::moments::MomentAtlas,
    moment_layout: Arc<PipelineLayout>,
    /// Meshes moved since the last frame, with their new vertex data.
    moved_meshes: Vec<(usize, crate::gpu_scene::MeshUpload)>,
    /// The meshes moved since the previous frame, with where they were
    /// then: their motion vectors' source.
    moved_since_frame: Vec<(usize, Mat4)>,
    /// How many meshes moved since the previous frame, for this frame's
    /// uniforms (the temporal passes read motion vectors only then).
    frame_moved_meshes: u32,
    resolve_layout: Arc<PipelineLayout>,
    /// Visible (nearest, farthest) view distance from the latest finished
    /// depth reduction.
    visible_range: Option<(f32, f32)>,
    /// Whether a depth probe ran since the range was last forgotten
    /// ([`Renderer::probe_visible_depth`]).
    depth_probed: bool,
    /// Whether the frame being recorded is the depth probe.
    probing_depth: bool,
    /// The slot the depth probe ran in, until its range is read.
    probe_slot: Option<usize>,
    poisson: Buffer,
    /// Visibility supplied by the caller (the ground truth), used instead of
    /// the shadow and occlusion passes: (size, shadow mask, ambient visibility).
    visibility_override: Option<VisibilityOverride>,
    shadow_stats: ShadowStats,
    geometry_stats: GeometryStats,
    /// The slot of the latest frame that culled on the device.
    latest_cull_slot: Option<usize>,
    /// The camera's cluster visibility of the latest frame, for occlusion
    /// culling's first phase.
    occlusion_history: crate::cluster_cull::OcclusionHistory,
    /// The ambient visibility accumulated over frames (`ao.temporal`).
    ao_history: ao::temporal::AoHistory,
    /// The shadow mask accumulated over frames (`shadows.temporal`).
    shadow_history: shadow::temporal::ShadowHistory,
    /// The latest frame's camera (view, projection), for reprojection.
    previous_camera: Option<(Mat4, Mat4)>,
    /// The clusters as the culling shader reads them, until a mesh moves.
    cluster_table: Option<crate::cluster_cull::ClusterTable>,
    /// The shadow resolve variant the latest frame bound, if it resolved.
    resolve_variant: Option<crate::pipelines::ShaderVariant>,
    slot_captures: Vec<FrameCapture>,
    slot_targets: Vec<Vec<CaptureTarget>>,
    gpu: Gpu,
}

impl Renderer {
    /// Uploads `scene` and builds every pipeline up front.
    pub fn new(gpu: &Gpu, scene: &Scene) -> Result<Self, PassesError> {
        Self::new_with_progress(gpu, scene, None)
    }

    /// [`Self::new`], reporting every pipeline it builds to `progress`
    /// (which stays installed: see [`Self::set_progress`]).
    pub fn new_with_progress(
        gpu: &Gpu,
        scene: &Scene,
        progress: Option<crate::pipelines::ProgressHook>,
    ) -> Result<Self, PassesError> {
        let gpu_scene = GpuScene::upload(gpu, scene)?;
        let mut pipelines = PipelineSet::new(gpu)?;
        pipelines.set_progress(progress);
        let gbuffer_layout = gbuffer::layout(gpu)?;
        gbuffer::build_pipelines(&mut pipelines, &gbuffer_layout)?;
        lighting::build_pipelines(&mut pipelines, &lighting::layout(gpu)?)?;
        tonemap::build_pipelines(&mut pipelines, &tonemap::layout(gpu)?)?;
        shadow::render::build_pipelines(
            &mut pipelines,
            &shadow::render::layout(gpu)?,
            &shadow::render::masked_layout(gpu)?,
        )?;
        shadow::depth_range::build_pipelines(&mut pipelines, gpu)?;
        crate::light_lists::build_pipelines(&mut pipelines, gpu)?;
        ao::build_pipelines(&mut pipelines, gpu)?;
        pipelines.add_compute(shadow::temporal::variant(), &shadow::temporal::layout(gpu)?)?;
        let resolve_layout = shadow::resolve::layout(gpu)?;
        let moment_layout = shadow::moments::layout(gpu)?;
        let poisson: Vec<f32> = shadow::resolve::poisson_disk()
            .into_iter()
            .flatten()
            .collect();
        let poisson = penumbra_device::transfer::upload_buffer(
            gpu,
            "shadow.poisson",
            bytemuck::cast_slice(&poisson),
            vk::BufferUsageFlags::STORAGE_BUFFER,
        )?;
        let clamp = |filter| Sampler::clamped(gpu, "sampler", filter);
        let samplers = Samplers {
            nearest: clamp(vk::Filter::NEAREST)?,
            linear: clamp(vk::Filter::LINEAR)?,
            linear_repeat: Sampler::new(
                gpu,
                "sampler.linear-repeat",
                &vk::SamplerCreateInfo::default()
                    .mag_filter(vk::Filter::LINEAR)
                    .min_filter(vk::Filter::LINEAR)
                    .address_mode_u(vk::SamplerAddressMode::REPEAT)
                    .address_mode_v(vk::SamplerAddressMode::REPEAT)
                    .max_lod(0.0),
            )?,
            compare: Sampler::comparison(gpu, "sampler.compare", vk::Filter::LINEAR)?,
        };
        let ray_materials = gpu
            .info()
            .features
            .ray_query
            .then(|| {
                crate::ray_scene::RayMaterials::new(gpu, &gpu_scene, samplers.linear_repeat.raw())
            })
            .transpose()?;
        let mut material_arena = DescriptorArena::new(gpu, "materials");
        let texture_layout = gbuffer_layout.set_layouts()[1];
        let mut material_sets = Vec::new();
        for m in &gpu_scene.materials {
            material_sets.push(match &m.texture {
                Some((_, view)) => {
                    let set = material_arena.allocate(texture_layout)?;
                    DescriptorWriter::new()
                        .sampled(
                            0,
                            view.raw(),
                            samplers.linear_repeat.raw(),
                            vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
                        )
                        .write(gpu.device(), set);
                    Some(set)
                }
                None => None,
            });
        }
        let bindless = if gpu.info().features.indirect_draws {
            crate::cluster_cull::build_pipelines(&mut pipelines, gpu)?;
            crate::depth_pyramid::build_pipelines(&mut pipelines, gpu)?;
            gbuffer::BindlessMaterials::new(
                gpu,
                &gpu_scene,
                samplers.linear_repeat.raw(),
                &mut pipelines,
            )?
        } else {
            None
        };
        // Say which geometry path frames take (settings may still turn the
        // device's off).
        match (&bindless, gpu.info().features.indirect_draws) {
            (Some(_), _) => tracing::info!(
                "geometry: clusters culled on the device, one indirect draw per pipeline"
            ),
            (None, true) => tracing::info!(
                "geometry: culled on the CPU, a draw per cluster: the scene has more than {} \
                 textures",
                gbuffer::MAX_BINDLESS_TEXTURES
            ),
            (None, false) => tracing::info!(
                "geometry: culled on the CPU, a draw per cluster: the device lacks indirect \
                 draws (draw-indirect-count, first instance, non-uniform texture indexing)"
            ),
        }
        let mut executor = Executor::new(gpu, ExecutorOptions::default())?;
        // The sky lights the ambient term: uploaded and prefiltered on the GPU once.
        let environment = Environment::builtin_sky(gpu, &mut executor, &pipelines)?;
        let scene_lights = effective_lights(scene);
        let lights = gpu_lights(&scene_lights);
        let mut slots = Vec::new();
        for i in 0..executor.frames_in_flight() {
            let host = |name: &str, size: u64, usage| {
                Buffer::new(
                    gpu,
                    &format!("{name} (slot {i})"),
                    size,
                    usage,
                    Memory::CpuToGpu,
                )
            };
            slots.push(SlotResources {
                arena: RefCell::new(DescriptorArena::new(
                    gpu,
                    &format!("frame slot {i} descriptors"),
                )),
                uniforms: host(
                    "frame.uniforms",
                    std::mem::size_of::<FrameData>() as u64,
                    vk::BufferUsageFlags::UNIFORM_BUFFER,
                )?,
                lights: host(
                    "frame.lights",
                    (lights.len().max(1) * std::mem::size_of::<GpuLight>()) as u64,
                    vk::BufferUsageFlags::STORAGE_BUFFER,
                )?,
                readbacks: Vec::new(),
                shadow_views: None,
                geometry_staging: None,
                moved: None,
                shadow_counters: Buffer::new(
                    gpu,
                    &format!("shadow.counters (slot {i})"),
                    8,
                    vk::BufferUsageFlags::STORAGE_BUFFER,
                    Memory::GpuToCpu,
                )?,
                shadow_lights: None,
                depth_range: Buffer::new(
                    gpu,
                    &format!("shadow.depth_range (slot {i})"),
                    8,
                    vk::BufferUsageFlags::STORAGE_BUFFER,
                    Memory::GpuToCpu,
                )?,
                depth_range_written: false,
                retired: Vec::new(),
                culling: Default::default(),
            });
        }
        let slots_len = slots.len();
        Ok(Self {
            executor,
            slots,
            material_sets,
            _material_arena: material_arena,
            bindless,
            pipelines,
            environment,
            samplers,
            scene: gpu_scene,
            lights,
            scene_lights,
            environment_lights: 0,
            light_budgets: Vec::new(),
            shadow_planner: None,
            shadow_atlas: shadow::cache::PersistentAtlas::default(),
            ray_scene: None,
            ray_materials,
            moment_atlas: Default::default(),
            moment_layout,
            moved_meshes: Vec::new(),
            moved_since_frame: Vec::new(),
            frame_moved_meshes: 0,
            resolve_layout,
            visible_range: None,
            depth_probed: false,
            probing_depth: false,
            probe_slot: None,
            poisson,
            visibility_override: None,
            shadow_stats: ShadowStats::default(),
            geometry_stats: GeometryStats::default(),
            latest_cull_slot: None,
            occlusion_history: Default::default(),
            ao_history: Default::default(),
            shadow_history: Default::default(),
            previous_camera: None,
            cluster_table: None,
            resolve_variant: None,
            slot_captures: vec![FrameCapture::default(); slots_len],
            slot_targets: vec![Vec::new(); slots_len],
            gpu: gpu.clone(),
        })
    }

    /// The device.
    pub fn gpu(&self) -> &Gpu {
        &self.gpu
    }

    /// The frame executor (profiles, memory statistics).
    pub fn executor(&self) -> &Executor {
        &self.executor
    }

    /// The executor, mutably (e.g. to clear the profile after a warm-up).
    pub fn executor_mut(&mut self) -> &mut Executor {
        &mut self.executor
    }

    /// Moves scene mesh `mesh` (in the scene's order) to `transform`
    /// applied to its geometry as loaded; the identity puts it back. The
    /// next frame draws it there: its vertices are copied in on the GPU
    /// before anything reads them, the G-buffer and shadow culling use its
    /// new bounds, and the cached shadow tiles it was or is now drawn into
    /// are redrawn, no others (unless it leaves the scene's bounds, which
    /// then grow, refitting every shadow view once).
    pub fn set_mesh_transform(
        &mut self,
        mesh: usize,
        transform: glam::Mat4,
    ) -> Result<(), PassesError> {
        let before = self.scene.meshes.get(mesh).map(|m| m.transform);
        let upload = self.scene.move_mesh(mesh, transform)?;
        if let Some(before) = before {
            if !self.moved_since_frame.iter().any(|(m, _)| *m == mesh) {
                self.moved_since_frame.push((mesh, before));
            }
        }
        self.cluster_table = None;
        if let Some(rays) = self.ray_scene.as_mut() {
            rays.mark_moved();
        }
        self.moved_meshes.retain(|(m, _)| *m != mesh);
        self.moved_meshes.push((mesh, upload));
        Ok(())
    }

    /// The shadow resolve variant the latest frame bound (filter, bias,
    /// light lists, output), or `None` when it resolved no shadows.
    pub fn resolve_variant(&self) -> Option<&crate::pipelines::ShaderVariant> {
        self.resolve_variant.as_ref()
    }

    /// Lights the frames evaluate (the scene's, or the default sun).
    pub fn light_count(&self) -> u32 {
        self.lights.len() as u32
    }

    /// The pipelines built up front.
    pub fn pipelines(&self) -> &PipelineSet {
        &self.pipelines
    }

    /// Sends the steps of later pipeline builds ([`Self::prepare`], and
    /// [`Self::render`] for settings not prepared) to `hook`; `None` stops.
    pub fn set_progress(&mut self, hook: Option<crate::pipelines::ProgressHook>) {
        self.pipelines.set_progress(hook);
    }

    /// Renders one frame; the images named in `captures` are copied to host
    /// buffers that [`Self::read_capture`] returns after the frame finished.
    pub fn render(
        &mut self,
        camera: &Camera,
        settings: &RenderSettings,
        captures: &[CaptureTarget],
    ) -> Result<Submission, PassesError> {
        self.render_frame(camera, settings, captures, None, &SubmitSync::default())
    }

    /// [`Self::render`], also writing the display image into `target` (an
    /// application-owned image, see [`crate::target`]) and submitting with
    /// the extra semaphores of `sync`.
    pub(crate) fn render_frame(
        &mut self,
        camera: &Camera,
        settings: &RenderSettings,
        captures: &[CaptureTarget],
        target: Option<&crate::target::ExternalTarget>,
        sync: &SubmitSync,
    ) -> Result<Submission, PassesError> {
        let result = self
            .probe_visible_depth(camera, settings)
            .and_then(|()| self.record_frame(camera, settings, captures, target, sync));
        if result.is_err() {
            // Whether the failed frame drew its tiles (and stored the
            // camera's visibility) is unknown.
            self.shadow_atlas.invalidate();
            self.moment_atlas.invalidate();
            self.occlusion_history.invalidate();
            self.ao_history.invalidate_layouts();
            self.shadow_history.invalidate_layouts();
            if let Some(rays) = self.ray_scene.as_mut() {
                rays.invalidate();
            }
        }
        result
    }

    /// The host's part of a frame before its graph: checks the settings,
    /// prepares what they need, starts the next slot, uploads the frame's
    /// data and plans its shadows, readbacks and culling.
    fn plan_frame(
        &mut self,
        camera: &Camera,
        settings: &RenderSettings,
        captures: &[CaptureTarget],
        target: Option<&crate::target::ExternalTarget>,
    ) -> Result<FramePlan, PassesError> {
        if let Some(t) = target {
            crate::target::ensure_pipeline(&mut self.pipelines, &self.gpu, t)?;
        }
        settings.validate(self.gpu.info().limits.max_image_dimension_2d)?;
        settings.shadows.validate()?;
        settings.ao.validate()?;
        self.prepare(settings)?;
        self.prepare_ray_scene(settings)?;
        let (w, h) = (settings.width, settings.height);
        let (slot_index, geometry_copies, reduce_depth) = self.begin_slot(settings)?;
        if let Some(rays) = self.ray_scene.as_mut() {
            if settings.traces_rays() {
                rays.prepare_slot(&self.gpu, &self.scene, slot_index)?;
            }
        }
        let temporal_frames = self.prepare_histories(slot_index, settings)?;
        let view_proj = self.upload_frame_data(slot_index, camera, settings, temporal_frames)?;
        let (shadow_frame, cache_tiles) = self.plan_frame_shadows(camera, settings, slot_index)?;
        // The ambient visibility a capture reads: the override's or this
        // frame's AO value.
        let ambient_format = if self
            .visibility_override
            .as_ref()
            .is_some_and(|o| o.size == (w, h) && o.ambient.is_some())
        {
            lighting::AMBIENT_VISIBILITY_FORMAT
        } else {
            ao::AoValue::for_device(&settings.ao, &self.gpu).format()
        };
        self.prepare_readbacks(slot_index, captures, (w, h), ambient_format)?;
        let culling = self.plan_culling(slot_index, camera, view_proj, settings, &shadow_frame)?;
        Ok(FramePlan {
            slot: slot_index,
            geometry_copies,
            reduce_depth,
            view_proj,
            shadows: shadow_frame,
            cache_tiles,
            culling,
        })
    }

    /// The body of [`Self::render_frame`]: plans, builds the frame graph
    /// phase by phase, and submits it.
    fn record_frame(
        &mut self,
        camera: &Camera,
        settings: &RenderSettings,
        captures: &[CaptureTarget],
        target: Option<&crate::target::ExternalTarget>,
        sync: &SubmitSync,
    ) -> Result<Submission, PassesError> {
        let FramePlan {
            slot: slot_index,
            geometry_copies,
            reduce_depth,
            view_proj,
            shadows: shadow_frame,
            cache_tiles,
            culling: cull_plan,
        } = self.plan_frame(camera, settings, captures, target)?;
        let (w, h) = (settings.width, settings.height);

        let slot = &self.slots[slot_index];
        let mut g = Graph::new();
        if self.probing_depth {
            g.untimed();
            self.probe_slot = Some(slot_index);
        }
        let frame = import_frame_inputs(
            &mut g,
            FrameSources {
                slot,
                scene: &self.scene,
                geometry_copies,
                light_count: self.lights.len() as u32,
                material_sets: &self.material_sets,
                samplers: &self.samplers,
            },
            (w, h),
            view_proj,
        );
        let moved = slot
            .moved
            .as_ref()
            .filter(|_| settings.wants_motion_vectors())
            .map(|b| import_host_written(&mut g, "gbuffer.moved", b));
        let (gbuf, tile_lists) = geometry_passes(
            &mut g,
            &frame,
            GeometryPhase {
                scene: &self.scene,
                pipelines: &self.pipelines,
                bindless: self.bindless.as_ref(),
                slot,
                plan: cull_plan.as_ref(),
                history: &mut self.occlusion_history,
                measure_floors: settings.measure_floors,
                moved,
            },
        );
        self.geometry_stats = self.geometry_stats.updated_by(gbuf.stats);
        if reduce_depth {
            reduce_visible_depth(&mut g, &frame, &gbuf, slot, &self.pipelines);
        }
        let rays = frame_ray_bindings(
            &mut g,
            (&self.ray_scene, &self.ray_materials),
            slot_index,
            &frame,
            settings.traces_rays(),
        );
        self.resolve_variant = None;
        let mut inputs = LightingInputs {
            light_lists: settings
                .uses_light_lists(frame.light_count)
                .then(|| crate::light_lists::light_lists(&mut g, &frame, &gbuf, &self.pipelines)),
            ..LightingInputs::default()
        };
        let mut shadow_debug = None;
        let (mask_wanted, resolve_shades) =
            self.resolve_outputs(settings, captures, shadow_frame.is_some());
        let ao_history = settings
            .ao
            .accumulates()
            .then(|| self.ao_history.import(&mut g))
            .flatten();
        // The AO passes, before the resolve where it shades (it reads
        // their visibility), else after it (SSDO reads the direct light).
        let mut ambient = Some(AmbientPhase {
            environment: &self.environment,
            settings: &settings.ao,
            pipelines: &self.pipelines,
            floor: settings.measure_floors,
            history: ao_history,
            rays,
        });
        if let Some(a) = ambient.take_if(|_| resolve_shades) {
            a.record(&mut g, &frame, &gbuf, &mut inputs);
        }
        if let Some(shadows) = shadow_frame {
            let kept = ShadowStores {
                atlas: &mut self.shadow_atlas,
                moments: &mut self.moment_atlas,
                history: &mut self.shadow_history,
            }
            .import(&mut g, &shadows, settings, cache_tiles);
            let phase = ShadowPhase {
                scene: &self.scene,
                pipelines: &self.pipelines,
                poisson: &self.poisson,
                slot,
                subgroups: shadow::resolve::Subgroups::of(&self.gpu),
                light_count: self.lights.len() as u32,
                tile_lists,
                moment_atlas: kept.moments,
                history: kept.history,
                rays: rays.filter(|_| settings.shadows.filter.traces_rays()),
            };
            let output = shadow::resolve::ResolveOutput::choose(
                mask_wanted,
                resolve_shades,
                inputs.ambient_visibility.is_some(),
            );
            if let Some(atlas) = kept.atlas {
                if let Some((debug, variant)) = shadow_passes(
                    &mut g,
                    &frame,
                    &gbuf,
                    phase,
                    shadows,
                    atlas,
                    settings,
                    output,
                    &mut inputs,
                ) {
                    shadow_debug = Some(debug);
                    self.resolve_variant = Some(variant);
                }
            }
        }
        if let Some(a) = ambient {
            a.record(&mut g, &frame, &gbuf, &mut inputs);
        }
        if let Some(o) = self
            .visibility_override
            .as_ref()
            .filter(|o| o.size == (w, h))
        {
            apply_visibility_override(&mut g, o, &mut inputs);
        }
        let debug = settings.debug_view.map(|view| {
            let inputs = crate::debug_view::DebugInputs {
                shadow: shadow_debug,
                shadow_mask: inputs.shadow_mask,
                ambient_visibility: inputs.ambient_visibility,
                bent_normals: settings.ao.ambient_params().bent_normal,
                light_count: self.lights.len() as u32,
                has_directional: self.has_directional_light(),
                light_lists: inputs.light_lists,
            };
            (view, inputs)
        });
        let output = display_passes(
            &mut g,
            &frame,
            &gbuf,
            inputs,
            settings,
            debug,
            target,
            &self.pipelines,
        )?;
        g.mark_output(output);
        let sources = CaptureSources {
            display: output,
            depth: gbuf.depth,
            normal: gbuf.normal,
            shadow_mask: inputs.shadow_mask,
            ambient_visibility: inputs.ambient_visibility,
            ssdo_irradiance: inputs.ssdo_irradiance,
            motion: gbuf.motion,
        };
        let captured = add_captures(&mut g, captures, sources, &self.slots[slot_index]);
        self.slot_captures[slot_index] = FrameCapture {
            width: w,
            height: h,
            view_proj,
            ..Default::default()
        };
        self.slot_targets[slot_index] = captured;
        Ok(self.executor.execute_synced(g, sync)?)
    }

    /// Starts a frame in the next slot: recycles what the slot's last
    /// frame held, stages moved meshes and resets the slot's counters.
    /// Returns the slot, the moved meshes' copies, and whether this frame
    /// reduces the depth range.
    fn begin_slot(
        &mut self,
        settings: &RenderSettings,
    ) -> Result<(usize, Option<GeometryCopies>, bool), PassesError> {
        let slot_index = self.executor.begin_frame()?;
        let slot = &mut self.slots[slot_index];
        slot.arena.get_mut().reset()?;
        // Every frame before this slot's previous one has finished too.
        slot.retired.clear();
        let geometry_copies = stage_moved_meshes(
            &self.gpu,
            slot,
            slot_index,
            std::mem::take(&mut self.moved_meshes),
        )?;
        let moved_since_frame = std::mem::take(&mut self.moved_since_frame);
        self.frame_moved_meshes = moved_since_frame.len() as u32;
        let moved = moved_mesh_list(&self.scene, moved_since_frame);
        upload_storage(
            &self.gpu,
            &mut slot.moved,
            &format!("gbuffer.moved (slot {slot_index})"),
            &moved,
        )?;
        slot.shadow_counters.write(0, &[0; 8])?;
        // This slot's previous frame has finished: its depth range is the
        // freshest the CPU can read without waiting.
        self.read_depth_range(slot_index)?;
        let slot = &mut self.slots[slot_index];
        let reduce_depth = (settings.shadows.filter.enabled() || self.probing_depth)
            && settings.shadows.cascades.depth_range_fit;
        if reduce_depth {
            slot.depth_range
                .write(0, bytemuck::cast_slice(&shadow::depth_range::EMPTY))?;
            slot.depth_range_written = true;
        }
        Ok((slot_index, geometry_copies, reduce_depth))
    }

    /// Whether the scene has a directional light (whose cascades follow
    /// the camera).
    fn has_directional_light(&self) -> bool {
        self.scene_lights
            .iter()
            .any(|l| matches!(l.kind, LightKind::Directional { .. }))
    }

    /// Takes the visible depth range that slot `slot_index`'s last frame
    /// measured, if it reduced one; that frame must have finished.
    fn read_depth_range(&mut self, slot_index: usize) -> Result<(), PassesError> {
        let slot = &mut self.slots[slot_index];
        if std::mem::take(&mut slot.depth_range_written) {
            let bytes = penumbra_device::transfer::read_mapped(&slot.depth_range)?;
            self.visible_range = shadow::depth_range::decode(&bytes);
        }
        Ok(())
    }

    /// Measures the visible depth range before a frame whose cascades
    /// would otherwise split the whole view depth, because no earlier
    /// frame's reduction has come back (the first frame, and the first
    /// after a reset): an untimed frame of the G-buffer and the reduction
    /// alone (no shadows, no AO), waited for. So the first frame of a view
    /// is fitted like the ones after it, and a still view does not depend
    /// on how many frames came before it. At most once until the range is
    /// forgotten again: a view of nothing but sky has no range to find.
    fn probe_visible_depth(
        &mut self,
        camera: &Camera,
        settings: &RenderSettings,
    ) -> Result<(), PassesError> {
        let shadows = &settings.shadows;
        let wanted = self.has_directional_light()
            && shadows.cascades.depth_range_fit
            && shadows.filter.enabled()
            && !shadows.filter.map_free();
        if !wanted || self.visible_range.is_some() || self.depth_probed {
            return Ok(());
        }
        self.depth_probed = true;
        let probe = RenderSettings {
            shadows: shadow::ShadowSettings {
                filter: shadow::ShadowFilter::Off,
                ..*shadows
            },
            ao: crate::settings::AoSettings::default(),
            debug_view: None,
            measure_floors: false,
            ..settings.clone()
        };
        self.probing_depth = true;
        let submission = self.record_frame(camera, &probe, &[], None, &SubmitSync::default());
        self.probing_depth = false;
        self.executor.wait(submission?)?;
        let slot = self.probe_slot.take();
        slot.map_or(Ok(()), |slot| self.read_depth_range(slot))
    }

    /// Readies the AO and shadow histories of a frame that accumulates
    /// them over frames; returns the frame's index in each history (0 for
    /// one it does not accumulate), which moves their sampling patterns.
    fn prepare_histories(
        &mut self,
        slot_index: usize,
        settings: &RenderSettings,
    ) -> Result<TemporalFrames, PassesError> {
        Ok(TemporalFrames {
            ao: self.prepare_ao_history(slot_index, settings)?,
            shadows: self.prepare_shadow_history(slot_index, settings)?,
        })
    }

    /// Readies the shadow history when the frame accumulates the mask;
    /// returns the frame's index in it (0 otherwise).
    fn prepare_shadow_history(
        &mut self,
        slot_index: usize,
        settings: &RenderSettings,
    ) -> Result<u32, PassesError> {
        if !settings.shadows.accumulates() {
            // As for the AO history: it is reprojected with the previous
            // frame's camera.
            self.shadow_history.invalidate();
            return Ok(0);
        }
        self.shadow_history.ensure(
            &self.gpu,
            (settings.width, settings.height),
            (self.lights.len() as u32).div_ceil(4).max(1),
            &settings.shadows,
            &mut self.slots[slot_index].retired,
        )?;
        Ok(self.shadow_history.frame_index())
    }

    /// Readies the AO history of a frame that accumulates AO over frames;
    /// returns the frame's index in the history (0 otherwise), which moves
    /// the AO sampling pattern.
    fn prepare_ao_history(
        &mut self,
        slot_index: usize,
        settings: &RenderSettings,
    ) -> Result<u32, PassesError> {
        if !settings.ao.accumulates() {
            // The history is reprojected with the previous frame's camera:
            // one kept across frames that did not accumulate would meet
            // the wrong one.
            self.ao_history.invalidate();
            return Ok(0);
        }
        let size = (settings.width, settings.height);
        let work_size = if settings.ao.half_resolution {
            ao::blur::half_size(size)
        } else {
            size
        };
        self.ao_history.ensure(
            &self.gpu,
            work_size,
            ao::AoValue::for_device(&settings.ao, &self.gpu),
            &settings.ao,
            &mut self.slots[slot_index].retired,
        )?;
        Ok(self.ao_history.frame_index())
    }

    /// Writes the frame's camera data and lights into the slot's buffers,
    /// with the histories' frame indices; returns the camera's
    /// view-projection.
    fn upload_frame_data(
        &mut self,
        slot_index: usize,
        camera: &Camera,
        settings: &RenderSettings,
        temporal: TemporalFrames,
    ) -> Result<Mat4, PassesError> {
        let (w, h) = (settings.width, settings.height);
        let view = camera.view_matrix();
        let proj = camera.projection_matrix(w as f32 / h as f32);
        let view_proj = proj * view;
        let (prev_view, prev_proj) = self
            .previous_camera
            .replace((view, proj))
            .unwrap_or((view, proj));
        let data = FrameData {
            view,
            proj,
            view_proj,
            inv_view_proj: view_proj.inverse(),
            camera_position: camera.position.extend(1.0),
            viewport: Vec4::new(w as f32, h as f32, 1.0 / w as f32, 1.0 / h as f32),
            ambient: glam::Vec3::from_array(settings.ambient).extend(settings.exposure),
            background: glam::Vec3::from_array(settings.background).extend(1.0),
            counts: [
                self.lights.len() as u32,
                temporal.ao,
                temporal.shadows,
                self.frame_moved_meshes,
            ],
            prev_view,
            prev_proj,
        };
        let slot = &mut self.slots[slot_index];
        slot.uniforms.write(0, bytemuck::bytes_of(&data))?;
        if self.environment_lights > 0 {
            // Environment lights are scaled like the ambient term they came from.
            let scale = match settings.ao.ambient {
                crate::settings::AmbientSource::Sky => settings.ao.sky_intensity,
                crate::settings::AmbientSource::Uniform => 0.0,
            };
            let own = self.lights.len() - self.environment_lights;
            slot.lights
                .write(0, bytemuck::cast_slice(&self.lights[..own]))?;
            let size = std::mem::size_of::<GpuLight>();
            for (k, light) in self.lights[own..].iter().enumerate() {
                let mut scaled = *light;
                scaled.color_intensity.w *= scale;
                slot.lights
                    .write(((own + k) * size) as u64, bytemuck::bytes_of(&scaled))?;
            }
        } else if !self.lights.is_empty() {
            slot.lights.write(0, bytemuck::cast_slice(&self.lights))?;
        }
        Ok(view_proj)
    }

    /// Uploads this frame's clusters and views (the camera, then every tile
    /// drawn this frame) when the device culls; `None` when the CPU does.
    fn plan_culling(
        &mut self,
        slot_index: usize,
        camera: &Camera,
        view_proj: Mat4,
        settings: &RenderSettings,
        shadow_frame: &Option<ShadowFrame>,
    ) -> Result<Option<crate::cluster_cull::CullPlan>, PassesError> {
        use crate::cluster_cull::{ClusterTable, CullView, Facing};
        if !settings.device_culling || self.bindless.is_none() {
            return Ok(None);
        }
        let eye = match camera.projection {
            crate::scene::Projection::Perspective { .. } => camera.position.extend(1.0),
            crate::scene::Projection::Orthographic { .. } => {
                (camera.rotation * glam::Vec3::NEG_Z).extend(0.0)
            }
        };
        let mut views = vec![CullView {
            view_proj,
            facing: Facing::CullBackFaces(eye),
            occlusion: false,
        }];
        views.extend(
            shadow_frame
                .iter()
                .flat_map(|f| &f.tiles)
                .flat_map(|t| t.cull_views())
                .map(|view_proj| CullView {
                    view_proj,
                    facing: Facing::BothSides,
                    occlusion: false,
                }),
        );
        self.collect_cull_counts(slot_index)?;
        // Built once, and again only after a mesh moved.
        let table = self
            .cluster_table
            .get_or_insert_with(|| ClusterTable::of(&self.scene));
        if settings.occlusion_culling {
            self.occlusion_history.ensure(&self.gpu, table.len())?;
        }
        let plan = self.slots[slot_index].culling.upload(
            &self.gpu,
            table,
            &views,
            settings.occlusion_culling,
        )?;
        self.latest_cull_slot = Some(slot_index);
        Ok(Some(plan))
    }

    /// Reads the camera's culling counts of slot `slot_index`'s last frame
    /// (which must have finished) into the geometry stats, when that frame
    /// is the latest that culled.
    fn collect_cull_counts(&mut self, slot_index: usize) -> Result<(), PassesError> {
        let culling = &mut self.slots[slot_index].culling;
        let occlusion = culling.occlusion();
        let counts = culling.take_counts()?;
        if self.latest_cull_slot != Some(slot_index) {
            return Ok(());
        }
        let Some(counts) = counts else {
            return Ok(());
        };
        let drawn = |c: &crate::cluster_cull::ViewCounts| -> usize {
            c.lists.iter().map(|&n| n as usize).sum()
        };
        if let Some(camera) = counts.first() {
            let stats = &mut self.geometry_stats;
            stats.draws = drawn(camera);
            stats.triangles = u64::from(camera.triangles);
            stats.outside = camera.outside as usize;
            stats.facing_away = camera.facing_away as usize;
            stats.occluded = 0;
            // The second phase: what it drew, and what it found hidden
            // (its deferred clusters less those the first phase drew).
            if let Some(second) = counts.last().filter(|_| occlusion) {
                stats.draws += drawn(second);
                stats.triangles += u64::from(second.triangles);
                stats.occluded = (second.deferred as usize).saturating_sub(drawn(camera));
            }
        }
        Ok(())
    }

    /// What the frame's shadow resolve writes: whether the per-light mask
    /// is kept, for whoever reads it (captures, debug views, the benchmark,
    /// the shadow history), and, where it is not, whether the resolve also
    /// shades the pixels (after the AO passes, so that no lighting pass
    /// runs): where the ambient term is the environment's or the uniform
    /// colour, not SSDO's (which bounces the direct light), and no caller
    /// supplies the visibility. Otherwise it sums the direct light for the
    /// lighting pass.
    fn resolve_outputs(
        &self,
        settings: &RenderSettings,
        captures: &[CaptureTarget],
        has_shadows: bool,
    ) -> (bool, bool) {
        let mask_wanted = captures.contains(&CaptureTarget::ShadowMask)
            || settings.debug_view.is_some()
            || settings.measure_floors
            || settings.shadows.accumulates();
        let overridden = self
            .visibility_override
            .as_ref()
            .is_some_and(|o| o.size == (settings.width, settings.height));
        let resolve_shades = settings.shade_in_resolve
            && has_shadows
            && !mask_wanted
            && !overridden
            && settings.ao.method != ao::AoMethod::Ssdo;
        (mask_wanted, resolve_shades)
    }

    /// This frame's shadow work (none when shadows are off or the caller
    /// supplies the visibility), with the tiles the persistent atlas already
    /// holds left out; and whether the atlas is the persistent one.
    fn plan_frame_shadows(
        &mut self,
        camera: &Camera,
        settings: &RenderSettings,
        slot_index: usize,
    ) -> Result<(Option<ShadowFrame>, bool), PassesError> {
        let size = (settings.width, settings.height);
        let overridden = self
            .visibility_override
            .as_ref()
            .is_some_and(|o| o.size == size && o.shadow_mask.is_some());
        let mut shadow_frame = if overridden {
            None
        } else {
            self.plan_shadows(camera, settings, slot_index)?
        };
        // Floors time every tile, so they are drawn afresh; traced rays
        // read no tile at all.
        let map_free = settings.shadows.filter.map_free();
        if let Some(shadows) = shadow_frame.as_mut().filter(|_| map_free) {
            shadows.tiles.clear();
        }
        let cache_tiles = settings.shadows.cache_tiles && !settings.measure_floors && !map_free;
        if let Some(shadows) = shadow_frame.as_mut().filter(|_| cache_tiles) {
            self.shadow_atlas.ensure(
                &self.gpu,
                shadows.atlas_size,
                &mut self.slots[slot_index].retired,
            )?;
            self.shadow_atlas
                .prepare(settings.debug_view == Some(crate::debug_view::DebugView::Atlas));
            shadows.skip_cached_tiles(
                &mut self.shadow_atlas.tiles,
                &self.scene,
                settings.shadows.scroll_min_triangles,
            );
            self.shadow_stats = shadows.stats.clone();
        }
        let moment_key = shadow::moments::MomentKey::of(&settings.shadows);
        if let (Some(shadows), Some(key)) = (shadow_frame.as_mut(), moment_key) {
            // A kept moment atlas holds the moments of every tile not drawn
            // this frame, unless it is new or was made with other settings.
            let all = !cache_tiles
                || self.moment_atlas.ensure(
                    &self.gpu,
                    shadows.atlas_size,
                    key,
                    &mut self.slots[slot_index].retired,
                )?;
            shadows.moment_tiles = shadows.moment_tiles(all);
        }
        Ok((shadow_frame, cache_tiles))
    }

    /// Plans this frame's shadow maps and uploads their views and lights
    /// into the slot's buffers; `None` when no shadow pass needs to run.
    fn plan_shadows(
        &mut self,
        camera: &Camera,
        settings: &RenderSettings,
        slot_index: usize,
    ) -> Result<Option<ShadowFrame>, PassesError> {
        let shadows = &settings.shadows;
        if !shadows.filter.enabled() || self.scene_lights.is_empty() {
            self.shadow_stats = ShadowStats::default();
            return Ok(None);
        }
        // The largest power of two the device can create, at most the setting.
        let device_max = self.gpu.info().limits.max_image_dimension_2d.max(1);
        let budget = shadows
            .atlas_size
            .min(1 << (31 - device_max.leading_zeros()));
        if budget < shadows.atlas_size {
            tracing::info!(
                "shadow atlas budget {} reduced to the device limit {budget}",
                shadows.atlas_size
            );
        }
        if self
            .shadow_planner
            .as_ref()
            .is_none_or(|p| p.budget() != budget || p.min_tile() != shadows.min_tile)
        {
            self.shadow_planner = Some(ShadowPlanner::new(budget, shadows.min_tile)?);
        }
        if let Some(planner) = self.shadow_planner.as_mut() {
            planner.visible_range = self.visible_range;
            planner.light_budgets.clone_from(&self.light_budgets);
        }
        let Some(planner) = self.shadow_planner.as_mut() else {
            return Ok(None);
        };
        let frame = planner.plan(
            &self.scene_lights,
            camera,
            (settings.width, settings.height),
            &self.scene,
            shadows,
        );
        self.shadow_stats = frame.stats.clone();
        if frame.views.is_empty() {
            return Ok(None);
        }
        let slot = &mut self.slots[slot_index];
        upload_storage(
            &self.gpu,
            &mut slot.shadow_views,
            &format!("shadow.views (slot {slot_index})"),
            bytemuck::cast_slice(&frame.views),
        )?;
        upload_storage(
            &self.gpu,
            &mut slot.shadow_lights,
            &format!("shadow.lights (slot {slot_index})"),
            bytemuck::cast_slice(&frame.lights),
        )?;
        Ok(Some(frame))
    }

    /// Lights the ambient term from `image` (an equirectangular map, e.g.
    /// [`crate::ao::environment::EnvironmentImage::read_hdr`]) instead of the
    /// built-in sky, from the next frame on: its mips and irradiance are
    /// prefiltered on the device now. `name` names it in errors. Lights cut
    /// from an earlier map ([`Self::set_environment_with_lights`]) go.
    pub fn set_environment(
        &mut self,
        name: &str,
        image: &crate::ao::environment::EnvironmentImage,
    ) -> Result<(), PassesError> {
        self.set_environment_with_lights(name, image, 0, 0.0)
            .map(|_| ())
    }

    /// Lights the ambient term from `image` like [`Self::set_environment`],
    /// after cutting the part of it brighter than `threshold` (a luminance)
    /// into at most `count` directional lights
    /// ([`crate::environment_lights::split_environment`]). They come after
    /// the scene's own lights and cast shadows like them, soft by their
    /// angular radius; their intensity follows
    /// [`crate::settings::AoSettings::sky_intensity`] as the ambient term
    /// does, and they are dark when the ambient is uniform. The ambient
    /// keeps the rest of the map. `count` 0 gives the whole map to the
    /// ambient. Returns the lights.
    pub fn set_environment_with_lights(
        &mut self,
        name: &str,
        image: &crate::ao::environment::EnvironmentImage,
        count: usize,
        threshold: f32,
    ) -> Result<Vec<crate::environment_lights::EnvironmentLight>, PassesError> {
        let split = crate::environment_lights::split_environment(image, count, threshold);
        let environment = Environment::load(
            &self.gpu,
            &mut self.executor,
            &self.pipelines,
            name,
            &split.residual,
        )?;
        // Loading waited for every frame in flight: none reads the old map
        // or the light buffers any more.
        self.environment = environment;
        let own = self.scene_lights.len() - self.environment_lights;
        self.scene_lights.truncate(own);
        self.scene_lights
            .extend(split.lights.iter().enumerate().map(|(i, l)| {
                let energy = l.irradiance.max_element().max(1e-12);
                Light {
                    name: format!("environment light {i}"),
                    kind: LightKind::Directional {
                        direction: -l.toward,
                    },
                    color: l.irradiance / energy,
                    intensity: energy,
                    source_radius: l.angular_radius,
                }
            }));
        self.environment_lights = split.lights.len();
        // The scene's lights ask for what the settings give; environment
        // lights for a few cascades, with tiles sized by their energy
        // against the brightest of them, so that many of them leave the
        // scene's own tiles as they were.
        let brightest = split
            .lights
            .iter()
            .map(|l| l.irradiance.max_element())
            .fold(0.0f32, f32::max)
            .max(1e-12);
        self.light_budgets = (0..own)
            .map(|_| shadow::LightShadowBudget {
                cascades: u32::MAX,
                importance: 1.0,
            })
            .chain(split.lights.iter().map(|l| {
                shadow::LightShadowBudget {
                    cascades: ENVIRONMENT_LIGHT_CASCADES,
                    importance: (l.irradiance.max_element() / brightest)
                        .sqrt()
                        .clamp(0.125, 1.0),
                }
            }))
            .collect();
        self.lights = gpu_lights(&self.scene_lights);
        let bytes = (self.lights.len().max(1) * std::mem::size_of::<GpuLight>()) as u64;
        for (i, slot) in self.slots.iter_mut().enumerate() {
            slot.lights = Buffer::new(
                &self.gpu,
                &format!("frame.lights (slot {i})"),
                bytes,
                vk::BufferUsageFlags::STORAGE_BUFFER,
                Memory::CpuToGpu,
            )?;
        }
        // Tiles and cascades belong to light indices that now mean others.
        self.reset_shadow_history();
        Ok(split.lights)
    }

    /// The environment the ambient term is lit from (its name and size).
    pub fn environment(&self) -> &Environment {
        &self.environment
    }

    /// Builds the meshes' acceleration structures the first time a frame
    /// traces rays (from the new positions this frame is about to copy in,
    /// where it has them).
    fn prepare_ray_scene(&mut self, settings: &RenderSettings) -> Result<(), PassesError> {
        if !settings.traces_rays() || self.ray_scene.is_some() {
            return Ok(());
        }
        self.ray_scene = Some(crate::ray_scene::RayScene::build(
            &self.gpu,
            &self.scene,
            &self.moved_meshes,
            self.slots.len(),
        )?);
        Ok(())
    }

    /// Builds every pipeline `settings` needs that does not exist yet (done
    /// by [`Self::render`] too; call it up front to keep compile time out of
    /// timed frames). Refuses a ray-traced filter on a device without ray
    /// queries.
    pub fn prepare(&mut self, settings: &RenderSettings) -> Result<(), PassesError> {
        if let Some(view) = settings.debug_view {
            crate::debug_view::ensure_pipeline(&mut self.pipelines, &self.gpu, view)?;
        }
        let shadows = &settings.shadows;
        if shadows.filter.traces_rays() && !self.gpu.info().features.ray_query {
            return Err(PassesError::InvalidSetting {
                name: "shadows.filter".into(),
                reason: format!(
                    "`{}` traces rays, which needs ray queries (VK_KHR_ray_query with \
                     acceleration structures); {} has none",
                    shadows.filter.label(),
                    self.gpu.info().name
                ),
            });
        }
        if settings.ao.method.traces_rays() {
            let Some(materials) = &self.ray_materials else {
                return Err(PassesError::InvalidSetting {
                    name: "ao.method".into(),
                    reason: format!(
                        "`{}` traces rays, which needs ray queries (VK_KHR_ray_query with \
                         acceleration structures); {} has none",
                        settings.ao.method.name(),
                        self.gpu.info().name
                    ),
                });
            };
            ao::rtao::ensure_pipelines(&mut self.pipelines, &self.gpu, &materials.ao_layout)?;
        }
        if shadows.filter.enabled() {
            let key = shadow::resolve::ResolveKey {
                filter: shadows.filter,
                bias: shadows.bias.mode,
                subgroups: shadow::resolve::Subgroups::of(&self.gpu),
                light_lists: settings.uses_light_lists(self.lights.len() as u32),
                contact_steps: shadows.contact.shader_steps(),
                traced_output: settings.records_traced_lookups(),
            };
            let layout = match (&self.ray_materials, shadows.filter.traces_rays()) {
                (Some(materials), true) => &materials.layout,
                _ => &self.resolve_layout,
            };
            shadow::resolve::ensure_pipeline(&mut self.pipelines, layout, key)?;
        }
        if let Some(key) = shadow::moments::MomentKey::of(shadows) {
            shadow::moments::ensure_pipelines(
                &mut self.pipelines,
                &self.moment_layout,
                &self.gpu,
                key,
            )?;
        }
        Ok(())
    }

    /// Waits for `submission` and returns its adaptive-filter counters:
    /// (lookups that took the full kernel, all lookups). Zero for filters
    /// that are not adaptive.
    pub fn shadow_kernel_counts(
        &mut self,
        submission: Submission,
    ) -> Result<(u32, u32), PassesError> {
        self.executor.wait(submission)?;
        let bytes =
            penumbra_device::transfer::read_mapped(&self.slots[submission.slot].shadow_counters)?;
        let word = |i: usize| {
            u32::from_le_bytes([
                bytes[4 * i],
                bytes[4 * i + 1],
                bytes[4 * i + 2],
                bytes[4 * i + 3],
            ])
        };
        Ok((word(0), word(1)))
    }

    /// Replaces the shadow mask and/or ambient visibility of frames of
    /// `size` with supplied values (per light per pixel, and per pixel; 0..1,
    /// NaN for background), e.g. the ground truth, so the final image can be
    /// compared with the same image lit with exact visibility. `None` for
    /// both restores the passes.
    pub fn set_visibility_override(
        &mut self,
        size: (u32, u32),
        shadow: Option<&[Vec<f32>]>,
        ambient: Option<&[f32]>,
    ) -> Result<(), PassesError> {
        self.executor.finish()?;
        let pixels = (size.0 * size.1) as usize;
        let to_byte = |v: f32| {
            if v.is_finite() {
                (v.clamp(0.0, 1.0) * 255.0).round() as u8
            } else {
                255
            }
        };
        let usage = vk::ImageUsageFlags::SAMPLED | vk::ImageUsageFlags::TRANSFER_DST;
        let shadow_mask = match shadow {
            Some(lights) => {
                let layers = (self.lights.len() as u32).div_ceil(4).max(1);
                let mut info = penumbra_device::ImageInfo::d2(
                    shadow::resolve::MASK_FORMAT,
                    size.0,
                    size.1,
                    usage,
                );
                info.array_layers = layers;
                let image = penumbra_device::Image::new(&self.gpu, "override.shadow_mask", info)?;
                for layer in 0..layers as usize {
                    let mut bytes = vec![255u8; pixels * 4];
                    for channel in 0..4 {
                        if let Some(map) = lights.get(layer * 4 + channel) {
                            for (p, v) in map.iter().take(pixels).enumerate() {
                                bytes[p * 4 + channel] = to_byte(*v);
                            }
                        }
                    }
                    penumbra_device::transfer::upload_image(
                        &self.gpu,
                        &image,
                        layer as u32,
                        &bytes,
                    )?;
                }
                Some(image)
            }
            None => None,
        };
        let ambient = match ambient {
            Some(values) => {
                let info = penumbra_device::ImageInfo::d2(
                    lighting::AMBIENT_VISIBILITY_FORMAT,
                    size.0,
                    size.1,
                    usage,
                );
                let image = penumbra_device::Image::new(&self.gpu, "override.ambient", info)?;
                let texel = penumbra_device::format_texel_size(info.format).unwrap_or(1) as usize;
                let mut bytes = vec![0u8; pixels * texel];
                for (p, v) in values.iter().take(pixels).enumerate() {
                    let v = if v.is_finite() {
                        v.clamp(0.0, 1.0)
                    } else {
                        1.0
                    };
                    bytes[p * texel..p * texel + 2].copy_from_slice(&f32_to_f16(v).to_le_bytes());
                }
                penumbra_device::transfer::upload_image(&self.gpu, &image, 0, &bytes)?;
                Some(image)
            }
            None => None,
        };
        self.visibility_override =
            (shadow_mask.is_some() || ambient.is_some()).then_some(VisibilityOverride {
                size,
                shadow_mask,
                ambient,
            });
        Ok(())
    }

    /// Forgets the shadow planner's memory of earlier frames (the tile sizes
    /// its hysteresis holds on to, the visible depth range the cascades are
    /// fitted to), so the next frame sizes every light's
    /// tile as a fresh renderer would: for measurements that must not depend
    /// on what was rendered before, such as one benchmark variant after
    /// another. (Where cascades fit the visible depth, the next frame's
    /// depth probe ends the AO and shadow histories too, as any frame that
    /// does not accumulate them does.)
    pub fn reset_shadow_history(&mut self) {
        self.shadow_planner = None;
        self.shadow_atlas.invalidate();
        self.moment_atlas.invalidate();
        self.occlusion_history.invalidate();
        self.forget_visible_range();
    }

    /// Forgets the visible depth range the cascades are fitted to, and the
    /// ranges of frames still in flight: they saw another camera's view.
    fn forget_visible_range(&mut self) {
        self.visible_range = None;
        self.depth_probed = false;
        if let Some(planner) = self.shadow_planner.as_mut() {
            planner.forget_fitted_range();
        }
        for slot in &mut self.slots {
            slot.depth_range_written = false;
        }
    }

    /// Forgets the ambient visibility accumulated over frames
    /// ([`crate::settings::AoSettings::temporal`]) and the visible depth
    /// range the cascades are fitted to: the next frame starts afresh, as
    /// after a camera cut the application knows of. (Pixels whose surface
    /// the previous frame did not see start afresh anyway.)
    pub fn reset_temporal_history(&mut self) {
        self.ao_history.invalidate();
        self.shadow_history.invalidate();
        self.forget_visible_range();
    }

    /// What the shadow planner decided for the last frame.
    pub fn shadow_stats(&self) -> &ShadowStats {
        &self.shadow_stats
    }

    /// What the last frame's G-buffer drew. With device culling the counts
    /// (clusters and triangles drawn, outside, facing away, hidden) are read
    /// back once that frame has finished: after [`Self::read_capture`] (or
    /// a capture) or [`Self::finish`]; until then they are those of the
    /// latest finished frame.
    pub fn geometry_stats(&self) -> GeometryStats {
        self.geometry_stats
    }

    /// Makes sure slot `slot_index` has a host buffer of the right size for
    /// every capture target (before the graph borrows the slot); the ambient
    /// visibility is in `ambient_format`.
    fn prepare_readbacks(
        &mut self,
        slot_index: usize,
        captures: &[CaptureTarget],
        (w, h): (u32, u32),
        ambient_format: vk::Format,
    ) -> Result<(), PassesError> {
        let layers = (self.lights.len() as u32).div_ceil(4).max(1);
        let slot = &mut self.slots[slot_index];
        for &target in captures {
            let (format, layers) = match target {
                CaptureTarget::Display => (tonemap::OUTPUT_FORMAT, 1),
                CaptureTarget::Depth => (gbuffer::DEPTH_FORMAT, 1),
                CaptureTarget::Normal => (gbuffer::NORMAL_FORMAT, 1),
                CaptureTarget::ShadowMask => (shadow::resolve::MASK_FORMAT, layers),
                CaptureTarget::AmbientVisibility => (ambient_format, 1),
                CaptureTarget::SsdoIrradiance => (crate::ao::IRRADIANCE_FORMAT, 1),
                CaptureTarget::Motion => (gbuffer::MOTION_FORMAT, 1),
            };
            let bytes = capture_bytes(format, w, h, layers);
            if slot
                .readbacks
                .iter()
                .any(|(t, b)| *t == target && b.size() == bytes)
            {
                continue;
            }
            slot.readbacks.retain(|(t, _)| *t != target);
            let name = format!("capture {target:?} (slot {slot_index})");
            let buffer = Buffer::new(
                &self.gpu,
                &name,
                bytes,
                vk::BufferUsageFlags::TRANSFER_DST,
                Memory::GpuToCpu,
            )?;
            slot.readbacks.push((target, buffer));
        }
        Ok(())
    }

    /// Waits for a frame and returns what it captured.
    pub fn read_capture(&mut self, submission: Submission) -> Result<FrameCapture, PassesError> {
        self.executor.wait(submission)?;
        let index = submission.slot;
        self.collect_cull_counts(index)?;
        let mut out = self.slot_captures[index].clone();
        if self.slot_targets[index].is_empty() {
            return Err(PassesError::NoCapture);
        }
        for target in &self.slot_targets[index] {
            if let Some((_, buffer)) = self.slots[index]
                .readbacks
                .iter()
                .find(|(t, _)| t == target)
            {
                let bytes = penumbra_device::transfer::read_mapped(buffer)?;
                decode(*target, &bytes, (out.width, out.height), &mut out);
            }
        }
        Ok(out)
    }

    /// Renders one frame and reads the display image back.
    pub fn capture(
        &mut self,
        camera: &Camera,
        settings: &RenderSettings,
    ) -> Result<Capture, PassesError> {
        let frame = self.capture_frame(camera, settings, &[CaptureTarget::Display])?;
        frame.display_capture().ok_or(PassesError::NoCapture)
    }

    /// Renders one frame and reads back `targets`.
    pub fn capture_frame(
        &mut self,
        camera: &Camera,
        settings: &RenderSettings,
        targets: &[CaptureTarget],
    ) -> Result<FrameCapture, PassesError> {
        let submission = self.render(camera, settings, targets)?;
        self.read_capture(submission)
    }

    /// Waits for all frames and collects their timings.
    pub fn finish(&mut self) -> Result<(), PassesError> {
        self.executor.finish()?;
        if let Some(slot) = self.latest_cull_slot {
            self.collect_cull_counts(slot)?;
        }
        Ok(())
    }
}
