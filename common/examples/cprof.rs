use ganglion_common::env::*;
fn main() {
    let iters: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(1);
    let mut env: Box<dyn Env> = if std::env::args().nth(2).is_some() {
        Box::new(Pr2Reach::new(Pr2Config {
            solver_iterations: iters,
            ..Default::default()
        }))
    } else {
        Box::new(Centipede::new(CentipedeConfig {
            solver_iterations: iters,
            ..Default::default()
        }))
    };
    let mut rng = ganglion_common::rng::Rng::new(0);
    env.reset(0);
    let mut a = vec![0.0f32; env.action_dim()];
    for i in 0..6000 {
        for x in a.iter_mut() {
            *x = rng.uniform(-1.0, 1.0) as f32;
        }
        let o = env.step(&a).unwrap();
        if o.done() {
            env.reset(i as u64);
        }
    }
}
