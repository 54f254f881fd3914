//! Adapter selection and device creation, split from the work so tests and benchmarks can
//! inject a device.
//!
//! `WGPU_BACKEND` (e.g. `vulkan`) limits the backends searched, and `WGPU_ADAPTER_NAME`
//! picks the adapter whose name contains it (case-insensitive); a name that matches nothing
//! is an error. Without a name, a real GPU is preferred (discrete, then integrated, then
//! virtual), then software adapters such as lavapipe; Vulkan before other backends.
//! `backend = auto` takes only real GPUs: a software rasterizer is slower than the CPU
//! backend, so auto uses it only when `WGPU_ADAPTER_NAME` selects it.
//!
//! A device is opened with timestamp queries and with native 64-bit integers and 64-bit
//! atomics (`pipelines::INT64_FEATURES`) where the adapter has them; the stages then use
//! the native arithmetic unless `COVGRID_GPU_INT64=0` asks for the emulated one
//! ([`Gpu::int_path`]). It is opened with `f64` arithmetic too where the adapter has it
//! and 64-bit integers (`pipelines::UPDATE_FEATURES`, the update stage's;
//! [`Gpu::has_update`]).

use std::sync::{Arc, Mutex};

use crate::gpu::pipelines::{IntPath, INT64_FEATURES, UPDATE_FEATURES};
use crate::{Error, Result};

/// The adapters this process can see, honouring `WGPU_BACKEND`.
pub fn adapters() -> Vec<wgpu::Adapter> {
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle().with_env());
    pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all().with_env()))
}

fn rank(info: &wgpu::AdapterInfo) -> (u32, u32) {
    let kind = match info.device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    };
    let backend = match info.backend {
        wgpu::Backend::Vulkan | wgpu::Backend::Metal | wgpu::Backend::Dx12 => 0,
        _ => 1,
    };
    (kind, backend)
}

/// Whether an adapter is a real GPU (not a software rasterizer).
pub fn is_hardware(info: &wgpu::AdapterInfo) -> bool {
    rank(info).0 <= 2
}

/// The adapter to use. With `hardware_only`, software adapters are skipped unless
/// `WGPU_ADAPTER_NAME` names one.
pub fn choose_adapter(hardware_only: bool) -> Result<wgpu::Adapter> {
    let all = adapters();
    let wanted = std::env::var("WGPU_ADAPTER_NAME").ok();
    if all.is_empty() {
        let named = wanted.map_or(String::new(), |w| {
            format!("; WGPU_ADAPTER_NAME={w:?} matches nothing")
        });
        return Err(Error::NoAdapter(format!(
            "wgpu found no adapter (is a Vulkan driver installed? lavapipe: apt-get install mesa-vulkan-drivers){named}"
        )));
    }
    let names = || {
        all.iter()
            .map(|a| a.get_info().name)
            .collect::<Vec<_>>()
            .join(", ")
    };
    if let Some(wanted) = wanted {
        let lower = wanted.to_lowercase();
        let found = all
            .iter()
            .filter(|a| a.get_info().name.to_lowercase().contains(&lower))
            .min_by_key(|a| rank(&a.get_info()))
            .cloned();
        return found.ok_or_else(|| {
            Error::NoAdapter(format!(
                "WGPU_ADAPTER_NAME={wanted:?} matches none of: {}",
                names()
            ))
        });
    }
    all.iter()
        .filter(|a| !hardware_only || is_hardware(&a.get_info()))
        .min_by_key(|a| rank(&a.get_info()))
        .cloned()
        .ok_or_else(|| Error::NoAdapter(format!("only software adapters: {}", names())))
}

/// Errors the device reported asynchronously (validation, out of memory, device lost).
#[derive(Clone, Default)]
pub struct ErrorSink(Arc<Mutex<Vec<String>>>);

impl ErrorSink {
    fn push(&self, message: String) {
        if let Ok(mut list) = self.0.lock() {
            list.push(message);
        }
    }

    /// `Err` with every recorded error, if any.
    pub fn check(&self) -> Result<()> {
        let list = self.0.lock().map(|l| l.clone()).unwrap_or_default();
        if list.is_empty() {
            Ok(())
        } else {
            Err(Error::Gpu(list.join("; ")))
        }
    }
}

/// A device and queue with their errors captured instead of panicking. A clone shares the
/// device, the queue and the error list.
#[derive(Clone)]
pub struct Gpu {
    pub adapter: wgpu::Adapter,
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub errors: ErrorSink,
}

impl Gpu {
    /// Opens a device on `adapter` with the adapter's own limits (so large grids fit).
    pub fn open(adapter: wgpu::Adapter) -> Result<Gpu> {
        let limits = adapter.limits();
        Self::open_with_limits(adapter, limits)
    }

    /// Opens a device on `adapter` with `limits` (tests use tighter ones than the adapter's).
    pub fn open_with_limits(adapter: wgpu::Adapter, limits: wgpu::Limits) -> Result<Gpu> {
        let offered = adapter.features();
        let mut features = offered & wgpu::Features::TIMESTAMP_QUERY;
        if offered.contains(INT64_FEATURES) {
            features |= INT64_FEATURES;
        }
        if offered.contains(UPDATE_FEATURES) {
            features |= UPDATE_FEATURES;
        }
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("covgrid::device"),
            required_features: features,
            required_limits: limits,
            ..Default::default()
        }))
        .map_err(|e| Error::Gpu(format!("cannot open {}: {e}", adapter.get_info().name)))?;
        let errors = ErrorSink::default();
        let sink = errors.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| sink.push(e.to_string())));
        let sink = errors.clone();
        device.set_device_lost_callback(move |reason, message| {
            sink.push(format!("device lost ({reason:?}): {message}"));
        });
        Ok(Gpu {
            adapter,
            device,
            queue,
            errors,
        })
    }

    /// `name (backend, device type)`.
    pub fn describe(&self) -> String {
        describe(&self.adapter.get_info())
    }

    /// Whether the device was opened with `f64` arithmetic and 64-bit integers, which the
    /// update stage needs (`pipelines::UPDATE_FEATURES`).
    pub fn has_update(&self) -> bool {
        self.device.features().contains(UPDATE_FEATURES)
    }

    /// Whether the device was opened with native 64-bit integers and atomics.
    pub fn has_int64(&self) -> bool {
        self.device.features().contains(INT64_FEATURES)
    }

    /// The arithmetic the stages use on this device: native where it has 64-bit integers
    /// and atomics, unless `COVGRID_GPU_INT64=0` forces the emulated path (`1` or unset:
    /// native where available; anything else is an error).
    pub fn int_path(&self) -> Result<IntPath> {
        let native = match int64_wanted()? {
            false => false,
            true => self.has_int64(),
        };
        Ok(if native {
            IntPath::Native
        } else {
            IntPath::Emulated
        })
    }
}

/// `COVGRID_GPU_INT64`: false for `0`, true for `1` or unset.
fn int64_wanted() -> Result<bool> {
    match std::env::var("COVGRID_GPU_INT64") {
        Err(_) => Ok(true),
        Ok(v) if v == "1" => Ok(true),
        Ok(v) if v == "0" => Ok(false),
        Ok(v) => Err(Error::Invalid {
            path: "environment".into(),
            field: "COVGRID_GPU_INT64".into(),
            location: None,
            message: format!("must be 0 (emulated 64-bit arithmetic) or 1 (native where the adapter has it), not {v:?}"),
        }),
    }
}

/// `name (backend, device type)` of an adapter.
pub fn describe(info: &wgpu::AdapterInfo) -> String {
    format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type)
}

/// One line per adapter for `covgrid info`: name, backend, type and the limits that matter.
pub fn adapter_report() -> String {
    let all = adapters();
    if all.is_empty() {
        return "no adapters found (WGPU_BACKEND limits the search; lavapipe: apt-get install mesa-vulkan-drivers)\n".into();
    }
    let mut out = String::new();
    for a in all {
        let info = a.get_info();
        let l = a.limits();
        out.push_str(&format!(
            "{}\n  driver: {} {}\n  max storage binding: {} MiB, max buffer: {} MiB, max workgroups per dimension: {}\n  timestamp queries: {}\n  64-bit integers and atomics: {}\n  f64 arithmetic: {}\n",
            describe(&info),
            info.driver,
            info.driver_info,
            l.max_storage_buffer_binding_size >> 20,
            l.max_buffer_size >> 20,
            l.max_compute_workgroups_per_dimension,
            if a.features().contains(wgpu::Features::TIMESTAMP_QUERY) { "yes" } else { "no" },
            match (a.features().contains(INT64_FEATURES), int64_wanted()) {
                (true, Ok(true)) => "yes (the stages use them)",
                (true, Ok(false)) => "yes (not used: COVGRID_GPU_INT64=0)",
                (true, Err(_)) => "yes (COVGRID_GPU_INT64 is neither 0 nor 1)",
                (false, _) => "no (the stages emulate them)",
            },
            if a.features().contains(UPDATE_FEATURES) {
                "yes (plain Lloyd and gradient updates run on the device; COVGRID_DEVICE_UPDATE=0 keeps them on the CPU)"
            } else {
                "no (the control law runs on the CPU)"
            },
        ));
    }
    out
}
