//! The vector kernels' stand-ins on targets other than x86-64: nothing is available, so
//! [`super::Kernel::detect`] gives the f32 path and the integer kernels run the plain
//! Rust ones; the functions below are never reached.

use super::{QActs, QMatrix};

/// No AVX-512F here.
pub(super) fn has_avx512f() -> bool {
    false
}

/// No VNNI here.
pub(super) fn available() -> bool {
    false
}

/// The plain split ([`available`] is false, so callers never ask for this one).
pub(super) unsafe fn split_block(xs: &[f32], u1: &mut [u8], u2: &mut [u8]) -> f32 {
    super::split_block(xs, u1, u2)
}

/// Never called ([`available`] is false).
pub(super) unsafe fn matmul(_: &QActs, _: &QMatrix, _: *mut f32) {
    unreachable!("no vector kernels on this target")
}
