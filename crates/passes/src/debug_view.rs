//! Debug views (shaders/debug_view.glsl): a full-screen pass that turns an
//! intermediate of the frame — cascade selection, the shadow atlas, a
//! light's shadow mask, the ambient visibility, the bent normals — into a
//! displayable image that replaces the tonemapped one (so captures, PNGs,
//! embedding targets and the viewer's window all show it).
//!
//! The pass only reads what the frame already has: asking for a view whose
//! input the settings do not produce (the AO view with AO off, bent normals
//! from a method without them, shadow views with shadows off) is a
//! [`PassesError::MissingInput`] naming the setting to change.

use crate::frame_inputs::FrameInputs;
use crate::gbuffer::GBuffer;
use crate::pipelines::{binding, PipelineSet, ShaderVariant};
use crate::tonemap::OUTPUT_FORMAT;
use crate::PassesError;
use penumbra_device::ash::vk;
use penumbra_device::pipeline::GraphicsDesc;
use penumbra_device::{DescriptorWriter, Gpu, PipelineLayout};
use penumbra_frame::{Access, Buffer, Graph, Handle, Image, ImageDesc};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::sync::Arc;

/// What a debug view shows instead of the lit image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DebugView {
    /// Each pixel coloured by the cascade of the first directional light
    /// that covers it (red, green, blue, yellow, magenta, cyan, orange,
    /// violet), the blend band half-way to the next colour, grey beyond the
    /// shadow distance. Needs shadows and a directional light.
    Cascades,
    /// The shadow atlas depth (near: bright, unused: black) fitted into the
    /// middle square, with the tiles' outlines. Needs shadows.
    Atlas,
    /// The shadow visibility of one light (white: lit). Needs shadows.
    Visibility {
        /// Index of the light in the scene's light list.
        light: u32,
    },
    /// The ambient visibility (white: unoccluded). Needs an AO method.
    Ao,
    /// The AO pass's world-space bent normal as colour (x, y, z × 0.5 + 0.5).
    /// Needs a method that gives one (hemisphere, horizon, SSDO).
    BentNormals,
    /// The number of lights in each pixel's tiled light list
    /// ([`crate::light_lists`]) as grey: the count over the frame's lights
    /// (white: every light; black: none, the sky). Needs light lists on.
    LightLists,
    /// The hybrid's classification for one light
    /// ([`crate::shadow::ShadowFilter::Hybrid`]): its visibility as grey,
    /// red where the lookup was traced instead of trusting the map. Needs
    /// the hybrid filter; not in the viewer's cycle ([`Self::ALL`]).
    Traced {
        /// Index of the light in the scene's light list.
        light: u32,
    },
}

impl DebugView {
    /// Every view, light 0 for [`DebugView::Visibility`], in the viewer's cycle order.
    pub const ALL: [DebugView; 6] = [
        DebugView::Cascades,
        DebugView::Atlas,
        DebugView::Visibility { light: 0 },
        DebugView::Ao,
        DebugView::BentNormals,
        DebugView::LightLists,
    ];

    /// Lower-case name as the CLI spells it (`cascades`, `atlas`,
    /// `visibility`, `ao`, `bent-normals`, `light-lists`).
    pub fn name(self) -> &'static str {
        match self {
            DebugView::Cascades => "cascades",
            DebugView::Atlas => "atlas",
            DebugView::Visibility { .. } => "visibility",
            DebugView::Ao => "ao",
            DebugView::BentNormals => "bent-normals",
            DebugView::LightLists => "light-lists",
            DebugView::Traced { .. } => "traced",
        }
    }

    /// Parses [`Self::name`]; `light` is used by `visibility` and `traced`.
    pub fn from_name(name: &str, light: u32) -> Option<Self> {
        Some(match name {
            "cascades" => DebugView::Cascades,
            "atlas" => DebugView::Atlas,
            "visibility" => DebugView::Visibility { light },
            "ao" => DebugView::Ao,
            "bent-normals" | "bent_normals" => DebugView::BentNormals,
            "light-lists" | "light_lists" => DebugView::LightLists,
            "traced" => DebugView::Traced { light },
            _ => return None,
        })
    }

    /// The shader's `DEBUG_VIEW` number.
    fn index(self) -> u32 {
        match self {
            DebugView::Cascades => 0,
            DebugView::Atlas => 1,
            DebugView::Visibility { .. } => 2,
            DebugView::Ao => 3,
            DebugView::BentNormals => 4,
            DebugView::LightLists => 5,
            DebugView::Traced { .. } => 6,
        }
    }

    /// The view after this one in [`Self::ALL`]; `None` after the last
    /// (back to the lit image).
    pub fn next(view: Option<Self>) -> Option<Self> {
        match view {
            None => Some(Self::ALL[0]),
            Some(v) => Self::ALL.get(v.index() as usize + 1).copied(),
        }
    }
}

impl fmt::Display for DebugView {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DebugView::Visibility { light } => write!(f, "visibility (light {light})"),
            DebugView::Traced { light } => write!(f, "traced (light {light})"),
            v => f.write_str(v.name()),
        }
    }
}

/// The shadow data of the frame that the shadow views read.
#[derive(Debug, Clone, Copy)]
pub struct ShadowDebugInputs {
    /// The shadow atlas (depth).
    pub atlas: Handle<Image>,
    /// `ShadowView[]` of the frame.
    pub views: Handle<Buffer>,
    /// `ShadowLight[]` of the frame, one per light.
    pub lights: Handle<Buffer>,
    /// Number of shadow views.
    pub view_count: u32,
    /// The hybrid's traced lookups, laid out like the shadow mask (1:
    /// traced), when the frame recorded them.
    pub traced: Option<Handle<Image>>,
}

/// What the frame has for the debug views (`None`: not computed this frame).
#[derive(Debug, Clone, Copy, Default)]
pub struct DebugInputs {
    /// Shadow atlas, views and lights, when shadow maps were rendered.
    pub shadow: Option<ShadowDebugInputs>,
    /// The shadow mask (light i: layer i / 4, channel i % 4).
    pub shadow_mask: Option<Handle<Image>>,
    /// Ambient visibility in red, bent normal in green, blue, alpha.
    pub ambient_visibility: Option<Handle<Image>>,
    /// Whether `ambient_visibility` carries bent normals.
    pub bent_normals: bool,
    /// Number of lights (shadow light entries).
    pub light_count: u32,
    /// Whether the scene has a directional light (cascades).
    pub has_directional: bool,
    /// The tiled light lists, when the frame built them.
    pub light_lists: Option<Handle<Buffer>>,
}

/// The variant of a view.
pub fn variant(view: DebugView) -> ShaderVariant {
    let index = view.index().to_string();
    ShaderVariant::new("debug_view.glsl", &[("DEBUG_VIEW", &index)])
}

/// The layout: frame uniforms, shadow views and lights, depth, normals, one
/// sampled input, the shadow mask array and the light lists; 16 bytes of
/// push constants.
/// A variant declares only the bindings it reads.
pub fn layout(gpu: &Gpu) -> Result<Arc<PipelineLayout>, PassesError> {
    let f = vk::ShaderStageFlags::FRAGMENT;
    let sampler = vk::DescriptorType::COMBINED_IMAGE_SAMPLER;
    let bindings = [
        binding(0, vk::DescriptorType::UNIFORM_BUFFER, f),
        binding(1, vk::DescriptorType::STORAGE_BUFFER, f),
        binding(2, vk::DescriptorType::STORAGE_BUFFER, f),
        binding(3, sampler, f),
        binding(4, sampler, f),
        binding(5, sampler, f),
        binding(6, sampler, f),
        binding(7, vk::DescriptorType::STORAGE_BUFFER, f),
    ];
    Ok(Arc::new(PipelineLayout::new(
        gpu,
        "debug_view.layout",
        &[&bindings],
        16,
    )?))
}

/// Builds the view's pipeline unless it exists.
pub fn ensure_pipeline(
    set: &mut PipelineSet,
    gpu: &Gpu,
    view: DebugView,
) -> Result<(), PassesError> {
    let variant = variant(view);
    if set.get(&variant).is_ok() {
        return Ok(());
    }
    let layout = layout(gpu)?;
    set.add_graphics(variant, &layout, |vs, fs| {
        GraphicsDesc::fullscreen(vs, fs, OUTPUT_FORMAT)
    })
}

fn missing(view: DebugView, input: &str) -> PassesError {
    PassesError::MissingInput {
        pass: format!("debug_view.{}", view.name()),
        input: input.into(),
    }
}

/// Adds the debug-view pass; returns an image in the display format
/// ([`OUTPUT_FORMAT`], the frame's size) to use instead of the tonemapped one.
pub fn debug_view<'a>(
    g: &mut Graph<'a>,
    frame: &FrameInputs<'a>,
    gbuffer: &GBuffer,
    view: DebugView,
    inputs: &DebugInputs,
    pipelines: &'a PipelineSet,
) -> Result<Handle<Image>, PassesError> {
    const NO_SHADOWS: &str = "shadow maps (shadows are off, or no light needed a map this frame)";
    let shadow = match view {
        DebugView::Cascades | DebugView::Atlas => {
            Some(inputs.shadow.ok_or_else(|| missing(view, NO_SHADOWS))?)
        }
        _ => None,
    };
    if view == DebugView::Cascades && !inputs.has_directional {
        return Err(missing(
            view,
            "a directional light (cascades exist only for the sun)",
        ));
    }
    let traced = match view {
        DebugView::Traced { .. } => {
            Some(inputs.shadow.and_then(|s| s.traced).ok_or_else(|| {
                missing(
                    view,
                    "the hybrid's traced lookups (use the hybrid filter: --shadows hybrid)",
                )
            })?)
        }
        _ => None,
    };
    let mask = match view {
        DebugView::Visibility { light } | DebugView::Traced { light } => {
            let mask = inputs
                .shadow_mask
                .ok_or_else(|| missing(view, NO_SHADOWS))?;
            if light >= inputs.light_count {
                return Err(PassesError::InvalidSetting {
                    name: "debug_view.light".into(),
                    reason: format!(
                        "light {light} does not exist (the scene has {})",
                        inputs.light_count
                    ),
                });
            }
            Some(mask)
        }
        _ => None,
    };
    let ambient = match view {
        DebugView::Ao => Some(inputs.ambient_visibility.ok_or_else(|| {
            missing(
                view,
                "the ambient visibility (the AO method is off: pick one, e.g. --ao horizon)",
            )
        })?),
        DebugView::BentNormals => {
            let ambient = inputs.ambient_visibility.filter(|_| inputs.bent_normals);
            Some(ambient.ok_or_else(|| {
                missing(
                    view,
                    "bent normals (use an AO method that gives them: hemisphere, horizon or ssdo, with bent normals on)",
                )
            })?)
        }
        _ => None,
    };
    let light_lists = match view {
        DebugView::LightLists => Some(inputs.light_lists.ok_or_else(|| {
            missing(
                view,
                "light lists (they are off, or the frame has no lights: drop --no-light-lists)",
            )
        })?),
        _ => None,
    };

    let (w, h) = frame.size;
    let output = g.create_image(
        format!("debug_view.{}", view.name()),
        ImageDesc::d2(OUTPUT_FORMAT, w, h),
    );
    let mut pass = g.add_pass(format!("debug_view.{}", view.name()));
    let output = pass.write(output, Access::ColorAttachmentWrite);
    pass.read(frame.uniforms, Access::FragmentUniformBuffer);
    let sampled = Access::FragmentShaderSampled;
    if let Some(s) = shadow {
        pass.read(s.views, Access::FragmentStorageRead);
        pass.read(s.lights, Access::FragmentStorageRead);
        if view == DebugView::Atlas {
            pass.read(s.atlas, sampled);
        }
    }
    let (depth, normal) = (gbuffer.depth, gbuffer.normal);
    if view == DebugView::Cascades {
        pass.read(depth, sampled);
        pass.read(normal, sampled);
    }
    if let Some(m) = mask {
        pass.read(m, sampled);
    }
    if let Some(t) = traced {
        pass.read(t, sampled);
    }
    if let Some(a) = ambient {
        pass.read(a, sampled);
    }
    if let Some(lists) = light_lists {
        pass.read(lists, Access::FragmentStorageRead);
    }
    let arena = frame.arena;
    let nearest = frame.samplers.nearest.raw();
    let uniforms = frame.uniforms;
    let variant = variant(view);
    let light = match view {
        DebugView::Visibility { light } | DebugView::Traced { light } => light,
        _ => 0,
    };
    let push = [
        inputs.light_count,
        light,
        shadow.map_or(0, |s| s.view_count),
        0,
    ];
    pass.record(move |ctx| {
        let d = ctx.device;
        let cmd = ctx.cmd;
        let pipeline = pipelines.get(&variant)?;
        let set = arena
            .borrow_mut()
            .allocate(pipeline.layout().set_layouts()[0])?;
        let mut writer = DescriptorWriter::new().buffer(
            0,
            vk::DescriptorType::UNIFORM_BUFFER,
            ctx.buffer(uniforms)?,
            0,
            vk::WHOLE_SIZE,
        );
        if let Some(s) = shadow {
            let storage = vk::DescriptorType::STORAGE_BUFFER;
            writer = writer
                .buffer(1, storage, ctx.buffer(s.views)?, 0, vk::WHOLE_SIZE)
                .buffer(2, storage, ctx.buffer(s.lights)?, 0, vk::WHOLE_SIZE);
            if view == DebugView::Atlas {
                writer = writer.sampled(
                    5,
                    ctx.image_view(s.atlas, None)?,
                    nearest,
                    ctx.layout(s.atlas)?,
                );
            }
        }
        if view == DebugView::Cascades {
            writer = writer
                .sampled(3, ctx.image_view(depth, None)?, nearest, ctx.layout(depth)?)
                .sampled(
                    4,
                    ctx.image_view(normal, None)?,
                    nearest,
                    ctx.layout(normal)?,
                );
        }
        if let Some(m) = mask {
            writer = writer.sampled(6, ctx.image_array_view(m)?, nearest, ctx.layout(m)?);
        }
        if let Some(a) = ambient {
            writer = writer.sampled(5, ctx.image_view(a, None)?, nearest, ctx.layout(a)?);
        }
        if let Some(t) = traced {
            writer = writer.sampled(5, ctx.image_array_view(t)?, nearest, ctx.layout(t)?);
        }
        if let Some(lists) = light_lists {
            let storage = vk::DescriptorType::STORAGE_BUFFER;
            writer = writer.buffer(7, storage, ctx.buffer(lists)?, 0, vk::WHOLE_SIZE);
        }
        writer.write(d, set);
        crate::gbuffer::draw_fullscreen(
            d,
            cmd,
            ctx.image_view(output, None)?,
            (w, h),
            pipeline,
            set,
            bytemuck::cast_slice(&push),
        );
        Ok(())
    });
    Ok(output)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_cycle() {
        for v in DebugView::ALL {
            assert_eq!(DebugView::from_name(v.name(), 0), Some(v));
        }
        assert_eq!(DebugView::from_name("nope", 0), None);
        let mut v = None;
        let mut seen = Vec::new();
        loop {
            v = DebugView::next(v);
            match v {
                Some(x) => seen.push(x),
                None => break,
            }
        }
        assert_eq!(seen, DebugView::ALL);
        let json = serde_json::to_string(&DebugView::Visibility { light: 2 }).unwrap();
        assert_eq!(
            serde_json::from_str::<DebugView>(&json).unwrap(),
            DebugView::Visibility { light: 2 }
        );
    }
}
