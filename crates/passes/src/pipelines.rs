//! Shader variants and the pipelines built from them.
//!
//! A variant is (file, defines): settings choose a variant, never a copied
//! shader. Every pipeline a renderer can use is built up front by
//! [`PipelineSet`], so a frame never compiles and a benchmark can report
//! compile time on its own.

use crate::PassesError;
use penumbra_device::ash::vk;
use penumbra_device::pipeline::{compute_pipeline, graphics_pipeline, GraphicsDesc};
use penumbra_device::{
    Gpu, Pipeline, PipelineCache, PipelineLayout, ShaderCompiler, ShaderSources, ShaderStage,
};
use std::collections::HashMap;
use std::sync::Arc;
use std::time::Instant;

include!(concat!(env!("OUT_DIR"), "/shader_files.rs"));

/// The shader table embedded in the library; `PENUMBRA_SHADER_DIR` reads
/// files from that folder first, so shader edits apply without rebuilding.
pub fn shader_sources() -> ShaderSources {
    let sources = ShaderSources::embedded(SHADER_FILES);
    match std::env::var_os("PENUMBRA_SHADER_DIR").filter(|d| !d.is_empty()) {
        Some(dir) => sources.with_override_dir(dir),
        None => sources,
    }
}

/// One shader variant: a file of shaders/ and its defines.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct ShaderVariant {
    /// Path relative to shaders/.
    pub file: &'static str,
    /// `NAME=VALUE` defines, in a fixed order.
    pub defines: Vec<(String, String)>,
}

impl ShaderVariant {
    /// A variant of `file` with `defines`.
    pub fn new(file: &'static str, defines: &[(&str, &str)]) -> Self {
        Self {
            file,
            defines: defines
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect(),
        }
    }

    /// The defines as the shader compiler takes them.
    pub(crate) fn define_refs(&self) -> Vec<(&str, &str)> {
        self.defines
            .iter()
            .map(|(k, v)| (k.as_str(), v.as_str()))
            .collect()
    }

    /// `file[NAME=VALUE ...]`, for errors and reports.
    pub fn label(&self) -> String {
        let defines: Vec<String> = self
            .defines
            .iter()
            .map(|(k, v)| format!("{k}={v}"))
            .collect();
        format!("{}[{}]", self.file, defines.join(" "))
    }
}

/// One step of building a [`PipelineSet`], for a progress display (the
/// library draws nothing; a program decides what to show).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BuildEvent<'a> {
    /// About to build the pipeline of `label` (`file[defines]`); `cached`
    /// is false when glslang must compile one of its shaders, the slow
    /// work of a first run (or of a run without caches).
    Building {
        /// The variant's label.
        label: &'a str,
        /// Whether every shader of it comes from a cache.
        cached: bool,
    },
    /// Built the pipeline of `label`.
    Built {
        /// The variant's label.
        label: &'a str,
        /// Pipelines in the set now.
        pipelines: usize,
        /// Milliseconds this one took (compiles included).
        ms: f64,
    },
}

/// Receives every [`BuildEvent`] of a set (see [`PipelineSet::set_progress`]).
pub type ProgressHook = Box<dyn FnMut(&BuildEvent<'_>) + Send>;

/// All pipelines of a renderer, by variant.
pub struct PipelineSet {
    gpu: Gpu,
    compiler: ShaderCompiler,
    cache: PipelineCache,
    pipelines: HashMap<ShaderVariant, Pipeline>,
    compile_ms: f64,
    progress: Option<ProgressHook>,
}

impl PipelineSet {
    /// The device the pipelines are built for.
    pub fn gpu(&self) -> &Gpu {
        &self.gpu
    }

    /// An empty set with the embedded shaders and the on-disk caches.
    pub fn new(gpu: &Gpu) -> Result<Self, PassesError> {
        let cache_dir = penumbra_device::shader::default_cache_dir();
        Ok(Self {
            gpu: gpu.clone(),
            compiler: ShaderCompiler::new(shader_sources(), cache_dir.clone())?,
            cache: PipelineCache::new(gpu, cache_dir)?,
            pipelines: HashMap::new(),
            compile_ms: 0.0,
            progress: None,
        })
    }

    /// Sends every later build step to `hook` (`None`: nobody listens).
    pub fn set_progress(&mut self, hook: Option<ProgressHook>) {
        self.progress = hook;
    }

    /// Reports that `variant` is about to be built from `stages`.
    fn building(
        &mut self,
        variant: &ShaderVariant,
        stages: &[ShaderStage],
    ) -> Result<(), PassesError> {
        let Some(hook) = self.progress.as_mut() else {
            return Ok(());
        };
        let defines = variant.define_refs();
        let mut cached = true;
        for &stage in stages {
            cached &= self.compiler.is_cached(variant.file, stage, &defines)?;
        }
        hook(&BuildEvent::Building {
            label: &variant.label(),
            cached,
        });
        Ok(())
    }

    /// Adds a built pipeline, counts its time and reports it.
    fn built(&mut self, variant: ShaderVariant, pipeline: Pipeline, start: Instant) {
        let ms = start.elapsed().as_secs_f64() * 1e3;
        self.compile_ms += ms;
        let label = self.progress.is_some().then(|| variant.label());
        self.pipelines.insert(variant, pipeline);
        if let (Some(hook), Some(label)) = (self.progress.as_mut(), label) {
            hook(&BuildEvent::Built {
                label: &label,
                pipelines: self.pipelines.len(),
                ms,
            });
        }
    }

    /// Compiles a vertex+fragment variant and builds its pipeline with the
    /// description `desc` makes from the SPIR-V.
    pub fn add_graphics(
        &mut self,
        variant: ShaderVariant,
        layout: &Arc<PipelineLayout>,
        desc: impl for<'s> FnOnce(&'s [u32], &'s [u32]) -> GraphicsDesc<'s>,
    ) -> Result<(), PassesError> {
        if self.pipelines.contains_key(&variant) {
            return Ok(());
        }
        self.building(&variant, &[ShaderStage::Vertex, ShaderStage::Fragment])?;
        let start = Instant::now();
        let defines = variant.define_refs();
        let vs = self
            .compiler
            .compile(variant.file, ShaderStage::Vertex, &defines)?;
        let fs = self
            .compiler
            .compile(variant.file, ShaderStage::Fragment, &defines)?;
        let pipeline = graphics_pipeline(
            &self.gpu,
            &self.cache,
            &variant.label(),
            layout,
            &desc(&vs, &fs),
        )?;
        self.built(variant, pipeline, start);
        Ok(())
    }

    /// Compiles a vertex-only variant (depth-only passes).
    pub fn add_depth_only(
        &mut self,
        variant: ShaderVariant,
        layout: &Arc<PipelineLayout>,
        desc: impl FnOnce(&[u32]) -> GraphicsDesc<'_>,
    ) -> Result<(), PassesError> {
        if self.pipelines.contains_key(&variant) {
            return Ok(());
        }
        self.building(&variant, &[ShaderStage::Vertex])?;
        let start = Instant::now();
        let vs =
            self.compiler
                .compile(variant.file, ShaderStage::Vertex, &variant.define_refs())?;
        let pipeline =
            graphics_pipeline(&self.gpu, &self.cache, &variant.label(), layout, &desc(&vs))?;
        self.built(variant, pipeline, start);
        Ok(())
    }

    /// Compiles a compute variant.
    pub fn add_compute(
        &mut self,
        variant: ShaderVariant,
        layout: &Arc<PipelineLayout>,
    ) -> Result<(), PassesError> {
        if self.pipelines.contains_key(&variant) {
            return Ok(());
        }
        self.building(&variant, &[ShaderStage::Compute])?;
        let start = Instant::now();
        let cs =
            self.compiler
                .compile(variant.file, ShaderStage::Compute, &variant.define_refs())?;
        let pipeline = compute_pipeline(&self.gpu, &self.cache, &variant.label(), layout, &cs)?;
        self.built(variant, pipeline, start);
        Ok(())
    }

    /// The pipeline of a variant built earlier.
    pub fn get(&self, variant: &ShaderVariant) -> Result<&Pipeline, PassesError> {
        self.pipelines
            .get(variant)
            .ok_or_else(|| PassesError::MissingPipeline(variant.label()))
    }

    /// The pipeline of a variant built earlier and a new set 0 of its
    /// layout from `arena`, for a pass to write and bind.
    pub fn with_set(
        &self,
        variant: &ShaderVariant,
        arena: &std::cell::RefCell<penumbra_device::DescriptorArena>,
    ) -> Result<(&Pipeline, vk::DescriptorSet), PassesError> {
        let pipeline = self.get(variant)?;
        let set = arena
            .borrow_mut()
            .allocate(pipeline.layout().set_layouts()[0])?;
        Ok((pipeline, set))
    }

    /// Number of pipelines.
    pub fn len(&self) -> usize {
        self.pipelines.len()
    }

    /// Whether no pipeline was built.
    pub fn is_empty(&self) -> bool {
        self.pipelines.is_empty()
    }

    /// Milliseconds spent compiling shaders and building pipelines.
    pub fn compile_ms(&self) -> f64 {
        self.compile_ms
    }

    /// Shader compile statistics (compiles and cache hits).
    pub fn shader_stats(&self) -> penumbra_device::shader::CompileStats {
        self.compiler.stats()
    }
}

/// The layout of a compute pass: one set whose bindings 0, 1, … are one
/// descriptor each of `types`, and `push_bytes` of push constants.
pub fn compute_layout(
    gpu: &Gpu,
    name: &str,
    types: &[vk::DescriptorType],
    push_bytes: u32,
) -> Result<Arc<PipelineLayout>, PassesError> {
    let bindings: Vec<_> = types
        .iter()
        .enumerate()
        .map(|(i, &ty)| binding(i as u32, ty, vk::ShaderStageFlags::COMPUTE))
        .collect();
    Ok(Arc::new(PipelineLayout::new(
        gpu,
        name,
        &[&bindings],
        push_bytes,
    )?))
}

/// Descriptor set layout binding helper: `count` descriptors of `ty` visible to `stages`.
pub fn binding(
    binding: u32,
    ty: vk::DescriptorType,
    stages: vk::ShaderStageFlags,
) -> vk::DescriptorSetLayoutBinding<'static> {
    vk::DescriptorSetLayoutBinding::default()
        .binding(binding)
        .descriptor_type(ty)
        .descriptor_count(1)
        .stage_flags(stages)
}
