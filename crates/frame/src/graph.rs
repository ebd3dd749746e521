//! Declaring one frame: resources, passes and the accesses that connect them.
//!
//! Declaration never fails on the spot: builder methods return plain handles
//! so effect code stays linear, and any error (stale handle, read before
//! write, conflicting access, bad description) is remembered and returned by
//! [`Graph::compile`]. Declaration also records, per subresource, which pass
//! last wrote it; that is all culling needs later.
//!
//! Per-pass lists (accesses, touched resources, producers) and
//! per-subresource tracking live in flat arrays on the [`Graph`], each pass
//! or resource holding a [`Span`] of them: declaring a pass then costs a few
//! pushes, not a few allocations. Only the last pass is ever being declared
//! (a [`PassBuilder`] borrows the graph), so its lists are always the tails.

use std::ops::Range;

use ash::vk;

use crate::access::{Access, AccessInfo, AccessTarget};
use crate::context::PassContext;
use crate::error::{GraphError, PassError, MARK_OUTPUT};
use crate::resource::{
    Buffer, BufferDesc, Handle, Image, ImageDesc, Import, ImportedBuffer, ImportedImage,
    ImportedRaw, ResourceDesc, ResourceId, ResourceKind, ResourceState, ResourceType,
    SubresourceRange, MAX_SUBRESOURCES,
};

/// A pass's command recording, run once by the executor with the pass's
/// resources resolved. Return errors with `?`; the executor adds the pass name.
pub type RecordFn<'a> = Box<dyn FnOnce(&mut PassContext<'_>) -> Result<(), PassError> + 'a>;

/// One declared use of a resource by a pass.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PassAccess {
    /// The resource.
    pub resource: ResourceId,
    /// The subresources used (the single subresource `0,1,0,1` for buffers).
    pub range: SubresourceRange,
    /// How they are used.
    pub access: Access,
    /// The access table entry for the resource's format (layout to write
    /// into descriptors, stages, usage).
    pub info: AccessInfo,
}

/// A range of one of a graph's flat arrays (`u32`s keep the declarations
/// small; no graph comes near 2^32 entries).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct Span {
    pub start: u32,
    pub end: u32,
}

impl Span {
    /// An empty span at `start` (the current end of its array).
    fn at(start: usize) -> Self {
        Span {
            start: start as u32,
            end: start as u32,
        }
    }

    pub fn range(self) -> Range<usize> {
        self.start as usize..self.end as usize
    }

    pub fn len(self) -> usize {
        (self.end - self.start) as usize
    }
}

/// Declaration-time tracking of one subresource.
#[derive(Clone, Copy, Debug)]
pub(crate) struct SubDecl {
    /// Has anything written it (imports: yes).
    pub written: bool,
    /// The last pass that wrote it.
    pub last_writer: Option<u32>,
}

/// A resource as declared, plus declaration-time tracking.
pub(crate) struct ResourceDecl {
    pub name: String,
    pub desc: ResourceDesc,
    pub import: Option<Import>,
    /// Current version: the number of passes that wrote it so far.
    pub version: u32,
    /// Its subresources (mip-major) in [`Graph::subs`].
    pub subs: Span,
}

impl ResourceDecl {
    pub fn layers(&self) -> u32 {
        self.desc.dims().1
    }
}

/// A pass as declared.
pub(crate) struct PassDecl<'a> {
    pub name: String,
    /// Its accesses in [`Graph::accesses`], in declaration order.
    pub accesses: Span,
    /// Its entries in [`Graph::touched`].
    pub touched: Span,
    /// Its entries in [`Graph::producers`].
    pub producers: Span,
    pub side_effect: bool,
    pub record: Option<RecordFn<'a>>,
}

/// A resource a pass uses: the resource, its version when the pass first
/// touched it, and whether the pass wrote it.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Touch {
    pub resource: ResourceId,
    pub entry_version: u32,
    pub wrote: bool,
}

/// The resources and passes of one frame.
///
/// `'a` bounds what record closures may borrow.
#[derive(Default)]
pub struct Graph<'a> {
    pub(crate) resources: Vec<ResourceDecl>,
    pub(crate) passes: Vec<PassDecl<'a>>,
    /// Every pass's accesses, in pass then declaration order.
    pub(crate) accesses: Vec<PassAccess>,
    /// Every pass's touched resources, each once per pass.
    pub(crate) touched: Vec<Touch>,
    /// Every pass's producers: the passes whose output it reads (data
    /// dependencies, for culling), each once per pass.
    pub(crate) producers: Vec<u32>,
    /// Every resource's subresources.
    pub(crate) subs: Vec<SubDecl>,
    /// Passes kept alive by [`Graph::mark_output`].
    pub(crate) output_roots: Vec<u32>,
    /// Resources marked as outputs (their memory is never reused).
    pub(crate) outputs: Vec<ResourceId>,
    pub(crate) errors: Vec<GraphError>,
    /// Values attached to the frame's timings ([`Graph::counter`]).
    pub(crate) counters: Vec<(String, f64)>,
    /// Whether the frame's timings stay out of the profile ([`Graph::untimed`]).
    pub(crate) untimed: bool,
}

impl<'a> Graph<'a> {
    /// An empty graph.
    pub fn new() -> Self {
        Graph {
            resources: Vec::new(),
            passes: Vec::new(),
            accesses: Vec::new(),
            touched: Vec::new(),
            producers: Vec::new(),
            subs: Vec::new(),
            output_roots: Vec::new(),
            outputs: Vec::new(),
            errors: Vec::new(),
            counters: Vec::new(),
            untimed: false,
        }
    }

    /// Keeps this frame's timings out of the executor's profile and trace:
    /// for a frame that measures something the next frame needs rather
    /// than one that is shown (the renderer's depth probe).
    pub fn untimed(&mut self) {
        self.untimed = true;
    }

    /// Attaches a named value to this frame's timings (how many tiles it
    /// drew, say): it appears in the profile's frames and as a counter
    /// track in the Chrome trace. It does not change the graph's structure.
    pub fn counter(&mut self, name: impl Into<String>, value: f64) {
        self.counters.push((name.into(), value));
    }

    fn add_resource(
        &mut self,
        name: String,
        desc: ResourceDesc,
        import: Option<Import>,
    ) -> ResourceId {
        let invalid = match &desc {
            ResourceDesc::Image(d) => d.validate().err(),
            ResourceDesc::Buffer(d) if d.size == 0 => Some("buffer size is 0".to_string()),
            ResourceDesc::Buffer(_) => None,
        };
        let invalid = invalid.or_else(|| import.as_ref().and_then(|i| check_import(&desc, i)));
        if let Some(reason) = invalid {
            self.errors.push(GraphError::InvalidDesc {
                resource: name.clone(),
                reason,
            });
        }
        let (mips, layers) = desc.dims();
        let count = (mips as usize).saturating_mul(layers as usize);
        // An invalid description may have absurd dimensions: keep the
        // tracking small, compile reports the InvalidDesc first anyway.
        let count = if count as u64 > MAX_SUBRESOURCES {
            1
        } else {
            count
        };
        let mut subs = Span::at(self.subs.len());
        self.subs.resize(
            self.subs.len() + count,
            SubDecl {
                written: import.is_some(),
                last_writer: None,
            },
        );
        subs.end = self.subs.len() as u32;
        let id = ResourceId(self.resources.len() as u32);
        self.resources.push(ResourceDecl {
            name,
            desc,
            import,
            version: 0,
            subs,
        });
        id
    }

    /// A transient image: created (or aliased) by the executor for this frame,
    /// with no contents until a pass writes it.
    pub fn create_image(&mut self, name: impl Into<String>, desc: ImageDesc) -> Handle<Image> {
        Handle::new(
            self.add_resource(name.into(), ResourceDesc::Image(desc), None),
            0,
        )
    }

    /// A transient buffer.
    pub fn create_buffer(&mut self, name: impl Into<String>, desc: BufferDesc) -> Handle<Buffer> {
        Handle::new(
            self.add_resource(name.into(), ResourceDesc::Buffer(desc), None),
            0,
        )
    }

    /// An application-owned image. Version 0 counts as written (readable);
    /// passes that leave it in its final version are kept, because the
    /// writes escape the graph.
    pub fn import_image(
        &mut self,
        name: impl Into<String>,
        desc: ImageDesc,
        import: ImportedImage,
    ) -> Handle<Image> {
        let import = Import {
            raw: ImportedRaw::Image(import.raw),
            initial: import.initial,
            final_state: import.final_state,
        };
        Handle::new(
            self.add_resource(name.into(), ResourceDesc::Image(desc), Some(import)),
            0,
        )
    }

    /// An application-owned buffer (see [`Graph::import_image`]).
    pub fn import_buffer(
        &mut self,
        name: impl Into<String>,
        desc: BufferDesc,
        import: ImportedBuffer,
    ) -> Handle<Buffer> {
        let import = Import {
            raw: ImportedRaw::Buffer(import.raw),
            initial: import.initial,
            final_state: import.final_state,
        };
        Handle::new(
            self.add_resource(name.into(), ResourceDesc::Buffer(desc), Some(import)),
            0,
        )
    }

    /// Starts declaring a pass. The pass exists from now on, in declaration
    /// order; the builder adds its accesses and its record closure.
    pub fn add_pass(&mut self, name: impl Into<String>) -> PassBuilder<'_, 'a> {
        self.passes.push(PassDecl {
            name: name.into(),
            accesses: Span::at(self.accesses.len()),
            touched: Span::at(self.touched.len()),
            producers: Span::at(self.producers.len()),
            side_effect: false,
            record: None,
        });
        let index = self.passes.len() - 1;
        PassBuilder { graph: self, index }
    }

    /// Declares the current version of a resource an output of the frame:
    /// the passes that produced it survive culling and its memory is not
    /// reused by later transients.
    pub fn mark_output<T: ResourceType>(&mut self, handle: Handle<T>) {
        if let Err(e) = self.try_mark_output(handle.id(), handle.version(), T::KIND) {
            self.errors.push(e);
        }
    }

    fn try_mark_output(
        &mut self,
        id: ResourceId,
        version: u32,
        kind: ResourceKind,
    ) -> Result<(), GraphError> {
        let res = self
            .resources
            .get(id.index())
            .filter(|r| r.desc.kind() == kind)
            .ok_or(GraphError::UnknownResource {
                pass: MARK_OUTPUT.into(),
                id: id.0,
            })?;
        if version != res.version {
            return Err(GraphError::StaleHandle {
                pass: MARK_OUTPUT.into(),
                resource: res.name.clone(),
                used: version,
                current: res.version,
            });
        }
        let subs = &self.subs[res.subs.range()];
        if !subs.iter().any(|s| s.written) {
            return Err(GraphError::ReadBeforeWrite {
                pass: MARK_OUTPUT.into(),
                resource: res.name.clone(),
            });
        }
        self.output_roots
            .extend(subs.iter().filter_map(|s| s.last_writer));
        self.outputs.push(id);
        Ok(())
    }

    /// The description of an image of this graph.
    pub fn image_desc(&self, handle: Handle<Image>) -> Option<&ImageDesc> {
        self.resources.get(handle.id().index())?.desc.image()
    }

    /// The description of a buffer of this graph.
    pub fn buffer_desc(&self, handle: Handle<Buffer>) -> Option<&BufferDesc> {
        self.resources.get(handle.id().index())?.desc.buffer()
    }

    /// Number of passes declared so far.
    pub fn pass_count(&self) -> usize {
        self.passes.len()
    }

    /// Number of resources declared so far.
    pub fn resource_count(&self) -> usize {
        self.resources.len()
    }
}

/// Why an import's states do not fit the resource, if they do not.
fn check_import(desc: &ResourceDesc, import: &Import) -> Option<String> {
    for (what, state) in [
        ("initial", Some(import.initial)),
        ("final", import.final_state),
    ] {
        let Some(ResourceState::Access(a)) = state else {
            continue;
        };
        let wrong_kind = matches!(
            (a.target(), desc.kind()),
            (AccessTarget::Image, ResourceKind::Buffer)
                | (AccessTarget::Buffer, ResourceKind::Image)
        );
        if wrong_kind {
            return Some(format!(
                "{what} state {a:?} does not apply to a {:?}",
                desc.kind()
            ));
        }
        if let Some(reason) = a
            .format_mismatch(desc.format())
            .filter(|_| desc.kind() == ResourceKind::Image)
        {
            return Some(format!("{what} state {a:?}: {reason}"));
        }
    }
    if desc.kind() == ResourceKind::Image {
        if let Some(state) = import.final_state {
            if state.resolve(desc.format()).2 == vk::ImageLayout::UNDEFINED {
                return Some("final state of an image cannot have layout UNDEFINED".into());
            }
        }
    }
    None
}

/// Adds accesses, a side-effect flag and a record closure to one pass.
pub struct PassBuilder<'g, 'a> {
    graph: &'g mut Graph<'a>,
    index: usize,
}

impl<'g, 'a> PassBuilder<'g, 'a> {
    /// The pass's name.
    pub fn name(&self) -> &str {
        &self.graph.passes[self.index].name
    }

    /// Declares a read of the whole resource.
    pub fn read<T: ResourceType>(&mut self, handle: Handle<T>, access: Access) -> &mut Self {
        self.declare(handle.id(), handle.version(), T::KIND, None, access, false);
        self
    }

    /// Declares a read of some mips/layers of an image.
    pub fn read_range(
        &mut self,
        handle: Handle<Image>,
        range: SubresourceRange,
        access: Access,
    ) -> &mut Self {
        self.declare(
            handle.id(),
            handle.version(),
            ResourceKind::Image,
            Some(range),
            access,
            false,
        );
        self
    }

    /// Declares a write (or read-write) of the whole resource and returns the
    /// handle of the version this pass produces.
    #[must_use = "later accesses need the returned handle; the old one is stale"]
    pub fn write<T: ResourceType>(&mut self, handle: Handle<T>, access: Access) -> Handle<T> {
        let v = self.declare(handle.id(), handle.version(), T::KIND, None, access, true);
        Handle::new(handle.id(), v)
    }

    /// Declares a write of some mips/layers of an image. The returned handle
    /// is a new version of the whole image; readers of other subresources
    /// still depend only on those subresources' writers.
    #[must_use = "later accesses need the returned handle; the old one is stale"]
    pub fn write_range(
        &mut self,
        handle: Handle<Image>,
        range: SubresourceRange,
        access: Access,
    ) -> Handle<Image> {
        let v = self.declare(
            handle.id(),
            handle.version(),
            ResourceKind::Image,
            Some(range),
            access,
            true,
        );
        Handle::new(handle.id(), v)
    }

    /// Marks the pass as having effects outside the graph (readback, debug
    /// output): it is a culling root and always runs.
    pub fn side_effect(&mut self) -> &mut Self {
        self.graph.passes[self.index].side_effect = true;
        self
    }

    /// Sets the pass's command recording and finishes the pass.
    pub fn record(self, f: impl FnOnce(&mut PassContext<'_>) -> Result<(), PassError> + 'a) {
        self.graph.passes[self.index].record = Some(Box::new(f));
    }

    /// Records an error instead of failing, and returns the version a
    /// successful call would have produced so later code does not cascade.
    fn declare(
        &mut self,
        id: ResourceId,
        version: u32,
        kind: ResourceKind,
        range: Option<SubresourceRange>,
        access: Access,
        write: bool,
    ) -> u32 {
        match self.try_declare(id, version, kind, range, access, write) {
            Ok(v) => v,
            Err(e) => {
                self.graph.errors.push(e);
                version.saturating_add(write as u32)
            }
        }
    }

    fn try_declare(
        &mut self,
        id: ResourceId,
        version: u32,
        kind: ResourceKind,
        range: Option<SubresourceRange>,
        access: Access,
        write: bool,
    ) -> Result<u32, GraphError> {
        let index = self.index;
        let Graph {
            resources,
            passes,
            accesses,
            touched,
            producers,
            subs,
            ..
        } = &mut *self.graph;
        let pass = &mut passes[index];
        // The pass being declared is the last one: its lists are the tails.
        debug_assert_eq!(pass.accesses.end as usize, accesses.len());
        let res = resources
            .get_mut(id.index())
            .filter(|r| r.desc.kind() == kind)
            .ok_or_else(|| GraphError::UnknownResource {
                pass: pass.name.clone(),
                id: id.0,
            })?;
        let invalid = |reason: &'static str| GraphError::InvalidAccess {
            pass: pass.name.clone(),
            resource: res.name.clone(),
            access,
            reason,
        };

        // Within one pass every handle names the version the pass started
        // from (or, after the pass wrote it, the version it produces).
        let touch = touched[pass.touched.range()]
            .iter()
            .position(|t| t.resource == id)
            .map(|i| pass.touched.start as usize + i);
        let (entry, wrote) = touch.map_or((res.version, false), |i| {
            (touched[i].entry_version, touched[i].wrote)
        });
        if version != entry && !(wrote && version == entry + 1) {
            return Err(GraphError::StaleHandle {
                pass: pass.name.clone(),
                resource: res.name.clone(),
                used: version,
                current: res.version,
            });
        }

        if !access.is_pass_access() {
            return Err(invalid("only valid as the state of an imported resource"));
        }
        match (access.target(), kind) {
            (AccessTarget::Image, ResourceKind::Buffer) => {
                return Err(invalid("an image access on a buffer"))
            }
            (AccessTarget::Buffer, ResourceKind::Image) => {
                return Err(invalid("a buffer access on an image"))
            }
            _ => {}
        }
        let format = res.desc.format();
        if kind == ResourceKind::Image {
            if let Some(reason) = access.format_mismatch(format) {
                return Err(invalid(reason));
            }
        }
        let info = access.info(format);
        if write && !info.writes {
            return Err(invalid(
                "read-only access declared with `write`; use `read`",
            ));
        }
        if !write && info.writes {
            return Err(invalid(
                "writing access declared with `read`; use `write` and its new handle",
            ));
        }

        let (mips, layers) = res.desc.dims();
        let range = range.unwrap_or(SubresourceRange::new(0, mips, 0, layers));
        if !range.fits(mips, layers) || res.subs.len() != mips as usize * layers as usize {
            return Err(GraphError::InvalidRange {
                pass: pass.name.clone(),
                resource: res.name.clone(),
                range,
            });
        }

        // Reads may share subresources if they agree on the layout (buffers
        // have none); a write shares them with nothing.
        for other in accesses[pass.accesses.range()]
            .iter()
            .filter(|a| a.resource == id)
        {
            let layouts_differ = kind == ResourceKind::Image && other.info.layout != info.layout;
            if other.range.overlaps(&range) && (other.info.writes || info.writes || layouts_differ)
            {
                return Err(GraphError::ConflictingAccess {
                    pass: pass.name.clone(),
                    resource: res.name.clone(),
                    first: other.access,
                    second: access,
                });
            }
        }

        let res_subs = &mut subs[res.subs.range()];
        let cells = subresources(range, layers);
        if info.reads && cells.clone().any(|s| !res_subs[s].written) {
            return Err(GraphError::ReadBeforeWrite {
                pass: pass.name.clone(),
                resource: res.name.clone(),
            });
        }

        let me = index as u32;
        for s in cells {
            let sub = &mut res_subs[s];
            if info.reads {
                if let Some(w) = sub.last_writer {
                    if w != me && !producers[pass.producers.range()].contains(&w) {
                        producers.push(w);
                        pass.producers.end += 1;
                    }
                }
            }
            if info.writes {
                sub.last_writer = Some(me);
                sub.written = true;
            }
        }

        let slot = match touch {
            Some(i) => i,
            None => {
                touched.push(Touch {
                    resource: id,
                    entry_version: res.version,
                    wrote: false,
                });
                pass.touched.end += 1;
                touched.len() - 1
            }
        };
        if info.writes && !touched[slot].wrote {
            touched[slot].wrote = true;
            res.version = entry + 1;
        }
        accesses.push(PassAccess {
            resource: id,
            range,
            access,
            info,
        });
        pass.accesses.end += 1;
        Ok(if info.writes { entry + 1 } else { version })
    }
}

/// Flat indices (mip-major) of the subresources in `range`.
pub(crate) fn subresources(
    range: SubresourceRange,
    layers: u32,
) -> impl Iterator<Item = usize> + Clone {
    let layers = layers as usize;
    let (l0, ln) = (range.base_layer as usize, range.layer_count as usize);
    (range.base_mip as usize..(range.base_mip + range.mip_count) as usize)
        .flat_map(move |m| (l0..l0 + ln).map(move |l| m * layers + l))
}
