//! The steady-state learning step allocates nothing: MLP forward/backward (single and batch)
//! and a full CACLA act + learn step, counted with a global allocator. (Counted per
//! thread, so the harness's threads do not interfere.)

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sfa_icac::agent::{Agent, BatchWorkspace, Cacla, CaclaConfig, Mlp, Transition, Workspace};

struct Counting;

thread_local! {
    // per thread: the test harness's own threads may allocate meanwhile
    static ALLOCS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocs() -> usize {
    ALLOCS.with(|c| c.get())
}

#[test]
fn steady_state_steps_do_not_allocate() {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut net = Mlp::new(&[19, 20, 3], &mut rng).unwrap();
    let mut ws = Workspace::new();
    let mut bws = BatchWorkspace::new(&net, 64);
    let x = vec![0.1f32; 19];
    let xb = vec![0.1f32; 19 * 64];
    let tb = vec![0.0f32; 3 * 64];
    net.train_towards(&x, &[0.0; 3], 0.01, &mut ws); // sizes the workspace
    let before = allocs();
    for _ in 0..100 {
        net.forward(&x, &mut ws);
        net.train_towards(&x, &[0.5, 0.0, -0.5], 0.01, &mut ws);
        net.train_batch_towards(&xb, &tb, 64, 0.01, &mut bws);
        net.train_batch_towards(&xb[..19 * 10], &tb[..30], 10, 0.01, &mut bws);
    }
    assert_eq!(allocs() - before, 0, "MLP steps allocated");

    let cfg = CaclaConfig {
        batch_size: 64,
        replay_capacity: 200,
        ..CaclaConfig::default()
    };
    let mut agent = Cacla::new(19, 3, &cfg, 1).unwrap();
    let step = |agent: &mut Cacla, k: usize| {
        let obs = [k as f32 * 1e-3; 19];
        let mut a = [0.0f32; 3];
        agent.act(&obs, &mut a);
        agent
            .learn(&Transition {
                obs: &obs,
                action: &a,
                reward: -0.1,
                next_obs: &obs,
                terminal: false,
            })
            .unwrap();
    };
    for k in 0..300 {
        step(&mut agent, k); // fills the replay ring
    }
    let before = allocs();
    for k in 300..500 {
        step(&mut agent, k);
    }
    assert_eq!(allocs() - before, 0, "CACLA act + learn allocated");
}
