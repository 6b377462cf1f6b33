//! Choosing the backend by name, as the command line's `--device` does.

use burn::prelude::*;

use crate::{Error, Result};

/// The names [`device_named`] accepts in this build.
pub fn device_names() -> &'static [&'static str] {
    match (cfg!(feature = "wgpu"), cfg!(feature = "cuda")) {
        (true, true) => &["cpu", "wgpu", "cuda"],
        (true, false) => &["cpu", "wgpu"],
        (false, true) => &["cpu", "cuda"],
        (false, false) => &["cpu"],
    }
}

/// The device called `name`: `cpu` (Burn's flex backend); in a build with the `wgpu` feature,
/// `wgpu` (the default adapter: a GPU through Vulkan, Metal or DX12, or Mesa's software
/// Vulkan); in a build with the `cuda` feature, `cuda` (the first NVIDIA GPU). The runtime is
/// initialised here, so a machine without an adapter or a CUDA driver gives an error instead
/// of a panic at the first tensor.
pub fn device_named(name: &str) -> Result<Device> {
    match name {
        "cpu" | "flex" => Ok(Device::flex()),
        #[cfg(feature = "cuda")]
        "cuda" => cuda::devices(1).map(|mut d| d.remove(0)),
        #[cfg(feature = "wgpu")]
        "wgpu" => wgpu_device(burn::tensor::DeviceKind::DefaultDevice).map_err(|e| Error::Device {
            name: name.into(),
            reason: format!("no usable wgpu adapter: {e}"),
        }),
        _ => Err(Error::Device {
            name: name.into(),
            reason: if name == "wgpu" || name == "cuda" {
                format!("this build has no {name} backend (build with `--features {name}`)")
            } else {
                format!(
                    "unknown device (this build knows {})",
                    device_names().join(", ")
                )
            },
        }),
    }
}

/// `count` devices called `name`, for data-parallel training: `cpu` gives the flex device
/// `count` times (the shards run side by side on the same cores), `wgpu` the first `count`
/// discrete GPUs (one GPU: the default adapter, as [`device_named`]), `cuda` the first `count`
/// CUDA GPUs (an error when the machine has fewer).
pub fn devices_named(name: &str, count: usize) -> Result<Vec<Device>> {
    if count == 0 {
        return Err(Error::Device {
            name: name.into(),
            reason: "at least one device is needed".into(),
        });
    }
    #[cfg(feature = "cuda")]
    if name == "cuda" {
        return cuda::devices(count);
    }
    if count == 1 || matches!(name, "cpu" | "flex") {
        let device = device_named(name)?;
        return Ok(vec![device; count]);
    }
    #[cfg(feature = "wgpu")]
    if name == "wgpu" {
        return (0..count)
            .map(|i| {
                wgpu_device(burn::tensor::DeviceKind::DiscreteGpu(i)).map_err(|e| Error::Device {
                    name: format!("wgpu (discrete GPU {i} of {count})"),
                    reason: format!("no usable adapter: {e}"),
                })
            })
            .collect();
    }
    device_named(name).map(|d| vec![d; count])
}

/// The wgpu device of adapter `kind`, initialised on first use and shared afterwards: Burn's wgpu
/// runtime for an adapter can be initialised once per process (a second `init` fails with
/// "Service already initialized", also when two threads ask at once).
#[cfg(feature = "wgpu")]
fn wgpu_device(kind: burn::tensor::DeviceKind) -> std::result::Result<Device, String> {
    use std::collections::HashMap;
    use std::sync::{Mutex, OnceLock};
    static DEVICES: OnceLock<Mutex<HashMap<String, std::result::Result<Device, String>>>> =
        OnceLock::new();
    let mut devices = DEVICES
        .get_or_init(|| Mutex::new(HashMap::new()))
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    devices
        .entry(format!("{kind:?}"))
        .or_insert_with(|| {
            Device::wgpu_options()
                .device_kind(kind)
                .init()
                .map_err(|e| e.to_string())
        })
        .clone()
}

/// Whether every device of `devices` is a CUDA GPU of [`devices_named`] (autodiff or not):
/// such a group all-reduces through Burn's collective operations (NCCL).
pub fn is_cuda_group(devices: &[Device]) -> bool {
    #[cfg(feature = "cuda")]
    {
        !devices.is_empty() && devices.iter().all(cuda::is_cuda)
    }
    #[cfg(not(feature = "cuda"))]
    {
        let _ = devices;
        false
    }
}

#[cfg(feature = "cuda")]
mod cuda {
    //! CUDA devices: the driver is looked for before Burn touches it (CubeCL loads
    //! `libcuda.so` at run time and panics where it is missing), and the GPUs are counted once.

    use std::sync::OnceLock;

    use burn::prelude::*;
    use burn::tensor::DeviceType;

    use crate::{Error, Result};

    /// The CUDA devices of this machine, or why there are none.
    fn all() -> &'static std::result::Result<Vec<Device>, String> {
        static ALL: OnceLock<std::result::Result<Vec<Device>, String>> = OnceLock::new();
        ALL.get_or_init(|| {
            driver_present()?;
            let found = std::panic::catch_unwind(|| Device::enumerate(DeviceType::Cuda).into_vec())
                .map_err(|p| {
                    let why = p
                        .downcast_ref::<String>()
                        .cloned()
                        .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                        .unwrap_or_else(|| "the CUDA runtime failed to start".into());
                    format!("the CUDA runtime failed to start: {why}")
                })?;
            if found.is_empty() {
                return Err("the CUDA driver reports no GPU".into());
            }
            Ok(found)
        })
    }

    /// `count` CUDA devices, 0 to `count - 1`.
    pub fn devices(count: usize) -> Result<Vec<Device>> {
        let all = all().as_ref().map_err(|reason| Error::Device {
            name: "cuda".into(),
            reason: reason.clone(),
        })?;
        if count > all.len() {
            return Err(Error::Device {
                name: "cuda".into(),
                reason: format!(
                    "{count} devices asked for, this machine has {} CUDA GPU{}",
                    all.len(),
                    if all.len() == 1 { "" } else { "s" }
                ),
            });
        }
        Ok(all[..count].to_vec())
    }

    /// Whether `device` (without its autodiff wrapper) is one of this machine's CUDA devices.
    pub fn is_cuda(device: &Device) -> bool {
        let plain = device.clone().inner();
        matches!(all(), Ok(all) if all.iter().any(|d| *d == plain))
    }

    /// Whether the CUDA driver library can be loaded: the one check that needs no GPU runtime.
    fn driver_present() -> std::result::Result<(), String> {
        #[cfg(unix)]
        {
            for lib in [c"libcuda.so.1", c"libcuda.so"] {
                // SAFETY: dlopen/dlclose with a NUL-terminated name; the handle is closed at once
                // (CubeCL opens the library again itself).
                let handle =
                    unsafe { libc::dlopen(lib.as_ptr(), libc::RTLD_LAZY | libc::RTLD_LOCAL) };
                if !handle.is_null() {
                    unsafe { libc::dlclose(handle) };
                    return Ok(());
                }
            }
            Err("no CUDA driver on this machine (libcuda.so.1 not found: install the NVIDIA driver)".into())
        }
        #[cfg(not(unix))]
        Ok(())
    }
}
