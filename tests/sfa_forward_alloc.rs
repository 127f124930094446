//! The single-frame forward pass allocates nothing in our code: a counting global allocator
//! sees at most the packing buffer that nalgebra's GEMM backend (matrixmultiply) allocates
//! inside each large GEMM (2 per node group and layer), and the count does not grow; with a
//! memo, a frame whose positions are all recalled allocates nothing.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use sfa_icac::sfa::{SfaConfig, SfaForward, SfaNetwork};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Only the test's own thread counts (the harness's threads allocate when they like).
    static COUNTED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if COUNTED.try_with(|c| c.get()).unwrap_or(false) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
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
    COUNTED.with(|c| c.set(true));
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
    a_memo_allocates_once_and_a_recalled_frame_not_at_all();
}

/// Called by the test above: the count is global, so this file has one test (another test's
/// thread would allocate while this one counts).
fn a_memo_allocates_once_and_a_recalled_frame_not_at_all() {
    use sfa_icac::sfa::SfaMemo;
    let cfg = SfaConfig::default();
    let net = SfaNetwork::with_random_weights(&cfg, 3).unwrap();
    let mut fw = SfaForward::new(&net);
    let mut memo = SfaMemo::new();
    let a = vec![128u8; 64 * 64];
    let mut b = a.clone();
    b[0] = 7; // one layer-1 field differs
    let mut out = vec![0.0f32; 16];
    fw.forward_memo(&net, &a, &mut out, &mut memo); // warm-up: sizes the memo
    let gemms = 2 * cfg.layers.len();
    for (frame, most) in [(&a, 0), (&b, gemms), (&b, 0), (&a, gemms)] {
        let before = ALLOCS.load(Ordering::Relaxed);
        fw.forward_memo(&net, frame, &mut out, &mut memo);
        let n = ALLOCS.load(Ordering::Relaxed) - before;
        assert!(n <= most, "{n} allocations, at most {most} expected");
    }
}
