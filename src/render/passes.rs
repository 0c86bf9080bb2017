//! Recording a frame: the mode's passes into a colour buffer, then the
//! resolve over the background into the output texture.

use super::pipelines::{ROW_WINDOW, VariantPipelines};
use super::targets::{OPACITY_APRON, Opacity, Targets};
use crate::frame::{FramePlan, Mode};
use crate::shading::Kernel;

/// What the passes draw with, besides the targets.
pub struct PassInputs<'a> {
    pub pipelines: &'a VariantPipelines,
    pub frame: &'a wgpu::BindGroup,
    pub pass_info: &'a wgpu::BindGroup,
    /// Bytes between consecutive steps' entries in the pass-info buffer.
    pub pass_info_stride: u32,
    /// Per step over the light passes, its kernel's block in the pass
    /// info's second binding ([`super::KernelBlocks`]); `None`: every step
    /// with the general pipelines.
    pub kernel_blocks: Option<&'a [Option<u32>]>,
    pub resolve_texture: &'a wgpu::RenderPipeline,
    pub resolve_buffer: &'a wgpu::RenderPipeline,
}

/// A render pass into `views`, each loaded with `load` and stored.
fn render_pass<'e>(
    encoder: &'e mut wgpu::CommandEncoder,
    views: &[&wgpu::TextureView],
    load: wgpu::LoadOp<wgpu::Color>,
) -> wgpu::RenderPass<'e> {
    let attachments: Vec<_> = views
        .iter()
        .map(|view| {
            Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations { load, store: wgpu::StoreOp::Store },
            })
        })
        .collect();
    encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: None,
        color_attachments: &attachments,
        depth_stencil_attachment: None,
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    })
}

/// The pixels of a row a row pass's workgroup covers: 64 invocations of a
/// pixel each in one row (`cs_blur_rows`), or 8 × 8 of ROW_WINDOW pixels
/// each (`cs_blur_rows_block`) in BLOCK_ROW_GROUP_ROWS rows.
const ROW_GROUP_PIXELS: u32 = 64;

/// The rows a workgroup of `cs_blur_rows_block` covers (its
/// `@workgroup_size(8, 8, 1)`).
const BLOCK_ROW_GROUP_ROWS: u32 = 8;

/// A row pass's pipeline and the rows a workgroup of it covers.
type RowPass<'p> = (&'p wgpu::ComputePipeline, u32);

/// The pipelines of a step: its row pass, if it has one, and its column
/// pass with the light, and the steps that draws. With the kernel in a
/// uniform block (`in_block`) they read it from there, and the column pass
/// draws as many of the `run` steps (the step and identity steps after it,
/// `LightPass::runs`) as its pipelines go to; else the general ones read
/// `taps`, which take every kernel, and draw the step alone.
fn step_pipelines<'p>(
    p: &'p VariantPipelines,
    kernel: &Kernel,
    in_block: bool,
    run: u32,
) -> (Option<RowPass<'p>>, &'p wgpu::ComputePipeline, u32) {
    let general_rows = (&p.blur_rows, 1);
    if !in_block {
        return ((!kernel.row_taps.is_empty()).then_some(general_rows), &p.occlusion, 1);
    }
    let rows = if kernel.row_taps.is_empty() {
        None
    } else if kernel.magnify == 1.0 && kernel.row_taps.len() as u32 / 2 + ROW_WINDOW - 1 <= OPACITY_APRON {
        // The window's reads stay within the apron.
        Some((&p.blur_rows_block, BLOCK_ROW_GROUP_ROWS))
    } else {
        Some(general_rows)
    };
    // A pipeline per run length, up to MAX_RUN (MAX_MOVED_RUN from a move).
    let columns = if kernel.only_moves() { &p.occlusion_moved } else { &p.occlusion_block };
    let run = run.min(columns.len() as u32);
    (rows, &columns[run as usize - 1], run)
}

pub fn encode(encoder: &mut wgpu::CommandEncoder, plan: &FramePlan, t: &Targets, inputs: &PassInputs) {
    let p = inputs.pipelines;
    let clear = wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT);
    let rect = plan.footprint;
    let drawable = !rect.is_empty();
    let resolve = if plan.params.mode.occlusion() {
        // The colour starts at zero; outside the footprint it stays so.
        encoder.clear_buffer(&t.accum_buffer, 0, None);
        // And the opacity buffers: what an earlier frame left beyond this
        // one's footprint reads 0 (one render pass for all).
        render_pass(encoder, &t.opacity.written(), clear);
        for (k, pass) in plan.passes.iter().enumerate() {
            if !drawable {
                continue;
            }
            let mut cp = encoder
                .begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("occlusion"), timestamp_writes: None });
            cp.set_bind_group(0, inputs.frame, &[]);
            let groups = (rect.width().div_ceil(8), rect.height().div_ceil(8));
            // A dispatch per step of the pass's traversal, or, with the
            // kernel in a block, per run of up to MAX_RUN steps that keep
            // each pixel's opacity its own (`runs`; the shader finds the
            // pass and the slice from the step's index over all passes):
            // each reads the opacity the previous one wrote; a separable
            // blur's row pass goes first.
            let runs = pass.runs();
            let (mut step, mut written) = (0, Opacity::Zero);
            while step < plan.slice_count {
                let index = k as u32 * plan.slice_count + step;
                let block = inputs.kernel_blocks.and_then(|offsets| offsets[index as usize]);
                cp.set_bind_group(2, inputs.pass_info, &[index * inputs.pass_info_stride, block.unwrap_or(0)]);
                let (rows, column, run) = step_pipelines(p, pass.kernel(step), block.is_some(), runs[step as usize]);
                let mut read = written;
                if let Some((rows, rows_per_group)) = rows {
                    cp.set_bind_group(1, t.opacity.group(read, Opacity::Rows), &[]);
                    cp.set_pipeline(rows);
                    let groups_x = rect.width().div_ceil(ROW_GROUP_PIXELS);
                    cp.dispatch_workgroups(groups_x, rect.height().div_ceil(rows_per_group), 1);
                    read = Opacity::Rows;
                }
                written = Opacity::after(written);
                cp.set_bind_group(1, t.opacity.group(read, written), &[]);
                cp.set_pipeline(column);
                cp.dispatch_workgroups(groups.0, groups.1, 1);
                step += run;
            }
        }
        inputs.resolve_buffer
    } else {
        let mut rp = render_pass(encoder, &[&t.accum], clear);
        if drawable {
            let (pipeline, instances) = match plan.params.mode {
                Mode::Slicing | Mode::Phong => (&p.slice, plan.slice_count),
                Mode::Raycast => (&p.raycast, 1),
                _ => (&p.mip, 1),
            };
            rp.set_pipeline(pipeline);
            rp.set_bind_group(0, inputs.frame, &[]);
            // Instances are blended in order: slice 0, the nearest, first.
            rp.draw(0..6, 0..instances);
        }
        inputs.resolve_texture
    };
    let mut rp = render_pass(encoder, &[&t.output_view], clear);
    rp.set_pipeline(resolve);
    rp.set_bind_group(0, &t.resolve, &[]);
    rp.draw(0..3, 0..1);
}
