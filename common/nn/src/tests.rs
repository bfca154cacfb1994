//! Finite-difference gradient checks in f64 for every layer, and batch-split invariance.

use super::*;
use ganglion_rng::Rng;

use crate::gradcheck::check_grad;

fn random(n: usize, rng: &mut Rng) -> Vec<f64> {
    (0..n).map(|_| rng.normal()).collect()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[test]
fn mlp_grad_matches_finite_difference_f64() {
    let mut layout = ParamLayout::default();
    let mlp = Mlp::new(&mut layout, "mlp", &[5, 7, 3], 1.0, true);
    let mut rng = Rng::new(1);
    let mut p: Vec<f64> = layout.init(&mut rng);
    let rows = 4;
    let mut x = random(rows * 5, &mut rng);
    let w = random(rows * 3, &mut rng);
    let mut cache = MlpCache::default();
    mlp.forward(&p, &x, rows, &mut cache);
    let mut g = vec![0.0; p.len()];
    let dx = mlp
        .backward(&p, &mut g, &x, &mut cache, &w, true)
        .expect("dx")
        .to_vec();
    let xs = x.clone();
    let out = |q: &[f64], x: &[f64]| {
        let mut c = MlpCache::default();
        mlp.forward(q, x, rows, &mut c);
        dot(c.output(), &w)
    };
    check_grad(
        "mlp params",
        &mut p.clone(),
        &g,
        &mut |q| out(q, &xs),
        40,
        2,
    );
    check_grad("mlp input", &mut x, &dx, &mut |xx| out(&p, xx), 20, 3);
    p[0] += 0.0;
}

#[test]
fn gru_grad_matches_finite_difference_f64() {
    let mut layout = ParamLayout::default();
    let k = 4;
    let gru = Gru::new(&mut layout, "gru", k);
    let mut rng = Rng::new(4);
    let p: Vec<f64> = layout.init(&mut rng);
    // Random biases too, so every gate is exercised away from 0.5.
    let p: Vec<f64> = p.iter().map(|x| x + 0.3 * rng.normal()).collect();
    let rows = 3;
    let (m, h) = (random(rows * k, &mut rng), random(rows * k, &mut rng));
    let w = random(rows * k, &mut rng);
    let mut cache = GruCache::default();
    gru.forward(&p, &m, &h, rows, &mut cache);
    let mut g = vec![0.0; p.len()];
    gru.backward(&p, &mut g, &m, &h, &mut cache, &w);
    let (dm, dh) = (cache.dm().to_vec(), cache.dh().to_vec());
    let f = |q: &[f64], m: &[f64], h: &[f64]| {
        let mut c = GruCache::default();
        gru.forward(q, m, h, rows, &mut c);
        dot(c.output(), &w)
    };
    check_grad(
        "gru params",
        &mut p.clone(),
        &g,
        &mut |q| f(q, &m, &h),
        60,
        5,
    );
    check_grad(
        "gru input",
        &mut m.clone(),
        &dm,
        &mut |mm| f(&p, mm, &h),
        12,
        6,
    );
    check_grad(
        "gru state",
        &mut h.clone(),
        &dh,
        &mut |hh| f(&p, &m, hh),
        12,
        7,
    );
}

fn chain_shape() -> GraphShape {
    // A root (type 0) and a 3-joint chain with a branch (type 1): 0-1, 1-2, 1-3.
    GraphShape {
        node_type: vec![0, 1, 1, 1],
        index_in_type: vec![0, 0, 1, 2],
        n_per_type: vec![1, 3],
        neighbours: vec![vec![1], vec![0, 2, 3], vec![1], vec![1]],
    }
}

#[test]
fn propagation_grad_matches_finite_difference_f64() {
    let mut layout = ParamLayout::default();
    let (k, rows) = (3, 2);
    let prop = Propagation::new(&mut layout, "prop", &["root", "joint"], k, 3);
    let shape = chain_shape();
    let mut rng = Rng::new(8);
    let p: Vec<f64> = layout.init(&mut rng);
    let h0: Vec<Vec<f64>> = shape
        .n_per_type
        .iter()
        .map(|n| random(n * rows * k, &mut rng))
        .collect();
    let w: Vec<Vec<f64>> = shape
        .n_per_type
        .iter()
        .map(|n| random(n * rows * k, &mut rng))
        .collect();
    let loss = |q: &[f64], h: Vec<Vec<f64>>| -> f64 {
        let mut c = PropCache::default();
        let h: Vec<&[f64]> = h.iter().map(Vec::as_slice).collect();
        prop.forward(q, &shape, &h, rows, &mut c);
        w.iter().enumerate().map(|(t, b)| dot(c.output(t), b)).sum()
    };
    let mut cache = PropCache::default();
    let h0s: Vec<&[f64]> = h0.iter().map(Vec::as_slice).collect();
    prop.forward(&p, &shape, &h0s, rows, &mut cache);
    let mut g = vec![0.0; p.len()];
    let ws: Vec<&[f64]> = w.iter().map(Vec::as_slice).collect();
    prop.backward(&p, &mut g, &shape, &h0s, &mut cache, &ws);
    let dh0: Vec<Vec<f64>> = (0..2).map(|t| cache.dh0(t).to_vec()).collect();
    check_grad(
        "propagation params",
        &mut p.clone(),
        &g,
        &mut |q| loss(q, h0.clone()),
        60,
        9,
    );
    let flat_dh: Vec<f64> = dh0.concat();
    let split = h0[0].len();
    check_grad(
        "propagation states",
        &mut h0.concat(),
        &flat_dh,
        &mut |x| loss(&p, vec![x[..split].to_vec(), x[split..].to_vec()]),
        20,
        10,
    );
}

#[test]
fn adam_moves_against_the_gradient_and_clip_bounds_the_norm() {
    let mut p = vec![1.0f32, -1.0];
    let mut adam = Adam::new(2, 1e-5);
    adam.step(&mut p, &[2.0, -3.0], 0.1);
    assert!(
        (p[0] - 0.9).abs() < 1e-4 && (p[1] + 0.9).abs() < 1e-4,
        "{p:?}"
    );
    let mut g = vec![3.0f32, 4.0];
    let before = clip_grad_norm(&mut g, 0.5);
    assert!((before - 5.0).abs() < 1e-9);
    assert!((grad_norm(&g) - 0.5).abs() < 1e-5);
}

#[test]
fn orthogonal_init_has_orthonormal_columns() {
    let mut layout = ParamLayout::default();
    layout.add("w", &[6, 3], Init::Orthogonal(2.0));
    let p: Vec<f64> = layout.init(&mut Rng::new(3));
    for a in 0..3 {
        for b in 0..3 {
            let d: f64 = (0..6).map(|r| p[r * 3 + a] * p[r * 3 + b]).sum();
            let want = if a == b { 4.0 } else { 0.0 };
            assert!((d - want).abs() < 1e-9, "columns {a},{b}: {d}");
        }
    }
}
