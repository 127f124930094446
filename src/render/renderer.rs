//! `Renderer`: wgpu device, pipelines and reusable targets; renders box scenes to mono8 frames,
//! one per submit (`render_one`) or many per submit in an atlas of viewports (`render_batch`).

use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::Arc;

use bytemuck::{Pod, Zeroable};

use super::math;
use super::{BoxInstance, RenderBackend, RenderConfig, RenderError};

const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R8Unorm;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Instances the box buffer holds at first per atlas frame; it grows when a chunk needs more.
const INITIAL_BOXES_PER_FRAME: usize = 8;
const CUBE_VERTICES: u32 = 36;

const MAP_PENDING: u8 = 0;
const MAP_OK: u8 = 1;
const MAP_FAILED: u8 = 2;

/// Uniform block; layout matches `Globals` in shader.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Globals {
    view_proj: [[f32; 4]; 4],
    eye: [f32; 4],
    forward: [f32; 4],
    right: [f32; 4],
    up: [f32; 4],
    light: [f32; 4],
    frame: [f32; 4],
    misc: [f32; 4],
}

/// Per-box instance data; layout matches the instance attributes of `vs_box`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct InstanceRaw {
    axis_x: [f32; 4],
    axis_y: [f32; 4],
    axis_z: [f32; 4],
    center: [f32; 4],
    origin: [f32; 2],
}

impl InstanceRaw {
    /// Packs box `b` drawn into the frame whose top-left pixel is `origin`.
    fn new(b: &BoxInstance, origin: [f32; 2]) -> Self {
        let a = |i: usize| [b.axes[i][0], b.axes[i][1], b.axes[i][2], b.half_extents[i]];
        Self {
            axis_x: a(0),
            axis_y: a(1),
            axis_z: a(2),
            center: [b.center[0], b.center[1], b.center[2], b.albedo],
            origin,
        }
    }
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct CubeVertex {
    corner: [f32; 3],
    normal: [f32; 3],
}

/// The 36 vertices (12 triangles) of the cube `[-1, 1]^3`, each with its face normal.
fn cube_vertices() -> Vec<CubeVertex> {
    let mut out = Vec::with_capacity(CUBE_VERTICES as usize);
    for axis in 0..3 {
        for sign in [-1.0f32, 1.0] {
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            let corner = |a: f32, b: f32| {
                let mut c = [0.0f32; 3];
                c[axis] = sign;
                c[u] = a;
                c[v] = b;
                c
            };
            let mut normal = [0.0f32; 3];
            normal[axis] = sign;
            for (a, b) in [
                (-1., -1.),
                (1., -1.),
                (1., 1.),
                (-1., -1.),
                (1., 1.),
                (-1., 1.),
            ] {
                out.push(CubeVertex {
                    corner: corner(a, b),
                    normal,
                });
            }
        }
    }
    out
}

/// A colour + depth target holding `cols` x `rows` frames, with its readback buffer and the
/// pre-rendered empty scene (floor + background) of every frame slot.
struct Target {
    color: wgpu::Texture,
    color_view: wgpu::TextureView,
    _depth: wgpu::Texture,
    depth_view: wgpu::TextureView,
    /// Floor and background in every slot, rendered once; copied into `color` before each chunk.
    background: wgpu::Texture,
    readback: wgpu::Buffer,
    cols: u32,
    rows: u32,
    /// Bytes per row in the readback buffer (atlas width padded to COPY_BYTES_PER_ROW_ALIGNMENT).
    padded_bpr: u32,
}

impl Target {
    fn new(device: &wgpu::Device, cfg: &RenderConfig, cols: u32, rows: u32) -> Self {
        let (w, h) = (cols * cfg.width, rows * cfg.height);
        let size = wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        };
        let texture = |label, format, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let color = texture(
            "render.color",
            COLOR_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT
                | wgpu::TextureUsages::COPY_SRC
                | wgpu::TextureUsages::COPY_DST,
        );
        let background = texture(
            "render.background",
            COLOR_FORMAT,
            wgpu::TextureUsages::COPY_SRC | wgpu::TextureUsages::COPY_DST,
        );
        let depth = texture(
            "render.depth",
            DEPTH_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        );
        let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let padded_bpr = w.div_ceil(align) * align;
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("render.readback"),
            size: padded_bpr as u64 * h as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Self {
            color_view: color.create_view(&wgpu::TextureViewDescriptor::default()),
            color,
            depth_view: depth.create_view(&wgpu::TextureViewDescriptor::default()),
            _depth: depth,
            background,
            readback,
            cols,
            rows,
            padded_bpr,
        }
    }

    fn slots(&self) -> usize {
        (self.cols * self.rows) as usize
    }

    /// Sets viewport and scissor to frame slot `slot`.
    fn set_frame(&self, pass: &mut wgpu::RenderPass<'_>, cfg: &RenderConfig, slot: u32) {
        let (w, h) = (cfg.width, cfg.height);
        let (x, y) = ((slot % self.cols) * w, (slot / self.cols) * h);
        pass.set_viewport(x as f32, y as f32, w as f32, h as f32, 0.0, 1.0);
        pass.set_scissor_rect(x, y, w, h);
    }

    /// Ray-casts floor and background into every slot once and keeps the result in
    /// `background`. The floor is static, and every box point above z = 0 is nearer to the
    /// (above-floor) camera than the floor point behind it, so boxes can be drawn over this image
    /// without floor depth (`fs_box` hides what lies under the floor).
    fn paint_background(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        floor: &wgpu::RenderPipeline,
        bind_group: &wgpu::BindGroup,
        cfg: &RenderConfig,
    ) {
        let origins: Vec<[f32; 2]> = (0..self.cols * self.rows)
            .map(|i| {
                [
                    ((i % self.cols) * cfg.width) as f32,
                    ((i / self.cols) * cfg.height) as f32,
                ]
            })
            .collect();
        let origins = create_init_buffer(
            device,
            "render.origins",
            bytemuck::cast_slice(&origins),
            wgpu::BufferUsages::VERTEX,
        );
        let bg = cfg.background as f64;
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("render.background"),
        });
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("render.background"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &self.color_view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color {
                            r: bg,
                            g: bg,
                            b: bg,
                            a: 1.0,
                        }),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, bind_group, &[]);
            pass.set_pipeline(floor);
            pass.set_vertex_buffer(0, origins.slice(..));
            for slot in 0..self.cols * self.rows {
                self.set_frame(&mut pass, cfg, slot);
                pass.draw(0..6, slot..slot + 1);
            }
        }
        encoder.copy_texture_to_texture(
            self.color.as_image_copy(),
            self.background.as_image_copy(),
            self.background.size(),
        );
        queue.submit(Some(encoder.finish()));
    }
}

fn create_init_buffer(
    device: &wgpu::Device,
    label: &str,
    contents: &[u8],
    usage: wgpu::BufferUsages,
) -> wgpu::Buffer {
    use wgpu::util::DeviceExt;
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(label),
        contents,
        usage,
    })
}

/// Offscreen renderer of box scenes to mono8 frames. Create once, render many frames.
pub struct Renderer {
    cfg: RenderConfig,
    /// `cfg` at the supersampled size ([`RenderConfig::raster`]): what the GPU renders.
    raster: RenderConfig,
    /// Per output pixel of a frame, the sum of its samples (reused by the readback).
    sums: Vec<u32>,
    info: wgpu::AdapterInfo,
    device: wgpu::Device,
    queue: wgpu::Queue,
    box_pipeline: wgpu::RenderPipeline,
    bind_group: wgpu::BindGroup,
    cube: wgpu::Buffer,
    instances: wgpu::Buffer,
    instance_capacity: usize,
    /// Reused CPU copy of the instances of the current chunk.
    staging: Vec<InstanceRaw>,
    single: Target,
    atlas: Target,
    map_state: Arc<AtomicU8>,
}

impl std::fmt::Debug for Renderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Renderer")
            .field("adapter", &self.adapter_summary())
            .field("cfg", &self.cfg)
            .finish_non_exhaustive()
    }
}

fn request_adapter(backends: wgpu::Backends) -> Option<wgpu::Adapter> {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = backends;
    let instance = wgpu::Instance::new(desc);
    pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
        power_preference: wgpu::PowerPreference::HighPerformance,
        force_fallback_adapter: false,
        compatible_surface: None,
        apply_limit_buckets: false,
    }))
    .ok()
}

impl Renderer {
    /// Validates `cfg`, picks an adapter of the backend `cfg.backend` names (no other), creates
    /// the device, pipelines and targets. Fails with [`RenderError::NoAdapter`] (which says to
    /// run `scripts/setup.sh`) when that backend has no adapter.
    pub fn new(out_cfg: &RenderConfig) -> Result<Self, RenderError> {
        out_cfg.validate().map_err(RenderError::InvalidConfig)?;
        // Everything on the GPU works at the supersampled size; only the readback averages.
        let raster = out_cfg.raster();
        let cfg = &raster;
        // Only the configured backend: the other one's frames differ (RenderBackend).
        let backends = match cfg.backend {
            RenderBackend::Vulkan => wgpu::Backends::VULKAN,
            RenderBackend::Gl => wgpu::Backends::GL,
        };
        let adapter = request_adapter(backends).ok_or(RenderError::NoAdapter {
            backend: cfg.backend,
        })?;
        let info = adapter.get_info();
        let max_side = adapter.limits().max_texture_dimension_2d;
        let (cols, rows) = cfg.atlas_grid();
        let (atlas_width, atlas_height) = (cols * cfg.width, rows * cfg.height);
        if atlas_width > max_side || atlas_height > max_side {
            return Err(RenderError::AtlasTooLarge {
                cols,
                rows,
                atlas_width,
                atlas_height,
                max: max_side,
            });
        }
        let limits = wgpu::Limits {
            max_texture_dimension_2d: max_side,
            ..wgpu::Limits::downlevel_defaults()
        };
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("render.device"),
            required_features: wgpu::Features::empty(),
            required_limits: limits,
            ..Default::default()
        }))
        .map_err(|source| RenderError::RequestDevice {
            adapter: info.name.clone(),
            source,
        })?;

        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("render.shader"),
            source: wgpu::ShaderSource::Wgsl(include_str!("shader.wgsl").into()),
        });
        let globals = make_globals(cfg);
        let uniform = create_init_buffer(
            &device,
            "render.globals",
            bytemuck::bytes_of(&globals),
            wgpu::BufferUsages::UNIFORM,
        );
        let bgl = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("render.bgl"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("render.bind_group"),
            layout: &bgl,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: uniform.as_entire_binding(),
            }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("render.layout"),
            bind_group_layouts: &[Some(&bgl)],
            immediate_size: 0,
        });
        let depth = wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::Less),
            stencil: wgpu::StencilState::default(),
            bias: wgpu::DepthBiasState::default(),
        };
        let targets = [Some(wgpu::ColorTargetState {
            format: COLOR_FORMAT,
            blend: None,
            write_mask: wgpu::ColorWrites::ALL,
        })];
        let pipeline = |label, vs, fs, buffers: &[Option<wgpu::VertexBufferLayout>], depth| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some(vs),
                    compilation_options: Default::default(),
                    buffers,
                },
                // No fixed-function culling: `vs_box` drops back faces itself, independent of
                // triangle winding.
                primitive: wgpu::PrimitiveState::default(),
                depth_stencil: depth,
                multisample: wgpu::MultisampleState::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some(fs),
                    compilation_options: Default::default(),
                    targets: &targets,
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let box_pipeline = pipeline(
            "render.boxes",
            "vs_box",
            "fs_box",
            &[
                Some(wgpu::VertexBufferLayout {
                    array_stride: std::mem::size_of::<CubeVertex>() as u64,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3],
                }),
                Some(wgpu::VertexBufferLayout {
                    array_stride: std::mem::size_of::<InstanceRaw>() as u64,
                    step_mode: wgpu::VertexStepMode::Instance,
                    attributes: &wgpu::vertex_attr_array![
                        2 => Float32x4, 3 => Float32x4, 4 => Float32x4, 5 => Float32x4,
                        6 => Float32x2
                    ],
                }),
            ],
            Some(depth),
        );
        let floor_pipeline = pipeline(
            "render.floor",
            "vs_floor",
            "fs_floor",
            &[Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<[f32; 2]>() as u64,
                step_mode: wgpu::VertexStepMode::Instance,
                attributes: &wgpu::vertex_attr_array![0 => Float32x2],
            })],
            None,
        );
        let cube = create_init_buffer(
            &device,
            "render.cube",
            bytemuck::cast_slice(&cube_vertices()),
            wgpu::BufferUsages::VERTEX,
        );
        let instance_capacity = cfg.batch as usize * INITIAL_BOXES_PER_FRAME;
        let instances = create_instance_buffer(&device, instance_capacity);
        let single = Target::new(&device, cfg, 1, 1);
        let atlas = Target::new(&device, cfg, cols, rows);
        for t in [&single, &atlas] {
            t.paint_background(&device, &queue, &floor_pipeline, &bind_group, cfg);
        }
        Ok(Self {
            cfg: out_cfg.clone(),
            raster,
            info,
            device,
            queue,
            box_pipeline,
            bind_group,
            cube,
            instances,
            instance_capacity,
            staging: Vec::with_capacity(instance_capacity),
            sums: vec![0; out_cfg.frame_len()],
            single,
            atlas,
            map_state: Arc::new(AtomicU8::new(MAP_PENDING)),
        })
    }

    /// One line naming the adapter, its backend and device type, saying explicitly when it is
    /// a software rasterizer (device type Cpu, e.g. lavapipe's llvmpipe).
    pub fn adapter_summary(&self) -> String {
        let i = &self.info;
        let kind = match i.device_type {
            wgpu::DeviceType::Cpu => "software rasterizer on the CPU",
            wgpu::DeviceType::DiscreteGpu => "discrete GPU",
            wgpu::DeviceType::IntegratedGpu => "integrated GPU",
            wgpu::DeviceType::VirtualGpu => "virtual GPU",
            wgpu::DeviceType::Other => "unknown device kind",
        };
        let driver = if i.driver.is_empty() && i.driver_info.is_empty() {
            String::new()
        } else {
            format!(", driver {} {}", i.driver, i.driver_info)
        };
        format!(
            "render adapter: {} ({:?} backend, device type {:?}: {kind}{driver})",
            i.name, i.backend, i.device_type
        )
    }

    /// The configuration this renderer was built with.
    pub fn config(&self) -> &RenderConfig {
        &self.cfg
    }

    /// Bytes in one mono8 frame (`width * height`).
    pub fn frame_len(&self) -> usize {
        self.cfg.frame_len()
    }

    /// Renders one frame of `boxes` into `out` (`width * height` bytes, mono8, row-major, top row
    /// first): one submit, blocking readback.
    pub fn render_one(&mut self, boxes: &[BoxInstance], out: &mut [u8]) -> Result<(), RenderError> {
        self.check_out(1, out.len())?;
        self.render_chunk(false, &[boxes], out)
    }

    /// Renders `frames.len()` frames into `out` (`frames.len() * width * height` bytes, frame
    /// after frame), up to `batch` frames per submit in an atlas of viewports; larger inputs are
    /// rendered chunk by chunk. Byte-identical to calling [`Renderer::render_one`] per frame.
    pub fn render_batch(
        &mut self,
        frames: &[&[BoxInstance]],
        out: &mut [u8],
    ) -> Result<(), RenderError> {
        self.check_out(frames.len(), out.len())?;
        let per_chunk = self.atlas.slots();
        let bytes = per_chunk * self.frame_len();
        for (chunk, out) in frames.chunks(per_chunk).zip(out.chunks_mut(bytes)) {
            self.render_chunk(true, chunk, out)?;
        }
        Ok(())
    }

    fn check_out(&self, frames: usize, got: usize) -> Result<(), RenderError> {
        let expected = frames * self.frame_len();
        if got == expected {
            Ok(())
        } else {
            Err(RenderError::OutputSize {
                frames,
                width: self.cfg.width,
                height: self.cfg.height,
                expected,
                got,
            })
        }
    }

    /// Renders at most one target's worth of frames with one submit and one readback.
    fn render_chunk(
        &mut self,
        use_atlas: bool,
        frames: &[&[BoxInstance]],
        out: &mut [u8],
    ) -> Result<(), RenderError> {
        let target = if use_atlas { &self.atlas } else { &self.single };
        let (cols, w, h) = (target.cols, self.raster.width, self.raster.height);
        self.staging.clear();
        for (slot, boxes) in frames.iter().enumerate() {
            let slot = slot as u32;
            let origin = [((slot % cols) * w) as f32, ((slot / cols) * h) as f32];
            self.staging
                .extend(boxes.iter().map(|b| InstanceRaw::new(b, origin)));
        }
        if self.staging.len() > self.instance_capacity {
            self.instance_capacity = self.staging.len().next_power_of_two();
            self.instances = create_instance_buffer(&self.device, self.instance_capacity);
        }
        if !self.staging.is_empty() {
            self.queue
                .write_buffer(&self.instances, 0, bytemuck::cast_slice(&self.staging));
        }
        debug_assert!(frames.len() <= target.slots());
        let rows_used = (frames.len() as u32).div_ceil(target.cols);
        let used = wgpu::Extent3d {
            width: target.cols * w,
            height: rows_used * h,
            depth_or_array_layers: 1,
        };
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("render.encoder"),
            });
        encoder.copy_texture_to_texture(
            target.background.as_image_copy(),
            target.color.as_image_copy(),
            used,
        );
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("render.pass"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &target.color_view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Load,
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &target.depth_view,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, &self.bind_group, &[]);
            pass.set_pipeline(&self.box_pipeline);
            pass.set_vertex_buffer(0, self.cube.slice(..));
            pass.set_vertex_buffer(1, self.instances.slice(..));
            let mut first = 0u32;
            for (slot, boxes) in frames.iter().enumerate() {
                let end = first + boxes.len() as u32;
                if end > first {
                    target.set_frame(&mut pass, &self.raster, slot as u32);
                    pass.draw(0..CUBE_VERTICES, first..end);
                }
                first = end;
            }
        }
        encoder.copy_texture_to_buffer(
            target.color.as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer: &target.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(target.padded_bpr),
                    rows_per_image: None,
                },
            },
            used,
        );
        self.queue.submit(Some(encoder.finish()));

        let used_bytes = target.padded_bpr as u64 * (rows_used * h) as u64;
        let slice = target.readback.slice(..used_bytes);
        self.map_state.store(MAP_PENDING, Ordering::Release);
        let state = Arc::clone(&self.map_state);
        slice.map_async(wgpu::MapMode::Read, move |r| {
            state.store(
                if r.is_ok() { MAP_OK } else { MAP_FAILED },
                Ordering::Release,
            );
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| RenderError::Readback(format!("device poll failed: {e}")))?;
        match self.map_state.load(Ordering::Acquire) {
            MAP_OK => {}
            MAP_FAILED => {
                return Err(RenderError::Readback(
                    "mapping the readback buffer failed".into(),
                ))
            }
            _ => {
                return Err(RenderError::Readback(
                    "readback buffer was not mapped after waiting".into(),
                ))
            }
        }
        {
            let mapped = slice
                .get_mapped_range()
                .map_err(|e| RenderError::Readback(format!("get_mapped_range failed: {e}")))?;
            let (w, h, bpr) = (w as usize, h as usize, target.padded_bpr as usize);
            let cols = target.cols as usize;
            let s = self.cfg.supersample as usize;
            let ow = self.cfg.width as usize;
            let frame_len = self.cfg.frame_len();
            for (slot, frame) in out.chunks_exact_mut(frame_len).enumerate() {
                let (x0, y0) = ((slot % cols) * w, (slot / cols) * h);
                if s == 1 {
                    for (r, row) in frame.chunks_exact_mut(w).enumerate() {
                        let start = (y0 + r) * bpr + x0;
                        row.copy_from_slice(&mapped[start..start + w]);
                    }
                    continue;
                }
                // Box filter: sum each output pixel's s x s samples, then round the mean.
                self.sums.fill(0);
                for r in 0..h {
                    let start = (y0 + r) * bpr + x0;
                    let sums = &mut self.sums[(r / s) * ow..(r / s + 1) * ow];
                    for (c, v) in mapped[start..start + w].iter().enumerate() {
                        sums[c / s] += u32::from(*v);
                    }
                }
                let n = (s * s) as u32;
                for (o, sum) in frame.iter_mut().zip(&self.sums) {
                    *o = ((sum + n / 2) / n) as u8;
                }
            }
        }
        target.readback.unmap();
        Ok(())
    }
}

fn create_instance_buffer(device: &wgpu::Device, capacity: usize) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("render.instances"),
        size: (capacity.max(1) * std::mem::size_of::<InstanceRaw>()) as u64,
        usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

/// Packs the camera, light and floor of `cfg` into the shader's uniform block.
fn make_globals(cfg: &RenderConfig) -> Globals {
    let [r, u, f] = math::camera_basis(cfg.eye, cfg.target, cfg.up);
    let tan_y = (cfg.fov_y_deg.to_radians() * 0.5).tan();
    let tan_x = tan_y * cfg.width as f32 / cfg.height as f32;
    let l = math::normalize(cfg.light_dir);
    let v4 = |v: [f32; 3], w: f32| [v[0], v[1], v[2], w];
    Globals {
        view_proj: cfg.view_proj(),
        eye: v4(cfg.eye, 1.0 / cfg.far),
        forward: v4(f, 0.0),
        right: v4(r, tan_x),
        up: v4(u, tan_y),
        light: v4([-l[0], -l[1], -l[2]], cfg.ambient),
        frame: [
            cfg.width as f32,
            cfg.height as f32,
            cfg.floor_size * 0.5,
            cfg.floor_luminance(),
        ],
        misc: [cfg.background, 0.0, 0.0, 0.0],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cube_has_36_vertices_on_its_faces() {
        let v = cube_vertices();
        assert_eq!(v.len(), CUBE_VERTICES as usize);
        for cv in &v {
            let axis = cv.normal.iter().position(|&n| n != 0.0).unwrap();
            assert_eq!(cv.corner[axis], cv.normal[axis]);
            assert!(cv.corner.iter().all(|c| c.abs() == 1.0));
        }
    }

    #[test]
    fn globals_match_shader_layout_size() {
        assert_eq!(std::mem::size_of::<Globals>(), 64 + 7 * 16);
        assert_eq!(std::mem::size_of::<InstanceRaw>(), 72);
    }
}
