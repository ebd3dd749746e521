//! Pipelines: layouts, graphics pipelines for dynamic rendering, compute
//! pipelines, and a pipeline cache persisted to disk.

use crate::error::{Result, VkResultExt};
use crate::gpu::{Garbage, Gpu, Shared};
use ash::vk;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// A `VkPipelineCache` loaded from and saved to a file.
pub struct PipelineCache {
    shared: Arc<Shared>,
    raw: vk::PipelineCache,
    path: Option<PathBuf>,
    /// Names of the pipelines built with this cache, kept beside the file
    /// (`.txt`): the driver's data is opaque, so this is how a report can
    /// say how many pipelines the cache holds.
    names: Mutex<BTreeSet<String>>,
}

/// One pipeline cache file found in a cache folder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StoredPipelineCache {
    /// The file (`pipelines-<device>.bin`).
    pub path: PathBuf,
    /// Its size.
    pub bytes: u64,
    /// Pipelines recorded as built with it (from the name list beside it).
    pub pipelines: usize,
}

/// The pipeline cache files under `dir` (one per device), sorted by path;
/// empty when the folder does not exist.
pub fn stored_pipeline_caches(dir: &Path) -> Vec<StoredPipelineCache> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut found: Vec<StoredPipelineCache> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.extension().is_some_and(|x| x == "bin")
                && p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.starts_with("pipelines-"))
        })
        .map(|path| StoredPipelineCache {
            bytes: std::fs::metadata(&path).map_or(0, |m| m.len()),
            pipelines: read_names(&names_path(&path)).len(),
            path,
        })
        .collect();
    found.sort_by(|a, b| a.path.cmp(&b.path));
    found
}

fn names_path(cache_file: &Path) -> PathBuf {
    cache_file.with_extension("txt")
}

fn read_names(path: &Path) -> BTreeSet<String> {
    std::fs::read_to_string(path)
        .map(|t| {
            t.lines()
                .filter(|l| !l.is_empty())
                .map(str::to_string)
                .collect()
        })
        .unwrap_or_default()
}

impl PipelineCache {
    /// Opens the cache stored under `dir` (or an empty one). Data written by
    /// another driver or device is rejected by the driver's header check and
    /// replaced, so a stale file is harmless.
    pub fn new(gpu: &Gpu, dir: Option<PathBuf>) -> Result<Self> {
        let info = gpu.info();
        let file_name = format!(
            "pipelines-{}.bin",
            info.name
                .chars()
                .filter(|c| c.is_ascii_alphanumeric())
                .collect::<String>()
        );
        let path = dir.map(|d| d.join(file_name));
        let data = path
            .as_ref()
            .and_then(|p| std::fs::read(p).ok())
            .unwrap_or_default();
        // SAFETY: the device is alive while `gpu` is; the create info borrows `bytes` for the
        // call, and the driver validates initial data against its own header (size, vendor,
        // device, UUID) and ignores data it does not recognise.
        let create = |bytes: &[u8]| unsafe {
            gpu.device().create_pipeline_cache(
                &vk::PipelineCacheCreateInfo::default().initial_data(bytes),
                None,
            )
        };
        let raw = match create(&data) {
            Ok(c) => c,
            Err(_) => create(&[]).vk("vkCreatePipelineCache", "pipeline cache")?,
        };
        gpu.set_name(raw, "pipeline cache");
        let names = path
            .as_ref()
            .map(|p| read_names(&names_path(p)))
            .unwrap_or_default();
        Ok(Self {
            shared: gpu.shared.clone(),
            raw,
            path,
            names: Mutex::new(names),
        })
    }

    /// Records that the pipeline `name` was built with this cache.
    fn note(&self, name: &str) {
        self.names
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .insert(name.to_string());
    }

    /// The Vulkan handle.
    pub fn raw(&self) -> vk::PipelineCache {
        self.raw
    }

    /// Writes the cache to disk (also done on drop).
    pub fn save(&self) -> Result<()> {
        let Some(path) = &self.path else {
            return Ok(());
        };
        // SAFETY: `self.raw` is our cache, alive until `Drop`; ash sizes the returned vector with
        // the two-call idiom.
        let data = unsafe { self.shared.device.get_pipeline_cache_data(self.raw) }
            .vk("vkGetPipelineCacheData", "pipeline cache")?;
        let io = |source| crate::DeviceError::Io {
            path: path.display().to_string(),
            source,
        };
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let tmp = path.with_extension(format!("tmp{}", std::process::id()));
        std::fs::write(&tmp, data).map_err(io)?;
        std::fs::rename(&tmp, path).map_err(io)?;
        let mut list = String::new();
        for name in self.names.lock().unwrap_or_else(|e| e.into_inner()).iter() {
            list.push_str(name);
            list.push('\n');
        }
        let names = names_path(path);
        let tmp = names.with_extension(format!("txt.tmp{}", std::process::id()));
        std::fs::write(&tmp, list).map_err(io)?;
        std::fs::rename(&tmp, &names).map_err(io)
    }
}

impl Drop for PipelineCache {
    fn drop(&mut self) {
        if let Err(e) = self.save() {
            tracing::warn!("pipeline cache not saved: {e}");
        }
        // SAFETY: `self.raw` is ours and destroyed once; pipeline creation only uses a cache
        // during the call, so no pipeline depends on it afterwards.
        unsafe { self.shared.device.destroy_pipeline_cache(self.raw, None) };
    }
}

/// Descriptor set layouts and push constants shared by the pipelines of a pass.
pub struct PipelineLayout {
    shared: Arc<Shared>,
    raw: vk::PipelineLayout,
    sets: Vec<vk::DescriptorSetLayout>,
    push_constant_bytes: u32,
}

impl PipelineLayout {
    /// One descriptor set layout per entry of `sets`, and `push_constant_bytes`
    /// of push constants visible to all stages.
    pub fn new(
        gpu: &Gpu,
        name: &str,
        sets: &[&[vk::DescriptorSetLayoutBinding<'_>]],
        push_constant_bytes: u32,
    ) -> Result<Self> {
        let d = gpu.device();
        let mut layouts = Vec::new();
        for (i, bindings) in sets.iter().enumerate() {
            // SAFETY: the device is alive while `gpu` is; the create info borrows `bindings` for
            // the call.
            let created = unsafe {
                d.create_descriptor_set_layout(
                    &vk::DescriptorSetLayoutCreateInfo::default().bindings(bindings),
                    None,
                )
            };
            match created {
                Ok(l) => {
                    gpu.set_name(l, &format!("{name}.set{i}"));
                    layouts.push(l);
                }
                Err(e) => {
                    for l in layouts {
                        gpu.shared.defer_destroy(Garbage::DescriptorSetLayout(l));
                    }
                    return Err(e).vk("vkCreateDescriptorSetLayout", name);
                }
            }
        }
        let ranges = [vk::PushConstantRange {
            stage_flags: vk::ShaderStageFlags::ALL,
            offset: 0,
            size: push_constant_bytes,
        }];
        let mut info = vk::PipelineLayoutCreateInfo::default().set_layouts(&layouts);
        if push_constant_bytes > 0 {
            info = info.push_constant_ranges(&ranges);
        }
        // SAFETY: `info` borrows `layouts`, all created just above on this device, and `ranges`;
        // both outlive the call.
        let raw = match unsafe { d.create_pipeline_layout(&info, None) } {
            Ok(l) => l,
            Err(e) => {
                for l in layouts {
                    gpu.shared.defer_destroy(Garbage::DescriptorSetLayout(l));
                }
                return Err(e).vk("vkCreatePipelineLayout", name);
            }
        };
        gpu.set_name(raw, name);
        Ok(Self {
            shared: gpu.shared.clone(),
            raw,
            sets: layouts,
            push_constant_bytes,
        })
    }

    /// The Vulkan handle.
    pub fn raw(&self) -> vk::PipelineLayout {
        self.raw
    }

    /// The descriptor set layouts, by set index.
    pub fn set_layouts(&self) -> &[vk::DescriptorSetLayout] {
        &self.sets
    }

    /// Bytes of push constants.
    pub fn push_constant_bytes(&self) -> u32 {
        self.push_constant_bytes
    }
}

impl Drop for PipelineLayout {
    fn drop(&mut self) {
        self.shared.defer_destroy(Garbage::PipelineLayout(self.raw));
        for l in self.sets.drain(..) {
            self.shared.defer_destroy(Garbage::DescriptorSetLayout(l));
        }
    }
}

/// A compiled pipeline with the layout it was built against.
pub struct Pipeline {
    shared: Arc<Shared>,
    raw: vk::Pipeline,
    layout: Arc<PipelineLayout>,
    bind_point: vk::PipelineBindPoint,
}

impl Pipeline {
    /// The Vulkan handle.
    pub fn raw(&self) -> vk::Pipeline {
        self.raw
    }

    /// The layout.
    pub fn layout(&self) -> &Arc<PipelineLayout> {
        &self.layout
    }

    /// Graphics or compute.
    pub fn bind_point(&self) -> vk::PipelineBindPoint {
        self.bind_point
    }

    /// Binds the pipeline in `cmd`, which must be a command buffer of this
    /// device in the recording state (as for every recording helper here).
    pub fn bind(&self, device: &ash::Device, cmd: vk::CommandBuffer) {
        // SAFETY: the caller records into `cmd`, a command buffer of `device` in the recording
        // state (the contract of every recording helper here: the frame executor and `run_once`
        // hand out only such buffers); the pipeline is alive while `self` is, and its destruction
        // is deferred until the GPU has finished with it.
        unsafe { device.cmd_bind_pipeline(cmd, self.bind_point, self.raw) };
    }

    /// Pushes `data` as push constants at offset 0.
    ///
    /// # Panics
    /// When `data` is empty, not a multiple of 4 bytes or longer than the
    /// layout's push constants: the driver would copy past its storage.
    pub fn push_constants(&self, device: &ash::Device, cmd: vk::CommandBuffer, data: &[u8]) {
        assert!(
            !data.is_empty()
                && data.len().is_multiple_of(4)
                && data.len() as u64 <= u64::from(self.layout.push_constant_bytes()),
            "{} bytes of push constants for a layout of {}",
            data.len(),
            self.layout.push_constant_bytes()
        );
        // SAFETY: the caller records into `cmd`, a command buffer of `device` in the recording
        // state (the contract of every recording helper here: the frame executor and `run_once`
        // hand out only such buffers); the push range of `self.layout` covers all stages from
        // offset 0, and the assert above keeps `data` within it and a multiple of 4 bytes.
        unsafe {
            device.cmd_push_constants(cmd, self.layout.raw(), vk::ShaderStageFlags::ALL, 0, data)
        };
    }

    /// Binds descriptor sets starting at set 0; `cmd` must be recording and
    /// the sets allocated from [`PipelineLayout::set_layouts`] of this layout.
    pub fn bind_sets(
        &self,
        device: &ash::Device,
        cmd: vk::CommandBuffer,
        sets: &[vk::DescriptorSet],
    ) {
        // SAFETY: the caller records into `cmd`, a command buffer of `device` in the recording
        // state (the contract of every recording helper here: the frame executor and `run_once`
        // hand out only such buffers); the sets must match `self.layout`'s set layouts (the caller
        // allocated them from `self.layout().set_layouts()`).
        unsafe {
            device.cmd_bind_descriptor_sets(cmd, self.bind_point, self.layout.raw(), 0, sets, &[])
        };
    }
}

impl Drop for Pipeline {
    fn drop(&mut self) {
        self.shared.defer_destroy(Garbage::Pipeline(self.raw));
    }
}

/// Fixed-function state of a graphics pipeline for dynamic rendering.
/// Viewport, scissor and depth bias are dynamic state.
#[derive(Debug, Clone)]
pub struct GraphicsDesc<'a> {
    /// Vertex shader SPIR-V.
    pub vertex: &'a [u32],
    /// Fragment shader SPIR-V; `None` for depth-only passes.
    pub fragment: Option<&'a [u32]>,
    /// Vertex buffer bindings.
    pub vertex_bindings: Vec<vk::VertexInputBindingDescription>,
    /// Vertex attributes.
    pub vertex_attributes: Vec<vk::VertexInputAttributeDescription>,
    /// Colour attachment formats.
    pub color_formats: Vec<vk::Format>,
    /// Depth attachment format.
    pub depth_format: Option<vk::Format>,
    /// Depth test on.
    pub depth_test: bool,
    /// Depth writes on.
    pub depth_write: bool,
    /// Depth comparison.
    pub depth_compare: vk::CompareOp,
    /// Clamp depth instead of clipping (shadow casters behind the near plane).
    pub depth_clamp: bool,
    /// Enables dynamic depth bias (`vkCmdSetDepthBias`).
    pub depth_bias: bool,
    /// Face culling.
    pub cull_mode: vk::CullModeFlags,
    /// Winding of front faces.
    pub front_face: vk::FrontFace,
}

impl<'a> GraphicsDesc<'a> {
    /// A full-screen-triangle style pipeline: no vertex input, no depth, one colour target.
    pub fn fullscreen(vertex: &'a [u32], fragment: &'a [u32], color: vk::Format) -> Self {
        Self {
            vertex,
            fragment: Some(fragment),
            vertex_bindings: vec![],
            vertex_attributes: vec![],
            color_formats: vec![color],
            depth_format: None,
            depth_test: false,
            depth_write: false,
            depth_compare: vk::CompareOp::ALWAYS,
            depth_clamp: false,
            depth_bias: false,
            cull_mode: vk::CullModeFlags::NONE,
            front_face: vk::FrontFace::COUNTER_CLOCKWISE,
        }
    }
}

fn module(gpu: &Gpu, code: &[u32], name: &str) -> Result<vk::ShaderModule> {
    // SAFETY: the device is alive while `gpu` is; `code` is SPIR-V from the shader compiler (every
    // caller passes `ShaderCompiler` output), and the create info borrows it for the call.
    unsafe {
        gpu.device()
            .create_shader_module(&vk::ShaderModuleCreateInfo::default().code(code), None)
    }
    .vk("vkCreateShaderModule", name)
}

/// Builds a graphics pipeline for dynamic rendering.
pub fn graphics_pipeline(
    gpu: &Gpu,
    cache: &PipelineCache,
    name: &str,
    layout: &Arc<PipelineLayout>,
    desc: &GraphicsDesc<'_>,
) -> Result<Pipeline> {
    let d = gpu.device();
    let vs = module(gpu, desc.vertex, name)?;
    let fs = match desc.fragment.map(|f| module(gpu, f, name)).transpose() {
        Ok(f) => f,
        Err(e) => {
            // SAFETY: `vs` was created just above and no pipeline uses it yet.
            unsafe { d.destroy_shader_module(vs, None) };
            return Err(e);
        }
    };
    let mut stages = vec![vk::PipelineShaderStageCreateInfo::default()
        .stage(vk::ShaderStageFlags::VERTEX)
        .module(vs)
        .name(c"main")];
    if let Some(fs) = fs {
        stages.push(
            vk::PipelineShaderStageCreateInfo::default()
                .stage(vk::ShaderStageFlags::FRAGMENT)
                .module(fs)
                .name(c"main"),
        );
    }
    let vertex_input = vk::PipelineVertexInputStateCreateInfo::default()
        .vertex_binding_descriptions(&desc.vertex_bindings)
        .vertex_attribute_descriptions(&desc.vertex_attributes);
    let assembly = vk::PipelineInputAssemblyStateCreateInfo::default()
        .topology(vk::PrimitiveTopology::TRIANGLE_LIST);
    let viewport = vk::PipelineViewportStateCreateInfo::default()
        .viewport_count(1)
        .scissor_count(1);
    let raster = vk::PipelineRasterizationStateCreateInfo::default()
        .polygon_mode(vk::PolygonMode::FILL)
        .cull_mode(desc.cull_mode)
        .front_face(desc.front_face)
        .depth_clamp_enable(desc.depth_clamp && gpu.info().features.depth_clamp)
        .depth_bias_enable(desc.depth_bias)
        .line_width(1.0);
    let multisample = vk::PipelineMultisampleStateCreateInfo::default()
        .rasterization_samples(vk::SampleCountFlags::TYPE_1);
    let depth = vk::PipelineDepthStencilStateCreateInfo::default()
        .depth_test_enable(desc.depth_test)
        .depth_write_enable(desc.depth_write)
        .depth_compare_op(desc.depth_compare);
    let blend_attachments: Vec<_> = desc
        .color_formats
        .iter()
        .map(|_| {
            vk::PipelineColorBlendAttachmentState::default()
                .color_write_mask(vk::ColorComponentFlags::RGBA)
        })
        .collect();
    let blend = vk::PipelineColorBlendStateCreateInfo::default().attachments(&blend_attachments);
    let mut dynamic_states = vec![vk::DynamicState::VIEWPORT, vk::DynamicState::SCISSOR];
    if desc.depth_bias {
        dynamic_states.push(vk::DynamicState::DEPTH_BIAS);
    }
    let dynamic = vk::PipelineDynamicStateCreateInfo::default().dynamic_states(&dynamic_states);
    let mut rendering = vk::PipelineRenderingCreateInfo::default()
        .color_attachment_formats(&desc.color_formats)
        .depth_attachment_format(desc.depth_format.unwrap_or(vk::Format::UNDEFINED));
    let info = vk::GraphicsPipelineCreateInfo::default()
        .stages(&stages)
        .vertex_input_state(&vertex_input)
        .input_assembly_state(&assembly)
        .viewport_state(&viewport)
        .rasterization_state(&raster)
        .multisample_state(&multisample)
        .depth_stencil_state(&depth)
        .color_blend_state(&blend)
        .dynamic_state(&dynamic)
        .layout(layout.raw())
        .push_next(&mut rendering);
    // SAFETY: `info` and everything it points to (stages, state structs, `rendering`) are locals
    // alive for the call; the modules and `layout` are alive; the create info asks only for state
    // the device has: dynamic rendering (required), depth clamp only where the device has it.
    let result = unsafe { d.create_graphics_pipelines(cache.raw(), &[info], None) };
    // SAFETY: pipeline creation has returned, and a pipeline does not need its shader modules
    // afterwards; each module is destroyed once.
    unsafe {
        d.destroy_shader_module(vs, None);
        if let Some(fs) = fs {
            d.destroy_shader_module(fs, None);
        }
    }
    let raw = result
        .map_err(|(_, e)| e)
        .vk("vkCreateGraphicsPipelines", name)?[0];
    gpu.set_name(raw, name);
    cache.note(name);
    Ok(Pipeline {
        shared: gpu.shared.clone(),
        raw,
        layout: layout.clone(),
        bind_point: vk::PipelineBindPoint::GRAPHICS,
    })
}

/// Builds a compute pipeline.
pub fn compute_pipeline(
    gpu: &Gpu,
    cache: &PipelineCache,
    name: &str,
    layout: &Arc<PipelineLayout>,
    code: &[u32],
) -> Result<Pipeline> {
    let d = gpu.device();
    let cs = module(gpu, code, name)?;
    let stage = vk::PipelineShaderStageCreateInfo::default()
        .stage(vk::ShaderStageFlags::COMPUTE)
        .module(cs)
        .name(c"main");
    let info = vk::ComputePipelineCreateInfo::default()
        .stage(stage)
        .layout(layout.raw());
    // SAFETY: `info` borrows `stage`, alive for the call; `cs` and `layout` are alive.
    let result = unsafe { d.create_compute_pipelines(cache.raw(), &[info], None) };
    // SAFETY: pipeline creation has returned, and a pipeline does not need its shader module
    // afterwards.
    unsafe { d.destroy_shader_module(cs, None) };
    let raw = result
        .map_err(|(_, e)| e)
        .vk("vkCreateComputePipelines", name)?[0];
    gpu.set_name(raw, name);
    cache.note(name);
    Ok(Pipeline {
        shared: gpu.shared.clone(),
        raw,
        layout: layout.clone(),
        bind_point: vk::PipelineBindPoint::COMPUTE,
    })
}
