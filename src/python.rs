//! Python bindings, built by maturin as the native module `hsarnn`.

use pyo3::prelude::*;

#[pymodule]
mod hsarnn {
    #[pymodule_export]
    const ARTIFACT_FORMAT_VERSION: u32 = crate::ARTIFACT_FORMAT_VERSION;

    // Python's convention for a package version, hence the lower-case name.
    #[allow(non_upper_case_globals)]
    #[pymodule_export]
    const __version__: &str = env!("CARGO_PKG_VERSION");
}
