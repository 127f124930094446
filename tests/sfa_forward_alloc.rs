//! The single-frame forward pass allocates nothing in our code: a counting global allocator
//! sees at most the packing buffer that nalgebra's GEMM backend (matrixmultiply) allocates
//! inside each large GEMM (2 per node group and layer), and the count does not grow.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use sfa_icac::sfa::{SfaConfig, SfaForward, SfaNetwork};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static A: Counting = Counting;

#[test]
fn forward_does_not_allocate_beyond_gemm_packing() {
    let cfg = SfaConfig::default();
    let net = SfaNetwork::with_random_weights(&cfg, 3).unwrap();
    let mut fw = SfaForward::new(&net);
    let frame = vec![128u8; 64 * 64];
    let mut out = vec![0.0f32; 16];
    fw.forward(&net, &frame, &mut out); // warm-up
    let mut counts = Vec::new();
    for _ in 0..5 {
        let before = ALLOCS.load(Ordering::Relaxed);
        fw.forward(&net, &frame, &mut out);
        counts.push(ALLOCS.load(Ordering::Relaxed) - before);
    }
    let gemms = 2 * cfg.layers.len();
    assert!(
        counts.iter().all(|&c| c <= gemms && c == counts[0]),
        "{counts:?}"
    );
}
