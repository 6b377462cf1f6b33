//! Choosing the backend by name, as the command line's `--device` does.

use burn::prelude::*;

use crate::{Error, Result};

/// The names [`device_named`] accepts in this build.
pub fn device_names() -> &'static [&'static str] {
    if cfg!(feature = "wgpu") {
        &["cpu", "wgpu"]
    } else {
        &["cpu"]
    }
}

/// The device called `name`: `cpu` (Burn's flex backend) or, in a build with the `wgpu`
/// feature, `wgpu` (the default adapter: a GPU through Vulkan, Metal or DX12, or Mesa's
/// software Vulkan). The wgpu runtime is initialised here, so a machine without an adapter
/// gives an error instead of a panic at the first tensor.
pub fn device_named(name: &str) -> Result<Device> {
    match name {
        "cpu" | "flex" => Ok(Device::flex()),
        #[cfg(feature = "wgpu")]
        "wgpu" => wgpu_device(burn::tensor::DeviceKind::DefaultDevice).map_err(|e| Error::Device {
            name: name.into(),
            reason: format!("no usable wgpu adapter: {e}"),
        }),
        _ => Err(Error::Device {
            name: name.into(),
            reason: if name == "wgpu" {
                "this build has no wgpu backend (build with `--features wgpu`)".into()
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
/// discrete GPUs (one GPU: the default adapter, as [`device_named`]).
pub fn devices_named(name: &str, count: usize) -> Result<Vec<Device>> {
    if count == 0 {
        return Err(Error::Device {
            name: name.into(),
            reason: "at least one device is needed".into(),
        });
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
