//! One wgpu instance, adapter and device per process, created on first use and reused: creating
//! devices repeatedly leaks on lavapipe. A real GPU is preferred, else lavapipe (software Vulkan).
//! `VDTEX_ADAPTER` (a substring of the adapter name) and wgpu's `WGPU_BACKEND` pick another.

use crate::error::{Error, Result};
use std::sync::{Mutex, OnceLock};
use std::time::Duration;

/// How long a submission may take before it is reported as a GPU error. Lavapipe renders large
/// id buffers in seconds, not minutes.
pub const POLL_TIMEOUT: Duration = Duration::from_secs(120);

/// The adapter in use, as reported by `vdtex.gpu_info()`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GpuInfo {
    pub name: String,
    pub backend: String,
    pub device_type: String,
    pub driver: String,
}

pub struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: GpuInfo,
    pub limits: wgpu::Limits,
    /// Errors no error scope caught (the default handler would panic across the FFI boundary).
    uncaptured: std::sync::Arc<Mutex<Vec<String>>>,
    /// Serialises error-scoped work: scopes are per device, so two threads must not interleave.
    lock: Mutex<()>,
}

static GPU: OnceLock<std::result::Result<Gpu, String>> = OnceLock::new();

/// The process-wide GPU context, created on the first call.
pub fn gpu() -> Result<&'static Gpu> {
    GPU.get_or_init(|| pollster::block_on(Gpu::create())).as_ref().map_err(|e| Error::Gpu(e.clone()))
}

fn rank(t: wgpu::DeviceType) -> u8 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

impl Gpu {
    async fn create() -> std::result::Result<Gpu, String> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = wgpu::Backends::from_env().unwrap_or(wgpu::Backends::PRIMARY);
        // GPU-assisted validation misbehaves on lavapipe (gfx-rs/wgpu#5253); keep plain validation.
        desc.flags = wgpu::InstanceFlags::VALIDATION.with_env();
        let backends = desc.backends;
        let instance = wgpu::Instance::new(desc);
        let mut adapters = instance.enumerate_adapters(backends).await;
        let names: Vec<String> =
            adapters.iter().map(|a| format!("{} ({:?})", a.get_info().name, a.get_info().backend)).collect();
        let wanted = std::env::var("VDTEX_ADAPTER").ok().or_else(|| std::env::var("WGPU_ADAPTER_NAME").ok());
        if let Some(w) = &wanted {
            let w = w.to_lowercase();
            adapters.retain(|a| a.get_info().name.to_lowercase().contains(&w));
            if adapters.is_empty() {
                return Err(format!(
                    "no GPU adapter matches VDTEX_ADAPTER={w:?}; available: {}",
                    if names.is_empty() { "none".to_string() } else { names.join(", ") }
                ));
            }
        }
        let Some(adapter) = adapters.into_iter().min_by_key(|a| rank(a.get_info().device_type)) else {
            return Err(format!(
                "no GPU adapter found (backends {backends:?}): install a GPU driver, or lavapipe, Mesa's software \
                 Vulkan driver: `apt-get install mesa-vulkan-drivers libvulkan1`"
            ));
        };
        let ai = adapter.get_info();
        let limits = adapter.limits();
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("vdtex"),
                required_limits: limits.clone(),
                ..Default::default()
            })
            .await
            .map_err(|e| format!("could not open the GPU device {:?}: {e}", ai.name))?;
        let uncaptured = std::sync::Arc::new(Mutex::new(Vec::new()));
        let sink = uncaptured.clone();
        device.on_uncaptured_error(std::sync::Arc::new(move |e: wgpu::Error| {
            if let Ok(mut v) = sink.lock() {
                v.push(e.to_string());
            }
        }));
        let info = GpuInfo {
            name: ai.name.clone(),
            backend: format!("{:?}", ai.backend).to_lowercase(),
            device_type: format!("{:?}", ai.device_type).to_lowercase(),
            driver: format!("{} {}", ai.driver, ai.driver_info).trim().to_string(),
        };
        log::info!("vdtex GPU: {} ({}, {})", info.name, info.backend, info.device_type);
        Ok(Gpu { device, queue, info, limits, uncaptured, lock: Mutex::new(()) })
    }

    /// Runs `f` inside validation and out-of-memory error scopes and turns what they catch (and
    /// anything uncaptured meanwhile) into `Error::Gpu` naming `what`.
    pub fn scoped<T>(&self, what: &str, f: impl FnOnce() -> Result<T>) -> Result<T> {
        let _guard = self.lock.lock().map_err(|_| Error::Gpu("the GPU context lock is poisoned".into()))?;
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let out = f();
        let v = pollster::block_on(validation.pop());
        let o = pollster::block_on(oom.pop());
        if let Some(e) = v.or(o) {
            return Err(Error::Gpu(format!("{what}: {e}")));
        }
        if let Ok(mut u) = self.uncaptured.lock() {
            if let Some(e) = u.drain(..).next() {
                return Err(Error::Gpu(format!("{what}: {e}")));
            }
        }
        out
    }

    /// Submits and waits, with [`POLL_TIMEOUT`].
    pub fn submit_and_wait(&self, cmd: wgpu::CommandBuffer) -> Result<()> {
        let idx = self.queue.submit([cmd]);
        self.wait(Some(idx))
    }

    pub fn wait(&self, idx: Option<wgpu::SubmissionIndex>) -> Result<()> {
        self.device
            .poll(wgpu::PollType::Wait { submission_index: idx, timeout: Some(POLL_TIMEOUT) })
            .map(|_| ())
            .map_err(|e| Error::Gpu(format!("waiting for the GPU: {e}")))
    }
}
