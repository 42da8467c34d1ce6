use panda_rl::agent::rbf_dqn::{RbfDqn, RbfDqnConfig};
use panda_rl::buffer::Batch;
fn cpu() -> f64 { let s = std::fs::read_to_string("/proc/thread-self/schedstat").unwrap(); s.split_whitespace().next().unwrap().parse::<f64>().unwrap() * 1e-9 }
fn main() {
    panda_rl::system::configure_torch_threads(None);
    let (o, g, a, b) = (27usize, 3usize, 8usize, 256usize);
    let mut s = 1u64;
    let mut r = || { s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407); ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0 };
    let batch = Batch { size: b, obs_dim: o, goal_dim: g, action_dim: a,
        obs: (0..b*o).map(|_| r()).collect(), action: (0..b*a).map(|_| r()).collect(),
        reward: (0..b).map(|i| (i % 10 == 0) as u8 as f32).collect(), next_obs: (0..b*o).map(|_| r()).collect(),
        desired_goal: (0..b*g).map(|_| r()).collect(), done: vec![0.0; b], weights: vec![1.0; b],
        indices: (0..b).collect(), relabelled: vec![false; b] };
    let mut l = RbfDqn::new(RbfDqnConfig::default(), o, g, a, 0).unwrap();
    let out = l.update(&batch).unwrap();
    println!("loss {}", out.loss);
    let n: usize = std::env::args().nth(1).map(|x| x.parse().unwrap()).unwrap_or(10);
    let t = cpu();
    for _ in 0..n { l.update(&batch).unwrap(); }
    println!("{:.1} ms per update (CPU)", (cpu() - t) / n as f64 * 1e3);
}
