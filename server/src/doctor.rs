//! What the learner runs on: which libtorch is loaded, which devices it offers, and whether a
//! real tensor operation gives the right answer on each of them. Backs `server doctor`.

use std::fmt;
use std::path::PathBuf;

use tch::{Device, Kind, TchError, Tensor};

/// The version in the `build-version` file of the libtorch folder torch-sys linked against
/// (see server/build.rs), e.g. `2.15.0+cu132`; `unknown` when that folder has none.
pub const LIBTORCH_BUILD_VERSION: &str = env!("LIBTORCH_BUILD_VERSION");

/// A 2x2 product small enough to check by hand: [[1, 2], [3, 4]] x [[5, 6], [7, 8]].
const MATMUL_LHS: [f32; 4] = [1.0, 2.0, 3.0, 4.0];
const MATMUL_RHS: [f32; 4] = [5.0, 6.0, 7.0, 8.0];
const MATMUL_PRODUCT: [f32; 4] = [19.0, 22.0, 43.0, 50.0];

#[derive(Debug, thiserror::Error)]
pub enum DoctorError {
    #[error("libtorch failed in {op} on {device:?}")]
    Torch {
        op: &'static str,
        device: Device,
        #[source]
        source: TchError,
    },
    #[error("2x2 matmul on {device:?} gave {got:?}, expected {expected:?}")]
    WrongProduct {
        device: Device,
        expected: [f32; 4],
        got: [f32; 4],
    },
}

/// Facts about the linked libtorch, gathered by [`check`].
#[derive(Debug, Clone, PartialEq)]
pub struct TorchReport {
    /// See [`LIBTORCH_BUILD_VERSION`].
    pub build_version: &'static str,
    /// The libtorch_cpu.so this process has mapped (Linux; `None` where unknown).
    pub loaded_from: Option<PathBuf>,
    /// Threads libtorch uses inside one operation.
    pub num_threads: i32,
    pub has_openmp: bool,
    pub has_mkl: bool,
    pub cuda_available: bool,
    pub cuda_device_count: i64,
    pub cudnn_available: bool,
    /// Devices on which [`matmul_smoke`] passed: the CPU, and CUDA device 0 when available.
    pub devices_checked: Vec<Device>,
}

/// Runs [`matmul_smoke`] on every device libtorch offers and reports what it found.
pub fn check() -> Result<TorchReport, DoctorError> {
    let cuda_available = tch::Cuda::is_available();
    let mut devices_checked = vec![Device::Cpu];
    if cuda_available {
        devices_checked.push(Device::Cuda(0));
    }
    for &device in &devices_checked {
        matmul_smoke(device)?;
    }
    Ok(TorchReport {
        build_version: LIBTORCH_BUILD_VERSION,
        loaded_from: loaded_libtorch(),
        num_threads: tch::get_num_threads(),
        has_openmp: tch::utils::has_openmp(),
        has_mkl: tch::utils::has_mkl(),
        cuda_available,
        cuda_device_count: tch::Cuda::device_count(),
        cudnn_available: tch::Cuda::cudnn_is_available(),
        devices_checked,
    })
}

/// Multiplies two known 2x2 matrices on `device` and compares with the product worked out by
/// hand (small integers, so the f32 result is exact).
///
/// ```
/// server::doctor::matmul_smoke(tch::Device::Cpu).expect("libtorch computes a 2x2 product");
/// ```
pub fn matmul_smoke(device: Device) -> Result<(), DoctorError> {
    let torch = |op| move |source| DoctorError::Torch { op, device, source };
    let matrix = |values: &[f32]| {
        Tensor::f_from_slice(values)
            .and_then(|t| t.f_reshape([2, 2]))
            .and_then(|t| t.f_to_kind(Kind::Float))
            .and_then(|t| t.f_to(device))
            .map_err(torch("tensor creation"))
    };
    let product = matrix(&MATMUL_LHS)?
        .f_matmul(&matrix(&MATMUL_RHS)?)
        .and_then(|t| t.f_to(Device::Cpu))
        .and_then(|t| t.f_contiguous())
        .map_err(torch("matmul"))?;
    let mut got = [0.0f32; 4];
    product
        .f_copy_data(&mut got, 4)
        .map_err(torch("copy to host"))?;
    if got != MATMUL_PRODUCT {
        return Err(DoctorError::WrongProduct {
            device,
            expected: MATMUL_PRODUCT,
            got,
        });
    }
    Ok(())
}

/// The path of the mapped libtorch_cpu.so, from /proc/self/maps.
fn loaded_libtorch() -> Option<PathBuf> {
    let maps = std::fs::read_to_string("/proc/self/maps").ok()?;
    maps.lines()
        .filter_map(|line| line.split_whitespace().nth(5))
        .find(|path| path.ends_with("/libtorch_cpu.so"))
        .map(PathBuf::from)
}

impl fmt::Display for TorchReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let yes_no = |b: bool| if b { "yes" } else { "no" };
        writeln!(f, "libtorch build version: {}", self.build_version)?;
        match &self.loaded_from {
            Some(path) => writeln!(f, "libtorch loaded from:   {}", path.display())?,
            None => writeln!(f, "libtorch loaded from:   unknown")?,
        }
        writeln!(
            f,
            "cpu threads:            {} (openmp: {}, mkl: {})",
            self.num_threads,
            yes_no(self.has_openmp),
            yes_no(self.has_mkl)
        )?;
        writeln!(
            f,
            "cuda available:         {} ({} devices, cudnn: {})",
            yes_no(self.cuda_available),
            self.cuda_device_count,
            yes_no(self.cudnn_available)
        )?;
        write!(f, "2x2 matmul correct on:  {:?}", self.devices_checked)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matmul_on_cpu_gives_the_hand_computed_product() {
        matmul_smoke(Device::Cpu).unwrap();
    }

    #[test]
    fn check_reports_the_linked_libtorch() {
        let report = check().unwrap();
        assert_eq!(report.devices_checked[0], Device::Cpu);
        assert!(report.num_threads >= 1, "{report}");
        // deploy/setup-libtorch.sh writes build-version (a LIBTORCH of your own may lack it).
        assert!(
            report.build_version.starts_with("2.15.0"),
            "build-version {:?} in the libtorch folder; run deploy/setup-libtorch.sh",
            report.build_version
        );
        let loaded = report.loaded_from.expect("libtorch_cpu.so is mapped");
        assert!(loaded.is_file(), "{}", loaded.display());
    }
}
