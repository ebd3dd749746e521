//! GLSL to SPIR-V with shaderc.
//!
//! Sources live in a [`ShaderSources`] table (embedded in the binary, so it
//! runs from any directory, optionally overridden from a directory on disk
//! while developing). `#include "x.glsl"` resolves against the including
//! file's folder, then the root. Variants are preprocessor defines. SPIR-V is
//! cached in memory and on disk, keyed by the stage, the defines and the
//! contents of the root file and every file it includes.

use crate::error::{DeviceError, Result};
use sha2::{Digest, Sha256};
use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// A shader stage.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ShaderStage {
    /// Vertex shader.
    Vertex,
    /// Fragment shader.
    Fragment,
    /// Compute shader.
    Compute,
}

impl ShaderStage {
    fn kind(self) -> shaderc::ShaderKind {
        match self {
            ShaderStage::Vertex => shaderc::ShaderKind::Vertex,
            ShaderStage::Fragment => shaderc::ShaderKind::Fragment,
            ShaderStage::Compute => shaderc::ShaderKind::Compute,
        }
    }

    /// Lower-case name, also defined as `STAGE_<NAME>` in the shader.
    pub fn name(self) -> &'static str {
        match self {
            ShaderStage::Vertex => "vertex",
            ShaderStage::Fragment => "fragment",
            ShaderStage::Compute => "compute",
        }
    }

    /// The matching Vulkan stage flag.
    pub fn flags(self) -> ash::vk::ShaderStageFlags {
        match self {
            ShaderStage::Vertex => ash::vk::ShaderStageFlags::VERTEX,
            ShaderStage::Fragment => ash::vk::ShaderStageFlags::FRAGMENT,
            ShaderStage::Compute => ash::vk::ShaderStageFlags::COMPUTE,
        }
    }
}

/// The shader files the compiler may read, by path relative to the shader root.
#[derive(Debug, Clone, Default)]
pub struct ShaderSources {
    embedded: HashMap<String, &'static str>,
    extra: HashMap<String, String>,
    override_dir: Option<PathBuf>,
}

impl ShaderSources {
    /// A table of embedded files: `(relative path, contents)`.
    pub fn embedded(files: &[(&'static str, &'static str)]) -> Self {
        Self {
            embedded: files.iter().map(|&(k, v)| (k.to_string(), v)).collect(),
            ..Self::default()
        }
    }

    /// Adds or replaces one file (used by tests and for generated code).
    pub fn insert(&mut self, path: &str, contents: impl Into<String>) {
        self.extra.insert(path.to_string(), contents.into());
    }

    /// Reads files from `dir` first, falling back to the embedded copies, so
    /// shader edits take effect without rebuilding the binary.
    pub fn with_override_dir(mut self, dir: impl Into<PathBuf>) -> Self {
        self.override_dir = Some(dir.into());
        self
    }

    /// The contents of `path`, if known.
    pub fn get(&self, path: &str) -> Option<String> {
        if let Some(dir) = &self.override_dir {
            if let Ok(text) = std::fs::read_to_string(dir.join(path)) {
                return Some(text);
            }
        }
        self.extra
            .get(path)
            .cloned()
            .or_else(|| self.embedded.get(path).map(|s| s.to_string()))
    }

    /// Resolves an include named in `from` to a source path.
    fn resolve(&self, name: &str, from: &str) -> Option<(String, String)> {
        let dir = Path::new(from)
            .parent()
            .map(|p| p.to_string_lossy().into_owned())
            .unwrap_or_default();
        let relative = if dir.is_empty() {
            name.to_string()
        } else {
            format!("{dir}/{name}")
        };
        [relative, name.to_string()]
            .into_iter()
            .find_map(|p| self.get(&p).map(|text| (p, text)))
    }
}

/// Finds the `#include "..."` names in a source text.
fn includes_of(text: &str) -> Vec<String> {
    text.lines()
        .filter_map(|line| {
            let rest = line
                .trim_start()
                .strip_prefix('#')?
                .trim_start()
                .strip_prefix("include")?;
            let rest = rest.trim_start().strip_prefix('"')?;
            rest.split('"').next().map(str::to_string)
        })
        .collect()
}

/// Compilation statistics.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CompileStats {
    /// Variants compiled by glslang.
    pub compiled: u32,
    /// Variants served from the in-memory cache.
    pub memory_hits: u32,
    /// Variants served from the disk cache.
    pub disk_hits: u32,
}

/// Compiles GLSL variants to SPIR-V, with in-memory and on-disk caches.
pub struct ShaderCompiler {
    compiler: shaderc::Compiler,
    sources: ShaderSources,
    disk_cache: Option<PathBuf>,
    memory: Mutex<HashMap<[u8; 32], Arc<[u32]>>>,
    stats: Mutex<CompileStats>,
}

impl std::fmt::Debug for ShaderCompiler {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ShaderCompiler")
            .field("disk_cache", &self.disk_cache)
            .finish()
    }
}

/// Whether `PENUMBRA_NO_CACHE` is set (to anything but empty or `0`): the
/// on-disk caches are bypassed, so a run times the cold start.
pub fn caches_disabled() -> bool {
    std::env::var_os("PENUMBRA_NO_CACHE").is_some_and(|v| !v.is_empty() && v != "0")
}

/// The default folder for on-disk caches: `$PENUMBRA_CACHE_DIR`, else
/// `$XDG_CACHE_HOME/penumbra`, else `$HOME/.cache/penumbra`; `None` when
/// [`caches_disabled`].
pub fn default_cache_dir() -> Option<PathBuf> {
    if caches_disabled() {
        return None;
    }
    cache_dir_setting()
}

/// The cache folder the environment names, even when [`caches_disabled`]
/// (for reports that say where the cache would be).
pub fn cache_dir_setting() -> Option<PathBuf> {
    if let Some(dir) = std::env::var_os("PENUMBRA_CACHE_DIR").filter(|d| !d.is_empty()) {
        return Some(PathBuf::from(dir));
    }
    if let Some(dir) = std::env::var_os("XDG_CACHE_HOME").filter(|d| !d.is_empty()) {
        return Some(PathBuf::from(dir).join("penumbra"));
    }
    std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache").join("penumbra"))
}

fn defines_text(defines: &[(&str, &str)]) -> String {
    defines
        .iter()
        .map(|(k, v)| format!("{k}={v}"))
        .collect::<Vec<_>>()
        .join(" ")
}

impl ShaderCompiler {
    /// A compiler over `sources`; SPIR-V is also cached under `disk_cache/spirv` when given.
    pub fn new(sources: ShaderSources, disk_cache: Option<PathBuf>) -> Result<Self> {
        let compiler = shaderc::Compiler::new().map_err(|e| DeviceError::ShaderCompile {
            file: "<compiler>".into(),
            stage: "-".into(),
            defines: String::new(),
            message: e.to_string(),
        })?;
        Ok(Self {
            compiler,
            sources,
            disk_cache: disk_cache.map(|d| d.join("spirv")),
            memory: Mutex::new(HashMap::new()),
            stats: Mutex::new(CompileStats::default()),
        })
    }

    /// The source table.
    pub fn sources(&self) -> &ShaderSources {
        &self.sources
    }

    /// Counts of compiles and cache hits so far.
    pub fn stats(&self) -> CompileStats {
        *self.stats.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Whether [`Self::compile`] would be served from a cache (memory or
    /// disk) rather than by glslang, the slow work of a first run; lets a
    /// caller announce that work before it starts.
    pub fn is_cached(
        &self,
        file: &str,
        stage: ShaderStage,
        defines: &[(&str, &str)],
    ) -> Result<bool> {
        let key = self.key(file, stage, defines)?;
        if self
            .memory
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .contains_key(&key)
        {
            return Ok(true);
        }
        Ok(self
            .disk_cache
            .as_ref()
            .is_some_and(|d| d.join(format!("{}.spv", hex(&key))).is_file()))
    }

    /// The cache key: stage, defines, and every file of the include closure.
    fn key(&self, file: &str, stage: ShaderStage, defines: &[(&str, &str)]) -> Result<[u8; 32]> {
        let mut hasher = Sha256::new();
        hasher.update(stage.name());
        hasher.update([0]);
        let mut sorted: Vec<_> = defines.to_vec();
        sorted.sort();
        hasher.update(defines_text(&sorted));
        hasher.update([0]);
        let root = self
            .sources
            .get(file)
            .ok_or_else(|| DeviceError::ShaderNotFound {
                file: file.into(),
                from: "<root>".into(),
            })?;
        // Walk the include closure; unknown includes are left for glslang to report.
        let mut seen = BTreeSet::new();
        let mut stack = vec![(file.to_string(), root)];
        while let Some((path, text)) = stack.pop() {
            if !seen.insert(path.clone()) {
                continue;
            }
            hasher.update(path.as_bytes());
            hasher.update([0]);
            hasher.update(text.as_bytes());
            hasher.update([0]);
            for name in includes_of(&text) {
                if let Some(found) = self.sources.resolve(&name, &path) {
                    stack.push(found);
                }
            }
        }
        Ok(hasher.finalize().into())
    }

    /// Compiles `file` for `stage` with `defines` (also defines `STAGE_VERTEX`,
    /// `STAGE_FRAGMENT` or `STAGE_COMPUTE`), or returns the cached SPIR-V.
    pub fn compile(
        &self,
        file: &str,
        stage: ShaderStage,
        defines: &[(&str, &str)],
    ) -> Result<Arc<[u32]>> {
        let key = self.key(file, stage, defines)?;
        let bump =
            |f: fn(&mut CompileStats)| f(&mut self.stats.lock().unwrap_or_else(|e| e.into_inner()));
        if let Some(hit) = self
            .memory
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get(&key)
        {
            bump(|s| s.memory_hits += 1);
            return Ok(hit.clone());
        }
        let disk_path = self
            .disk_cache
            .as_ref()
            .map(|d| d.join(format!("{}.spv", hex(&key))));
        if let Some(words) = disk_path.as_ref().and_then(|p| read_spirv(p)) {
            bump(|s| s.disk_hits += 1);
            self.remember(key, words.clone());
            return Ok(words);
        }
        let words: Arc<[u32]> = self.compile_uncached(file, stage, defines)?.into();
        bump(|s| s.compiled += 1);
        if let Some(path) = disk_path {
            // The disk cache is an optimisation: failing to write it is not an error.
            if let Some(dir) = path.parent() {
                let _ = std::fs::create_dir_all(dir);
            }
            let bytes: &[u8] = bytemuck::cast_slice(&words);
            let tmp = path.with_extension(format!("tmp{}", std::process::id()));
            if std::fs::write(&tmp, bytes).is_ok() {
                let _ = std::fs::rename(&tmp, &path);
            }
        }
        self.remember(key, words.clone());
        Ok(words)
    }

    fn remember(&self, key: [u8; 32], words: Arc<[u32]>) {
        self.memory
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .insert(key, words);
    }

    fn compile_uncached(
        &self,
        file: &str,
        stage: ShaderStage,
        defines: &[(&str, &str)],
    ) -> Result<Vec<u32>> {
        let source = self
            .sources
            .get(file)
            .ok_or_else(|| DeviceError::ShaderNotFound {
                file: file.into(),
                from: "<root>".into(),
            })?;
        let error = |message: String| DeviceError::ShaderCompile {
            file: file.into(),
            stage: stage.name().into(),
            defines: defines_text(defines),
            message,
        };
        let mut options = shaderc::CompileOptions::new().map_err(|e| error(e.to_string()))?;
        options.set_target_env(
            shaderc::TargetEnv::Vulkan,
            shaderc::EnvVersion::Vulkan1_3 as u32,
        );
        options.set_optimization_level(shaderc::OptimizationLevel::Performance);
        options.set_generate_debug_info();
        options.add_macro_definition(&format!("STAGE_{}", stage.name().to_uppercase()), Some("1"));
        for (name, value) in defines {
            options.add_macro_definition(name, Some(value));
        }
        let sources = self.sources.clone();
        options.set_include_callback(move |name, _kind, from, _depth| {
            sources
                .resolve(name, from)
                .map(|(resolved_name, content)| shaderc::ResolvedInclude {
                    resolved_name,
                    content,
                })
                .ok_or_else(|| format!("include `{name}` not found (from {from})"))
        });
        let artifact = self
            .compiler
            .compile_into_spirv(&source, stage.kind(), file, "main", Some(&options))
            .map_err(|e| error(e.to_string()))?;
        if artifact.get_num_warnings() > 0 {
            tracing::warn!(
                "{file} [{}] {}: {}",
                stage.name(),
                defines_text(defines),
                artifact.get_warning_messages()
            );
        }
        Ok(artifact.as_binary().to_vec())
    }
}

fn hex(key: &[u8; 32]) -> String {
    key.iter().map(|b| format!("{b:02x}")).collect()
}

/// The SPIR-V files a cache folder (as given to [`ShaderCompiler::new`])
/// holds: (count, total bytes); zero when the folder does not exist.
pub fn cached_spirv(cache_dir: &Path) -> (usize, u64) {
    let Ok(entries) = std::fs::read_dir(cache_dir.join("spirv")) else {
        return (0, 0);
    };
    entries
        .flatten()
        .filter(|e| e.path().extension().is_some_and(|x| x == "spv"))
        .fold((0, 0), |(n, bytes), e| {
            (n + 1, bytes + e.metadata().map_or(0, |m| m.len()))
        })
}

fn read_spirv(path: &Path) -> Option<Arc<[u32]>> {
    let bytes = std::fs::read(path).ok()?;
    // A SPIR-V module starts with the magic number 0x07230203.
    if bytes.len() < 20 || bytes.len() % 4 != 0 || bytes[..4] != 0x0723_0203u32.to_le_bytes() {
        return None;
    }
    let words: Vec<u32> = bytes
        .chunks_exact(4)
        .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    Some(words.into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_includes() {
        let text = "#version 460\n#include \"common.glsl\"\n  # include \"a/b.glsl\"\n// #include \"no\"\n";
        assert_eq!(includes_of(text), vec!["common.glsl", "a/b.glsl"]);
    }

    fn compiler(extra: &[(&str, &str)]) -> ShaderCompiler {
        let mut sources = ShaderSources::default();
        for (k, v) in extra {
            sources.insert(k, *v);
        }
        ShaderCompiler::new(sources, None).expect("shaderc")
    }

    const MAIN: &str = "#version 460\n#include \"lib/value.glsl\"\nlayout(location=0) out vec4 o;\nvoid main(){ o = vec4(VALUE * SCALE); }\n";

    #[test]
    fn compiles_with_defines_and_includes() {
        let c = compiler(&[
            ("pass/main.frag", MAIN),
            ("lib/value.glsl", "#define VALUE 0.5\n"),
        ]);
        let spirv = c
            .compile("pass/main.frag", ShaderStage::Fragment, &[("SCALE", "2.0")])
            .expect("compiles");
        assert_eq!(spirv[0], 0x0723_0203);
        let again = c
            .compile("pass/main.frag", ShaderStage::Fragment, &[("SCALE", "2.0")])
            .expect("cached");
        assert!(Arc::ptr_eq(&spirv, &again));
        assert_eq!(
            c.stats(),
            CompileStats {
                compiled: 1,
                memory_hits: 1,
                disk_hits: 0
            }
        );
        // Another define value is another variant.
        c.compile("pass/main.frag", ShaderStage::Fragment, &[("SCALE", "3.0")])
            .expect("compiles");
        assert_eq!(c.stats().compiled, 2);
    }

    #[test]
    fn include_contents_change_the_key() {
        let a = compiler(&[("m.frag", MAIN), ("lib/value.glsl", "#define VALUE 0.5\n")]);
        let b = compiler(&[("m.frag", MAIN), ("lib/value.glsl", "#define VALUE 0.25\n")]);
        let d = [("SCALE", "1.0")];
        assert_ne!(
            a.key("m.frag", ShaderStage::Fragment, &d).unwrap(),
            b.key("m.frag", ShaderStage::Fragment, &d).unwrap()
        );
        assert_ne!(
            a.key("m.frag", ShaderStage::Fragment, &d).unwrap(),
            a.key("m.frag", ShaderStage::Vertex, &d).unwrap()
        );
    }

    #[test]
    fn error_names_file_line_and_defines() {
        let c = compiler(&[(
            "bad.frag",
            "#version 460\nvoid main() {\n  undefined_call();\n}\n",
        )]);
        let err = c
            .compile("bad.frag", ShaderStage::Fragment, &[("TAPS", "16")])
            .unwrap_err()
            .to_string();
        assert!(err.contains("bad.frag:3"), "{err}");
        assert!(err.contains("TAPS=16"), "{err}");
        let missing = c
            .compile("nope.frag", ShaderStage::Fragment, &[])
            .unwrap_err();
        assert!(matches!(missing, DeviceError::ShaderNotFound { .. }));
    }

    #[test]
    fn disk_cache_round_trip() {
        let dir = std::env::temp_dir().join(format!("penumbra-shader-test-{}", std::process::id()));
        let sources = {
            let mut s = ShaderSources::default();
            s.insert("m.frag", MAIN);
            s.insert("lib/value.glsl", "#define VALUE 1.0\n");
            s
        };
        let first = ShaderCompiler::new(sources.clone(), Some(dir.clone())).unwrap();
        let a = first
            .compile("m.frag", ShaderStage::Fragment, &[("SCALE", "1.0")])
            .unwrap();
        let second = ShaderCompiler::new(sources, Some(dir.clone())).unwrap();
        let b = second
            .compile("m.frag", ShaderStage::Fragment, &[("SCALE", "1.0")])
            .unwrap();
        assert_eq!(&a[..], &b[..]);
        assert_eq!(second.stats().disk_hits, 1);
        let _ = std::fs::remove_dir_all(dir);
    }

    /// A first-run notice relies on `is_cached` telling a glslang compile
    /// from a cache hit before it happens, and `penumbra info` on the count.
    #[test]
    fn is_cached_foresees_a_compile_and_the_folder_is_counted() {
        let dir =
            std::env::temp_dir().join(format!("penumbra-shader-cached-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut sources = ShaderSources::default();
        sources.insert("m.frag", MAIN);
        sources.insert("lib/value.glsl", "#define VALUE 1.0\n");
        let d = [("SCALE", "2.0")];
        let first = ShaderCompiler::new(sources.clone(), Some(dir.clone())).unwrap();
        assert_eq!(cached_spirv(&dir), (0, 0));
        assert!(!first
            .is_cached("m.frag", ShaderStage::Fragment, &d)
            .unwrap());
        first.compile("m.frag", ShaderStage::Fragment, &d).unwrap();
        assert!(first
            .is_cached("m.frag", ShaderStage::Fragment, &d)
            .unwrap());
        // Another process (a new compiler) finds it on disk; other defines are not cached.
        let second = ShaderCompiler::new(sources.clone(), Some(dir.clone())).unwrap();
        assert!(second
            .is_cached("m.frag", ShaderStage::Fragment, &d)
            .unwrap());
        assert!(!second
            .is_cached("m.frag", ShaderStage::Fragment, &[("SCALE", "3.0")])
            .unwrap());
        let (count, bytes) = cached_spirv(&dir);
        assert_eq!(count, 1);
        assert!(bytes >= 20, "{bytes}");
        // Without a disk cache only the memory remembers.
        let memory_only = ShaderCompiler::new(sources, None).unwrap();
        assert!(!memory_only
            .is_cached("m.frag", ShaderStage::Fragment, &d)
            .unwrap());
        let _ = std::fs::remove_dir_all(dir);
    }
}
